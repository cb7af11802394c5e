"""Run a campaign's trials in parallel: local worker processes, or Ray tasks on a cluster.

Both back ends call the same `run_trial` with the same arguments, and a trial depends only
on its seed, so they give identical outcomes (wall-clock times aside). Results come back in
seed order whatever order the trials finish in. Ray is optional (`contactplan[ray]`); it
is imported only when asked for. Every Ray node needs the task files at the same path (a
shared checkout, or a Ray runtime environment that provides one).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from contactplan.campaign.trial import run_trial
from contactplan.parallel import exit_with_parent

Progress = Callable[[int, int], None]


def trial_seeds(first: int, trials: int) -> list[int]:
    """The seeds of a campaign: `first`, `first + 1`, ... (each re-runs alone by its seed)."""
    if trials < 1:
        raise ValueError(f"a campaign needs at least one trial, got {trials}")
    if first < 0:
        raise ValueError(f"the first seed must be >= 0, got {first}")
    return list(range(first, first + trials))


def _log_dir(logs: Path | None, seed: int) -> str | None:
    return None if logs is None else str(logs / f"seed_{seed}")


def run_local(
    task_path: str,
    plan: dict[str, Any],
    campaign: dict[str, Any],
    seeds: list[int],
    workers: int | None = None,
    logs: Path | None = None,
    max_time: float | None = None,
    progress: Progress | None = None,
) -> list[dict[str, Any]]:
    """Trials in `workers` fresh processes (default: all cores; 1: in this process)."""
    workers = max(1, min(workers or os.cpu_count() or 1, len(seeds)))
    outcomes: dict[int, dict[str, Any]] = {}
    if workers == 1:
        for seed in seeds:
            outcomes[seed] = run_trial(
                task_path, plan, campaign, seed, _log_dir(logs, seed), max_time
            )
            if progress is not None:
                progress(len(outcomes), len(seeds))
        return [outcomes[s] for s in seeds]
    # spawn: each worker builds its own PyBullet and pinocchio state from scratch; it ends
    # when this process dies (a killed campaign leaves no trials running)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context, initializer=exit_with_parent,
                             initargs=(os.getpid(),)) as pool:
        futures = {
            pool.submit(
                run_trial, task_path, plan, campaign, seed, _log_dir(logs, seed), max_time
            ): seed
            for seed in seeds
        }
        for future in as_completed(futures):
            outcomes[futures[future]] = future.result()
            if progress is not None:
                progress(len(outcomes), len(seeds))
    return [outcomes[s] for s in seeds]


def run_ray(
    address: str,
    task_path: str,
    plan: dict[str, Any],
    campaign: dict[str, Any],
    seeds: list[int],
    logs: Path | None = None,
    max_time: float | None = None,
    progress: Progress | None = None,
) -> list[dict[str, Any]]:
    """Trials as Ray tasks (one CPU each) on the cluster at `address` (what `ray.init`
    accepts: 'auto', 'ray://head:10001', or 'local' for a fresh single-machine cluster)."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs Ray: pip install 'contactplan[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:  # a fresh local cluster may be configured; an existing one may not
        extra = {"include_dashboard": False} if address == "local" else {}
        ray.init(address=address, log_to_driver=False, configure_logging=False, **extra)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_trial)
        plan_ref = ray.put(plan)
        pending = {
            remote.remote(task_path, plan_ref, campaign, seed, _log_dir(logs, seed), max_time): seed
            for seed in seeds
        }
        outcomes: dict[int, dict[str, Any]] = {}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                outcomes[pending.pop(ref)] = ray.get(ref)
            if progress is not None:
                progress(len(outcomes), len(seeds))
        return [outcomes[s] for s in seeds]
    finally:
        if started_here:
            ray.shutdown()
