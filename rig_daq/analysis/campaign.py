"""Fit campaigns (spec §4.2): many independent annealing solutions, or the weight grid's fits, run
through Dask distributed — on a local cluster of this machine's cores started and stopped here,
or on the lab's own scheduler (``scheduler="tcp://host:8786"``).

Each solution is deterministic for its seed, so a campaign's result does not depend on where or
in which order its solutions ran; a worker lost mid-campaign has its tasks run again elsewhere
(the scheduler's own retry). Progress: a bar of solutions done with an ETA (plain lines in a log).
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from .fit import FitResult, Problem, Weights, anneal_once, fit_lsq

CONNECT_TIMEOUT_S = 5.0
# A campaign's cluster is batch work: no statistical profiler sampling each worker's stack every 10 ms,
# no event-loop tick every 20 ms, system figures every 5 s. An idle scheduler and two workers took 3.6
# CPU-s in 30 s with Dask's defaults and 0.8 s with these (tests/conftest.py starts its clusters so too).
QUIET_CLUSTER = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "5s"}


def quiet_cluster_env() -> dict[str, str]:
    """QUIET_CLUSTER as the environment of a `dask scheduler` or `dask worker` process."""
    return {"DASK_" + key.upper().replace(".", "__").replace("-", "_"): str(value)
            for key, value in QUIET_CLUSTER.items()}


class CampaignError(OSError):
    """The cluster could not be reached or used; nothing was written."""


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A distributed Client: on ``scheduler``, or on a local cluster of processes (one per core)."""
    import dask
    from distributed import Client, LocalCluster

    dask.config.set({"distributed.comm.timeouts.connect": f"{CONNECT_TIMEOUT_S:g}s"})
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {scheduler} within {CONNECT_TIMEOUT_S:g} s "
                                f"({type(exc).__name__}): is `dask scheduler` running there, and the port open?") \
                from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    dask.config.set(QUIET_CLUSTER)   # the local cluster's workers get this process's config
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        yield client


def _anneal(problem: Problem, seed: int, schedule: dict[str, float]) -> FitResult:
    return anneal_once(problem, seed, **schedule)


def _lsq(problem: Problem) -> FitResult:
    return fit_lsq(problem)


def _same(problem: Problem) -> Problem:
    return problem


Progress = Callable[[int, int], None]   # (done, total)


def progress_bar(what: str) -> Progress:
    """Counts done items; a rich bar with an ETA on a terminal, a line per tenth otherwise."""
    state: dict[str, Any] = {"shown": 0, "start": time.monotonic(), "bar": None}

    def show(done: int, total: int) -> None:
        if sys.stderr.isatty():
            if state["bar"] is None:
                from rich.console import Console
                from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

                state["bar"] = Progress(TextColumn(what), BarColumn(), MofNCompleteColumn(), TextColumn("ETA"),
                                        TimeRemainingColumn(), console=Console(stderr=True), transient=True)
                state["task"] = state["bar"].add_task(what, total=total)
                state["bar"].start()
            state["bar"].update(state["task"], completed=done)
            if done >= total:
                state["bar"].stop()
            return
        if done >= total or done - state["shown"] >= max(1, total // 10):
            elapsed = time.monotonic() - state["start"]
            eta = elapsed / done * (total - done) if done else float("nan")
            print(f"{what}: {done}/{total} done, {elapsed:.0f} s, ETA {eta:.0f} s", file=sys.stderr, flush=True)
            state["shown"] = done
    return show


def _gather(client: Any, futures: list[Any], progress: Progress | None) -> list[Any]:
    from distributed import as_completed

    for done, _ in enumerate(as_completed(futures), start=1):
        if progress is not None:
            progress(done, len(futures))
    return client.gather(futures)


def _shared(client: Any, problem: Problem) -> Any:
    """The problem as a task of its own, sent once: if the worker holding it is lost, the scheduler
    makes it again from the task (scattered data would be lost with it)."""
    return client.submit(_same, problem)


def anneal_campaign(problem: Problem, seeds: Sequence[int], scheduler: str | None = None,
                    workers: int | None = None, progress: Progress | None = None,
                    **schedule: float) -> list[FitResult]:
    """One annealing solution per seed, in seed order, wherever the cluster ran them."""
    with dask_client(scheduler, workers) as client:
        return _anneal_all(client, _shared(client, problem), seeds, progress, schedule)


def _anneal_all(client: Any, shared: Any, seeds: Sequence[int], progress: Progress | None,
                schedule: dict[str, float]) -> list[FitResult]:
    # the compiled cost built (or loaded) here first: workers that share this install's cache (a local
    # cluster, a lab's cluster on one machine) then load it, not each compile it at once (~9 s each)
    from . import fastcost

    fastcost.ready()
    futures = [client.submit(_anneal, shared, int(seed), dict(schedule), key=f"anneal-{seed}-{shared.key}",
                             retries=2) for seed in seeds]
    return _gather(client, futures, progress)


@dataclass(frozen=True)
class StoredRuns:
    """Runs a worker loads itself, from their folders in the store (their Parquet twins)."""

    folders: tuple[str, ...]
    dof: int
    weights: Weights
    warm_starts: bool = False   # fit runs that started warm too


def _load_stored(runs: StoredRuns) -> tuple[Problem, str]:
    """On a worker: the problem from the store's files, and where it was made."""
    from distributed import get_worker

    from .runs import load_runs, power_average

    try:
        loaded, skipped = load_runs(list(runs.folders), runs.warm_starts)
        problem = Problem(power_average(loaded), runs.dof, runs.weights, skipped=tuple(skipped))
    except ValueError as exc:   # the selection cannot be fitted: a word for the client, not a worker's traceback
        return None, str(exc)
    return problem, get_worker().address


def _problem(loaded: tuple[Problem, str]) -> Problem:
    return loaded[0]


def anneal_stored(runs: StoredRuns, seeds: Sequence[int], scheduler: str | None = None, workers: int | None = None,
                  progress: Progress | None = None, **schedule: float) -> tuple[list[FitResult], Problem, str]:
    """A campaign whose workers read the runs from the store themselves (the client sends paths, not
    data); the solutions, the problem and the worker that read the files."""
    with dask_client(scheduler, workers) as client:
        loaded = client.submit(_load_stored, runs, key=f"load-stored-{abs(hash(runs))}", retries=2)
        problem, worker = loaded.result()   # the selection first: no solution starts on one that cannot be fitted
        if problem is None:
            from .runs import AnalysisError

            raise AnalysisError(worker)
        shared = client.submit(_problem, loaded, key=f"problem-{loaded.key}")
        return _anneal_all(client, shared, seeds, progress, schedule), problem, worker


def weights_campaign(problems: dict[tuple[float, float], Problem], scheduler: str | None = None,
                     workers: int | None = None,
                     progress: Progress | None = None) -> dict[tuple[float, float], FitResult]:
    """One lsq fit per (W_b, W_r) pair, each from the same start (no pair depends on another)."""
    with dask_client(scheduler, workers) as client:
        pairs = list(problems)
        futures = [client.submit(_lsq, problems[p], key=f"lsq-{p[0]}-{p[1]}-{id(problems)}", retries=2)
                   for p in pairs]
        return dict(zip(pairs, _gather(client, futures, progress), strict=True))


def grid_problems(wheels: dict, dof: int, grid: tuple[float, ...] | None = None) -> dict[tuple[float, float], Problem]:
    grid = tuple(round(0.1 * k, 1) for k in range(1, 11)) if grid is None else grid
    return {(wb, wr): Problem(wheels, dof, Weights(wb, wr)) for wb in grid for wr in grid if wb > 0 and wr > 0}


def summarise_campaign(problem: Problem, results: list[FitResult], seeds: Sequence[int]) -> dict[str, Any]:
    """What the dissertation shows of a campaign: each solution's RMSE, the best, the mean
    solution (parameters averaged in the fit's scaled coordinates) and each parameter's spread."""
    u = np.array([r.u for r in results])
    mean_u = u.mean(axis=0)
    x = np.array([problem.unscale(row) for row in u])
    best = int(np.argmin([r.rmse_pct for r in results]))
    return {
        "solutions": [{"seed": int(s), "rmse_pct": round(r.rmse_pct, 4)} for s, r in zip(seeds, results, strict=True)],
        "best": {"seed": int(seeds[best]), "rmse_pct": round(results[best].rmse_pct, 4)},
        "mean": {"rmse_pct": round(problem.rmse(mean_u), 4),
                 "parameters": {n: float(v) for n, v in zip(problem.names, problem.unscale(mean_u), strict=True)}},
        "rmse_pct": {"mean": round(float(np.mean([r.rmse_pct for r in results])), 4),
                     "std": round(float(np.std([r.rmse_pct for r in results])), 4)},
        "spread": {n: {"min": float(x[:, k].min()), "max": float(x[:, k].max()), "mean": float(x[:, k].mean()),
                       "std": float(x[:, k].std()), "bounds": [float(problem.low[k]), float(problem.high[k])]}
                   for k, n in enumerate(problem.names)},
    }
