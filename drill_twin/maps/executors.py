"""Generic executors: run ``fn(*task)`` for each task, yielding results as they finish.

Nothing here knows about maps: in-process (:func:`serial`), a pool of local ``spawn``
processes (:func:`pool`), or a Dask distributed cluster (:func:`dask`: an address such
as ``tcp://10.0.0.5:8786``, or ``local`` for a :class:`distributed.LocalCluster` on
127.0.0.1). ``fn`` and the tasks must pickle for the last two. :func:`run_tasks` picks
one. :class:`Progress` reports counts with an ETA.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Callable, Iterator, Sequence, TextIO

from ..errors import ConfigError

__all__ = ["serial", "pool", "dask", "run_tasks", "Progress", "SCHEDULER_SCHEMES"]

#: Address schemes a Dask scheduler listens on (besides ``local``).
SCHEDULER_SCHEMES = ("tcp://", "tls://", "ws://", "wss://", "inproc://", "ucx://")

Task = Sequence[Any]


def serial(fn: Callable[..., Any], tasks: Sequence[Task]) -> Iterator[Any]:
    for t in tasks:
        yield fn(*t)


def _init_worker() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and terminates us


def pool(fn: Callable[..., Any], tasks: Sequence[Task], workers: int) -> Iterator[Any]:
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    p = ctx.Pool(workers, initializer=_init_worker)
    try:
        pending = [p.apply_async(fn, tuple(t)) for t in tasks]
        while pending:
            for r in list(pending):
                if r.ready():
                    pending.remove(r)
                    yield r.get()
            if pending:
                pending[0].wait(0.05)
        p.close()
        p.join()
    finally:
        p.terminate()
        p.join()


def check_scheduler(scheduler: str) -> str:
    """``local`` or a scheduler address with a known scheme, else ConfigError."""
    s = str(scheduler).strip()
    if s == "local" or (s.startswith(SCHEDULER_SCHEMES) and len(s.split("://", 1)[1]) > 0):
        return s
    raise ConfigError(f"--scheduler {scheduler!r}: give 'local' or an address such as tcp://host:8786")


def dask(fn: Callable[..., Any], tasks: Sequence[Task], scheduler: str, workers: int) -> Iterator[Any]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as err:  # pragma: no cover - pinned dependency
        raise ConfigError("--scheduler needs the 'distributed' package") from err
    scheduler = check_scheduler(scheduler)
    cluster = None
    try:
        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from err
    try:
        columns = [list(c) for c in zip(*tasks)] if tasks else []
        futures = client.map(fn, *columns, pure=False) if tasks else []
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.cancel(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_tasks(fn: Callable[..., Any], tasks: Sequence[Task], *, workers: int = 1,
              scheduler: str | None = None) -> Iterator[Any]:
    """The results of ``fn(*task)`` in completion order, on the executor the arguments pick."""
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    if not tasks:
        return iter(())
    if scheduler is not None:
        return dask(fn, tasks, scheduler, workers)
    if workers > 1 and len(tasks) > 1:
        return pool(fn, tasks, min(workers, len(tasks)))
    return serial(fn, tasks)


class Progress:
    """A bar with ETA on a terminal; plain periodic lines otherwise."""

    def __init__(self, total: int, already: int, stream: TextIO | None = None, every_s: float = 10.0,
                 label: str = "severity-map", unit: str = "points") -> None:
        self.total, self.count, self.start_count = total, already, already
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self.last = -math.inf
        self.every_s = every_s
        self.label, self.unit = label, unit

    def _eta(self) -> str:
        new = self.count - self.start_count
        if new <= 0:
            return "?"
        rate = (time.monotonic() - self.t0) / new
        return _fmt_s(rate * (self.total - self.count))

    def update(self, n: int = 1) -> None:
        self.count += n
        now = time.monotonic()
        if self.tty:
            w = 30
            k = int(w * self.count / max(1, self.total))
            self.stream.write(f"\r[{'#' * k}{'.' * (w - k)}] {self.count}/{self.total} {self.unit}, "
                              f"elapsed {_fmt_s(now - self.t0)}, ETA {self._eta()}   ")
            if self.count >= self.total:
                self.stream.write("\n")
            self.stream.flush()
        elif now - self.last >= self.every_s or self.count >= self.total:
            self.last = now
            self.stream.write(f"{self.label}: {self.count}/{self.total} {self.unit}, elapsed {_fmt_s(now - self.t0)}, "
                              f"ETA {self._eta()}\n")
            self.stream.flush()


def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"
