"""Executors: a campaign's work units in this process, in a local process pool, or on Dask.

Each yields the rows of every task as it finishes. A pool worker that dies (a detector cannot
kill one: those are sandboxed) loses no run: its units run again, one per message.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from typing import Any

from ...allocator import tune_allocator
from ...defaults import LOCKSTEP_LANES
from ...detect.sandbox import watch_parent
from ...errors import InputError
from .execute import Task, _crashed_rows, execute_pipeline, execute_tasks

#: A campaign worker that dies (not a detector: those are sandboxed) is replaced this often.
MAX_POOL_RESTARTS = 3
#: Tasks queued per worker: enough that no worker waits for the parent, few enough that the
#: parent holds a handful of results at a time.
IN_FLIGHT_PER_WORKER = 4
#: Work units a pool worker receives in one message: each message to a worker and back costs
#: the parent ~0.3 ms of CPU (the pool's threads, pipes and wake-ups), as much as a few rows.
UNITS_PER_BATCH = 4
#: Seconds to reach a Dask scheduler before giving up with one line.
SCHEDULER_TIMEOUT_S = 10


def _units(tasks: Sequence[Task], workers: int = 1, lanes: int = LOCKSTEP_LANES) -> list[tuple[Task, ...]]:
    """The tasks in order, in units of up to ``lanes`` consecutive ones (see execute_tasks).

    A unit's runs are integrated in lockstep. A campaign too small to give every one of the
    ``workers`` full units gets smaller ones, so that no worker is left idle.
    """
    size = max(1, min(lanes, len(tasks) // max(1, workers)))
    return [tuple(tasks[i : i + size]) for i in range(0, len(tasks), size)]


def execute_all(tasks: list[Task], jobs: int | None, scheduler: str | None) -> Iterable[list[dict[str, Any]]]:
    """Yield the rows of each task as it finishes (order of completion).

    Parameters
    ----------
    tasks : list of Task
        What to compute.
    jobs : int, optional
        Local worker processes (default: all cores); 1 runs in this process.
    scheduler : str, optional
        A Dask scheduler's address; overrides ``jobs``.

    Yields
    ------
    list of dict
        One task's rows.
    """
    if not tasks:
        return
    tune_allocator()  # here, and so in the pool workers forked from here
    if scheduler:
        yield from _execute_dask(tasks, scheduler)
        return
    jobs = min(jobs or os.cpu_count() or 1, len(tasks))  # never more workers than tasks
    units = _units(tasks, jobs)
    jobs = min(jobs, len(units))
    if jobs <= 1:
        # In this process, the next unit is simulated while the children filter this one: the
        # plant and the filters then use two cores at --jobs 1.
        for rows in execute_pipeline(units):
            yield from rows
        return
    ctx = get_context("fork") if sys.platform.startswith("linux") else None
    pending = dict(enumerate(units))
    restarts = 0
    while pending:
        broken = False
        # watch_parent: workers exit with the main process, even after kill -9 of it.
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_start) as pool:
            # A bounded number in flight: 100 000 runs do not become 100 000 futures holding
            # their rows (memory flat in the number of runs).
            limit = IN_FLIGHT_PER_WORKER * jobs
            # After a worker died, one unit per message too: its batch-mates are not lost with it.
            queue = _batches(list(pending), limit, UNITS_PER_BATCH if not restarts else 1)
            futures: dict[Any, list[int]] = {}
            try:
                submitted_all = _top_up(pool, futures, queue, pending, limit)
            except KeyboardInterrupt:
                _stop_now(pool)
                raise
            while futures:
                try:
                    done, _ = wait(futures, return_when=FIRST_COMPLETED)
                except KeyboardInterrupt:  # Ctrl-C: the rows written so far stay; the rest stops now
                    _stop_now(pool)
                    raise
                for fut in done:
                    batch = futures.pop(fut)
                    try:
                        results = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    for i, rows in zip(batch, results, strict=True):
                        del pending[i]
                        yield from rows
                if broken:
                    break
                if submitted_all:
                    # Rows have been written; the workers have the last batches: this process
                    # would only wait, so it imports what the summary needs now.
                    _import_summary_modules()
                submitted_all = _top_up(pool, futures, queue, pending, limit)
        if broken:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                for unit in pending.values():
                    for t in unit:
                        yield _crashed_rows(t, "campaign worker process died repeatedly on this run")
                return
            # Alone from now on: a run that kills its worker must not take its batch-mates with it.
            singles = [(t,) for unit in pending.values() for t in unit]
            pending = dict(enumerate(singles))


def _worker_start() -> None:
    """A campaign worker: Ctrl-C is the main process's to handle (it stops the workers); the
    worker exits with the main process, even after kill -9 of it."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch_parent()


def _stop_now(pool: Any) -> None:
    """Kill the pool's workers (their sandboxes end with them) instead of waiting for their runs."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        try:
            proc.kill()
        except OSError:
            pass
    pool.shutdown(wait=False, cancel_futures=True)


def _batches(indices: list[int], in_flight: int, most: int = UNITS_PER_BATCH) -> Iterator[list[int]]:
    """The work units' indices in consecutive batches of up to ``most``, fewer when the
    campaign is too small to keep ``in_flight`` batches of that size going."""
    size = max(1, min(most, len(indices) // max(1, 2 * in_flight)))
    for k in range(0, len(indices), size):
        yield indices[k : k + size]


def execute_units(units: Sequence[Sequence[Task]]) -> list[list[list[dict[str, Any]]]]:
    """:func:`execute_tasks` of each work unit, in one call (one message to and from a worker).

    Not pipelined: with a worker per core the cores are busy already, and a worker that
    simulates while its children filter only adds processes competing for them (it measured
    slower at ``--jobs 2`` on 2 cores: docs/benchmarks.md).
    """
    return [execute_tasks(unit) for unit in units]


def _top_up(
    pool: Any,
    futures: dict[Any, list[int]],
    queue: Iterator[list[int]],
    pending: dict[int, tuple[Task, ...]],
    limit: int,
) -> bool:
    """Submit queued batches of work units until ``limit`` are in flight; True once the queue
    is empty."""
    while len(futures) < limit:
        batch = next(queue, None)
        if batch is None:
            return True
        futures[pool.submit(execute_units, [pending[i] for i in batch])] = batch
    return False


def _import_summary_modules() -> None:
    """Import pandas and scipy.stats (~1.1 s together), which the summary needs once the runs
    are done, while the pool workers run the last of them (once per process: later calls find
    them imported)."""
    from ...score import stats, summary  # noqa: F401  (summary imports pandas)

    stats._scipy_stats()


def _execute_on_worker(unit: tuple[Task, ...], log_dir: str | None) -> list[list[dict[str, Any]]]:
    """A unit's rows on a Dask worker; plugins' output goes to the campaign's logs when the
    worker sees its results folder (a shared filesystem), else to the worker's stderr."""
    from pathlib import Path

    from ...detect.sandbox import logs

    tune_allocator()
    folder = None if log_dir is None else Path(log_dir)
    logs.LOG_DIR = folder if folder is not None and folder.parent.is_dir() else None
    return execute_tasks(unit)


def _execute_dask(tasks: list[Task], scheduler: str) -> Iterable[list[dict[str, Any]]]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:  # pragma: no cover - depends on the environment
        raise InputError("--scheduler", "", "Dask is not installed", "pip install 'fddbench[dask]'") from None
    if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")):
        raise InputError("--scheduler", scheduler, "not a scheduler address", "tcp://HOST:PORT")
    try:
        client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
    except (OSError, TimeoutError) as exc:
        raise InputError(
            "--scheduler",
            scheduler,
            f"cannot reach the Dask scheduler within {SCHEDULER_TIMEOUT_S} s ({exc})",
        ) from None
    except ValueError as exc:
        raise InputError(
            "--scheduler", scheduler, f"bad scheduler address ({exc})", "tcp://HOST:PORT"
        ) from None
    from ...detect.sandbox import logs

    log_dir = None if logs.LOG_DIR is None else str(logs.LOG_DIR)
    with client:
        # As many in flight as the cluster has threads (times IN_FLIGHT_PER_WORKER), topped up
        # as tasks finish: the scheduler and this process hold a bounded number of results.
        threads = max(1, sum(client.nthreads().values()))
        limit = IN_FLIGHT_PER_WORKER * threads
        queue = iter(_units(tasks, threads))
        index: dict[Any, tuple[Task, ...]] = {}

        def submit() -> Any:
            unit = next(queue, None)
            if unit is None:
                return None
            fut = client.submit(_execute_on_worker, unit, log_dir, pure=False)
            index[fut.key] = unit
            return fut

        first = [f for f in (submit() for _ in range(limit)) if f is not None]
        running = dask_completed(first)
        for fut in running:
            unit = index.pop(fut.key)
            try:
                yield from fut.result()
            except Exception as exc:  # a Dask worker that died on this unit
                for t in unit:
                    yield _crashed_rows(t, f"Dask task failed: {type(exc).__name__}: {exc}")
            fut.release()
            nxt = submit()
            if nxt is not None:
                running.add(nxt)
