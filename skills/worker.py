"""Long work off the tick: planning and perception run in a `Job`, the behaviour polls it.

A behaviour's `update` must return within a tick, but OMPL planning or a perception query can
take longer. A `Job` runs such a callable and the behaviour polls `job.done` on later ticks;
`terminate` calls `job.cancel()`, which sets the `threading.Event` the callable was handed (the
OMPL termination condition and the perception request watch it) and forgets the result.

Determinism. In lock-step simulation a thread that finishes "some ticks later" depending on host
load would make two runs of one seed differ. So a `Worker` has two modes:

- `deterministic=True` (simulation, tests): the callable runs synchronously inside `submit`, in
  the ticking thread; its result is there on the same tick. Simulated time does not advance while
  it runs, exactly as if planning were instantaneous, and the run log is identical run to run.
  Pre-emption can still happen at any tick boundary; the cancel event is still passed, so a
  callable that is given an already-set event (or a wall-clock budget) stops at once.
- `deterministic=False` (hardware, wall clock): the callable runs on a small thread pool and the
  behaviour keeps ticking (guards stay live, motion can be stopped) while it works.

Tests of pre-emption *during* planning use the threaded mode with a planner that blocks until
cancelled; see tests/skills/test_skills_worker.py.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Generic, TypeVar

from motion.planners import Cancelled, check_cancelled  # the planners' cancel check, one type

T = TypeVar("T")

#: A unit of long work: gets the cancel event, returns a result or raises.
Work = Callable[[threading.Event], T]

__all__ = ["Cancelled", "Job", "JobOutcome", "Work", "Worker", "check_cancelled"]


@dataclass
class JobOutcome(Generic[T]):
    """What a finished job produced: `value` or the `error` it raised."""

    value: T | None = None
    error: BaseException | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


class Job(Generic[T]):
    """One submitted piece of work. Poll `done`, then read `outcome()`; `cancel()` to abandon."""

    def __init__(self, name: str, cancel_event: threading.Event, future: Future[T]) -> None:
        self.name = name
        self.cancel_event = cancel_event
        self._future = future

    @property
    def done(self) -> bool:
        return self._future.done()

    @property
    def cancelled(self) -> bool:
        return self.cancel_event.is_set()

    def outcome(self) -> JobOutcome[T]:
        """The result; only valid once `done` is true."""
        if not self._future.done():
            raise RuntimeError(f"job {self.name!r}: outcome() before it finished")
        error = self._future.exception()
        if error is not None:
            return JobOutcome(error=error)
        return JobOutcome(value=self._future.result())

    def cancel(self) -> None:
        """Ask the work to stop (sets its event); the result, if it still comes, is ignored."""
        self.cancel_event.set()
        self._future.cancel()

    def wait(self, timeout: float | None = None) -> bool:
        """Block (wall time) until done; True if it finished. For tests and shutdown only."""
        try:
            self._future.exception(timeout=timeout)
        except Exception:
            pass
        return self._future.done()


class Worker:
    """Runs `Work` either synchronously (deterministic) or on a thread pool (wall clock)."""

    def __init__(self, deterministic: bool = True, max_threads: int = 2) -> None:
        self.deterministic = deterministic
        self._pool: ThreadPoolExecutor | None = None
        self._max_threads = max_threads
        self._lock = threading.Lock()
        self._live: set[Job[Any]] = set()

    def submit(self, name: str, work: Work[T]) -> Job[T]:
        """Start `work`; in deterministic mode it has already finished when this returns."""
        event = threading.Event()
        if self.deterministic:
            future: Future[T] = Future()
            future.set_running_or_notify_cancel()
            try:
                future.set_result(work(event))
            except BaseException as error:  # the job owns the error; the behaviour reads it
                future.set_exception(error)
            return Job(name, event, future)
        with self._lock:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self._max_threads, thread_name_prefix="geff-skill")
            job: Job[T] = Job(name, event, self._pool.submit(work, event))
            self._live.add(job)
        job._future.add_done_callback(lambda _f, j=job: self._forget(j))
        return job

    def _forget(self, job: Job[Any]) -> None:
        with self._lock:
            self._live.discard(job)

    def running(self) -> list[str]:
        """Names of threaded jobs not yet finished (deterministic jobs never appear)."""
        with self._lock:
            return sorted(j.name for j in self._live if not j.done)

    def shutdown(self) -> None:
        """Cancel everything and join the threads."""
        with self._lock:
            jobs = list(self._live)
            pool, self._pool = self._pool, None
        for job in jobs:
            job.cancel()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
