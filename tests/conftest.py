"""Test-wide settings: one BLAS/OpenMP thread (see controllers.threads)."""

from controllers.threads import pin_single_thread

_THREAD_LIMIT = pin_single_thread()
