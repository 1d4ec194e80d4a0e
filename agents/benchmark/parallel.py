"""Backends: a local process pool or Ray, for episodes and for RL training runs."""

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from agents.benchmark.runner import run_episode
from agents.benchmark.spec import EpisodeTask
from agents.training import EVAL_SEEDS

RAY_INSTALL_HINT = "ray is not installed: pip install 'tether-rhc[sweep]'"


def _init_worker() -> None:
    from controllers.threads import pin_single_thread

    global _THREAD_LIMITER
    _THREAD_LIMITER = pin_single_thread(torch_too=True)


def _pinned_call(function: Callable, item: Any) -> Any:
    """``function(item)`` in a worker pinned to one thread (the Ray task body)."""
    if "_THREAD_LIMITER" not in globals():
        _init_worker()
    return function(item)


def parallel_map(
    function: Callable,
    items: Sequence,
    *,
    backend: str = "local",
    workers: int = 2,
    address: str | None = None,
    progress: bool = True,
    desc: str = "tasks",
) -> list:
    """``[function(item) for item in items]`` in parallel; results in the order of ``items``.

    ``function`` must be importable by name (a module-level function) and the items picklable.

    Parameters
    ----------
    backend : {"local", "ray"}
        ``"local"``: a process pool of ``workers`` (at most 2, started by spawning, each pinned
        to one BLAS and one torch thread; 1 runs in this process, pinned the same way);
        ``"ray"``: one Ray task per item on the cluster at ``address``, or on a one-node cluster
        started here bound to 127.0.0.1 (``pip install 'tether-rhc[sweep]'``).
    progress : bool
        tqdm progress bar over the items (on stderr), labelled ``desc``.
    """
    from tqdm.auto import tqdm

    bar = tqdm(total=len(items), desc=desc, disable=not progress)
    results: list = [None] * len(items)
    if backend == "local":
        workers = max(1, min(2, int(workers)))
        if workers == 1:
            _init_worker()
            for i, item in enumerate(items):
                results[i] = function(item)
                bar.update()
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(workers, context, initializer=_init_worker) as pool:
                futures = {pool.submit(function, item): i for i, item in enumerate(items)}
                for future in as_completed(futures):
                    results[futures[future]] = future.result()
                    bar.update()
    elif backend == "ray":
        try:
            import ray
        except ImportError as error:
            raise RuntimeError(RAY_INSTALL_HINT) from error
        started_here = not ray.is_initialized()
        if started_here:
            if address:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(
                    num_cpus=max(1, int(workers)),
                    include_dashboard=False,
                    log_to_driver=False,
                    _node_ip_address="127.0.0.1",
                )
        try:
            remote = ray.remote(num_cpus=1)(_pinned_call)
            pending = {remote.remote(function, item): i for i, item in enumerate(items)}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    results[pending.pop(ref)] = ray.get(ref)
                    bar.update()
        finally:
            if started_here:
                ray.shutdown()
    else:
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    bar.close()
    return results


def run_tasks(tasks: Sequence[EpisodeTask], **backend_options: Any) -> list[dict]:
    """:func:`run_episode` of every task, in order (options: those of :func:`parallel_map`)."""
    return parallel_map(run_episode, tasks, desc="episodes", **backend_options)


@dataclass
class TrainingJob:
    """One RL training run (arguments of :func:`agents.training.train`), as plain data."""

    algo: str
    env_id: str
    seed: int
    out_dir: str
    timesteps: int | None = None
    config_path: str | None = None
    eval_freq: int = 20_000
    eval_seeds: tuple = EVAL_SEEDS[:5]
    progress_bar: bool = False


def run_training_job(job: TrainingJob) -> str:
    """Train (or resume) ``job``; returns its run directory."""
    from agents.training import train

    return str(
        train(
            job.algo,
            job.env_id,
            seed=job.seed,
            out_dir=job.out_dir,
            timesteps=job.timesteps,
            config_path=job.config_path,
            eval_freq=job.eval_freq,
            eval_seeds=job.eval_seeds,
            progress_bar=job.progress_bar,
        )
    )


def train_runs(jobs: Sequence[TrainingJob], **backend_options: Any) -> list[str]:
    """Train several runs (e.g. the training seeds of an algorithm) as parallel tasks; the
    run directories in order (options: those of :func:`parallel_map`)."""
    return parallel_map(run_training_job, jobs, desc="training runs", **backend_options)
