"""Chunked sweeps (layouts x plants/flight conditions) through a concurrent.futures executor.

Work is cut into chunks fixed by position (``chunk_size`` layouts per task,
for each plant x flight condition), so every executor runs exactly the same
computations and gives identical numbers:

- ``serial``: in this process (:class:`SerialExecutor`);
- ``process`` (default): a local :class:`~concurrent.futures.ProcessPoolExecutor`
  (spawned workers, safe next to threads and ROS);
- ``dask``: a ``dask.distributed`` cluster through ``Client.get_executor()``;
  ``scheduler`` is its address (``tcp://host:8786``); without one an
  in-process cluster on 127.0.0.1 is started.

A sweep whose whole work (tasks x layouts) fits in one chunk runs in-process
whatever the executor: starting workers would dominate. The chunks, and so
the numbers, are the same either way.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.layouts.evaluate import PlantCompliance, SubjectTable, evaluate_choice

__all__ = [
    "EXECUTORS",
    "DEFAULT_CHUNK",
    "SerialExecutor",
    "open_executor",
    "SweepTask",
    "sweep",
    "Progress",
]

EXECUTORS = ("serial", "process", "dask")
DEFAULT_CHUNK = 16384


class SerialExecutor(cf.Executor):
    """A concurrent.futures executor that runs each call at submission, in this process."""

    def submit(self, fn: Callable, /, *args, **kwargs) -> cf.Future:  # type: ignore[override]
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - delivered through the future
            fut.set_exception(exc)
        return fut


@contextlib.contextmanager
def open_executor(kind: str = "process", workers: int | None = None,
                  scheduler: str | None = None, connect_timeout_s: float = 10.0) -> Iterator[cf.Executor]:
    """Context manager yielding an executor of ``kind`` (see module doc)."""
    if scheduler is not None:
        kind = "dask"
    if kind not in EXECUTORS:
        raise InputError(f"executor {kind!r}: expected one of {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if kind == "serial":
        yield SerialExecutor()
    elif kind == "process":
        ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        try:
            yield ex
        finally:
            ex.shutdown(wait=True, cancel_futures=True)
    else:
        try:
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - dask is a declared dependency
            raise InputError("the dask executor needs dask[distributed] installed") from None
        with contextlib.ExitStack() as stack:
            if scheduler is None:
                cluster = stack.enter_context(
                    LocalCluster(n_workers=1, threads_per_worker=workers or 1, processes=False,
                                 protocol="tcp://", host="127.0.0.1", scheduler_port=0,
                                 dashboard_address=None)
                )
                address = cluster.scheduler_address
            else:
                address = scheduler
            try:
                client = stack.enter_context(Client(address, timeout=connect_timeout_s))
            except (OSError, TimeoutError) as exc:
                raise InputError(f"--scheduler {address!r}: cannot connect to a Dask scheduler ({exc})") from None
            yield client.get_executor()


@dataclass(frozen=True, eq=False)
class SweepTask:
    """One plant at one flight condition with the subject tables at its harmonics."""

    compliance: PlantCompliance
    tables: tuple[SubjectTable, ...]


def _run_chunk(task: SweepTask, choice: np.ndarray) -> np.ndarray:
    return evaluate_choice(task.compliance, task.tables, choice)


class Progress:
    """A tiny progress line on stderr, shown only once a run has taken > ``delay_s``."""

    def __init__(self, total: int, label: str = "ranking", delay_s: float = 1.0,
                 stream=None, enabled: bool = True) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.delay_s = delay_s
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.done = 0
        self.shown = False
        self._last = 0.0
        self._lock = threading.Lock()

    def update(self, n: int = 1) -> None:
        with self._lock:
            self.done += n
            now = time.perf_counter()
            if not self.enabled or now - self.t0 < self.delay_s:
                return
            if self.shown and now - self._last < 0.2 and self.done < self.total:
                return
            self._last = now
            self.shown = True
            frac = self.done / self.total
            bar = "#" * int(30 * frac)
            end = "\r" if self.stream.isatty() else "\n"
            self.stream.write(
                f"{self.label}: [{bar:<30}] {100 * frac:5.1f}% ({self.done}/{self.total}) "
                f"{now - self.t0:6.1f} s{end}"
            )
            self.stream.flush()

    def close(self) -> None:
        if self.shown and self.stream.isatty():
            self.stream.write("\n")
            self.stream.flush()


def sweep(
    tasks: Sequence[SweepTask],
    choice: np.ndarray,
    executor: cf.Executor | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    progress: Progress | Callable[[int], None] | None = None,
) -> np.ndarray:
    """a_w of every layout for every task: [n_task x n_case x L x n_cols].

    Every task must have the same number of load cases. ``progress`` is told
    ``update(1)`` (or called with 1) per finished chunk.
    """
    choice = np.ascontiguousarray(choice, dtype=np.intp)
    if chunk_size < 1:
        raise InputError(f"chunk size must be >= 1, got {chunk_size}")
    L = choice.shape[0]
    starts = list(range(0, L, chunk_size)) or [0]
    n_chunks = len(tasks) * len(starts)
    if executor is None or len(tasks) * L <= chunk_size:
        executor = SerialExecutor()  # all the work fits in one chunk: workers would only add start-up
    tick = progress.update if isinstance(progress, Progress) else progress
    results: dict[tuple[int, int], np.ndarray] = {}
    futures = {}
    for t, task in enumerate(tasks):
        for c, s in enumerate(starts):
            fut = executor.submit(_run_chunk, task, choice[s : s + chunk_size])
            futures[fut] = (t, c)
    for fut in cf.as_completed(futures):
        results[futures[fut]] = fut.result()
        if tick is not None:
            tick(1)
    per_task = [np.concatenate([results[(t, c)] for c in range(len(starts))], axis=1) for t in range(len(tasks))]
    return np.stack(per_task, axis=0)
