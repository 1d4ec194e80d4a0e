"""The registered environment families (importing this registers them)."""

from agents.benchmark.families import f15, tether  # noqa: F401
