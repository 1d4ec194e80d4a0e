"""Results pages: markdown written by the script that measured the figures, with provenance.

Every page under ``docs/results/`` starts with the command that wrote it, the date, the machine
(cores and CPU model) and the versions of the libraries the figures depend on, so that a reader
can tell where a figure comes from and rerun it. No figure in these pages is typed by hand.
"""

import datetime
import os
import platform
import shlex
import sys
from importlib import metadata
from pathlib import Path

__all__ = [
    "HEADLINE_END",
    "HEADLINE_START",
    "command_line",
    "figure_links",
    "provenance",
    "replace_block",
    "write_page",
]

HEADLINE_START = "<!-- headline:start -->"
HEADLINE_END = "<!-- headline:end -->"
_PACKAGES = ("numpy", "scipy", "numba", "gymnasium", "stable-baselines3", "torch", "jsbsim")


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def command_line(script: str | Path, argv: list[str] | None = None) -> str:
    """The command running ``script`` with ``argv`` (default: this process's arguments), as a
    reader would type it from the project root."""
    path = Path(script).resolve()
    try:
        path = path.relative_to(Path.cwd())
    except ValueError:
        pass
    return shlex.join(["python", str(path), *(sys.argv[1:] if argv is None else argv)])


def provenance(command: str) -> str:
    """Markdown lines: command, date (UTC), machine and library versions."""
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    versions = ", ".join(f"{name} {_version(name)}" for name in _PACKAGES)
    return "\n".join(
        [
            f"- command: `{command}`",
            f"- date: {now}",
            f"- machine: {os.cpu_count()} cores, {_cpu_model()}, {platform.system()} "
            f"{platform.machine()}",
            f"- versions: Python {platform.python_version()}, {versions}",
        ]
    )


def write_page(path: str | Path, title: str, body: str, command: str) -> Path:
    """Write the results page ``path``: ``title``, the provenance header (``command``: what
    wrote it, see :func:`command_line`), then ``body``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# {title}\n\n{provenance(command)}\n\n{body.strip()}\n")
    return path


def figure_links(plot_dir: str | Path | None, page: str | Path) -> str:
    """Markdown images of the PNG plots in ``plot_dir`` (none without it), linked relative to
    ``page``, each in its own paragraph."""
    if plot_dir is None:
        return ""
    plots = sorted(Path(plot_dir).glob("*.png"))
    return "".join(f"\n\n![{p.stem}]({os.path.relpath(p, Path(page).parent)})" for p in plots)


def replace_block(text: str, block: str, start: str = HEADLINE_START, end: str = HEADLINE_END):
    """``text`` with what lies between the markers ``start`` and ``end`` replaced by ``block``."""
    if text.count(start) != 1 or text.count(end) != 1 or text.index(start) > text.index(end):
        raise ValueError(f"expected one {start} ... {end} block")
    before, rest = text.split(start)
    _, after = rest.split(end)
    return f"{before}{start}\n{block.strip()}\n{end}{after}"
