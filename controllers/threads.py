"""Pin BLAS, OpenMP and torch to one thread.

On a two-core machine default threading makes the small dense solves of this project 5-100x
slower (a 248x248 LU: 134 ms threaded, 0.65 ms pinned). Every entry point calls
:func:`pin_single_thread` before it does any numerical work.
"""

import os

_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def pin_single_thread(torch_too: bool = False):
    """Limit BLAS/OpenMP (and optionally torch) to one thread for the rest of the process.

    Returns the ``threadpoolctl`` limiter, which must stay referenced for the limit to hold.
    """
    for name in _ENV_VARS:
        os.environ.setdefault(name, "1")
    from threadpoolctl import threadpool_limits

    limiter = threadpool_limits(limits=1)
    if torch_too:
        import torch

        torch.set_num_threads(1)
    return limiter
