"""The real-time loop's share of the machine, free of ROS: when Python's cyclic garbage
collector may run in it, and (optionally) the SCHED_FIFO policy for its process.

:class:`QuietGC` keeps the collector out of the periods: everything built before the loop is
frozen (``gc.freeze``: never scanned again; a full collection of the plant's start-up heap,
~140 000 objects, takes about 100 ms here), automatic collection is off while the loop runs,
and the loop collects what it made at a quiet point of its choosing (just after a tick).

:func:`set_fifo_priority` puts every thread of a process (its DDS threads too; threads made
later inherit it) on SCHED_FIFO at a priority: the node's ``rt_priority`` parameter, ``drill-twin
up --rt-priority N``. On a busy machine a process at the normal policy waits behind others for
its core at every wake-up; one on SCHED_FIFO preempts them (docs/ros.md has the measured
figures). It needs root, CAP_SYS_NICE or an rtprio limit; where it is not permitted it raises
:class:`~drill_twin.errors.SchedulingError` saying so, and the node runs on at the normal policy.

``plant_node`` wraps its real-time loop in :class:`QuietGC`; ``test/test_rtsched.py`` covers both
without DDS.
"""

from __future__ import annotations

import gc
import os

from ..errors import ConfigError, SchedulingError

__all__ = ["QuietGC", "set_fifo_priority", "RT_PRIORITY_MAX"]

RT_PRIORITY_MAX = 99  # Linux's SCHED_FIFO range is 1..99


def set_fifo_priority(priority: int, pid: int | None = None) -> int:
    """SCHED_FIFO at ``priority`` (1-99) for every thread of process ``pid`` (default: this one);
    the number of threads set. Raises SchedulingError where the policy is not permitted (or not on
    this OS), ConfigError for a priority out of range."""
    if isinstance(priority, bool) or not isinstance(priority, int) or not 1 <= priority <= RT_PRIORITY_MAX:
        raise ConfigError(f"rt_priority must be an integer in [1, {RT_PRIORITY_MAX}] (0 = the normal policy), "
                          f"got {priority!r}")
    if not hasattr(os, "sched_setscheduler") or not hasattr(os, "SCHED_FIFO"):
        raise SchedulingError(f"SCHED_FIFO {priority}: this OS has no sched_setscheduler; drop rt_priority")
    task = f"/proc/{os.getpid() if pid is None else pid}/task"
    try:
        tids = [int(t) for t in os.listdir(task)]
    except FileNotFoundError:
        raise SchedulingError(f"SCHED_FIFO {priority}: no {task} (process gone, or not Linux)") from None
    n = 0
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except PermissionError as err:
            raise SchedulingError(
                f"SCHED_FIFO {priority} not permitted here ({err.strerror or err}): run as root, give the process "
                f"CAP_SYS_NICE, or give the user an rtprio limit of at least {priority} "
                f"(/etc/security/limits.conf), or set rt_priority 0") from None
        except ProcessLookupError:  # a thread that ended meanwhile
            continue
        n += 1
    return n


class QuietGC:
    """``with QuietGC() as q:`` freezes what exists, turns automatic collection off, and turns it back
    on (as it was) after; :meth:`collect` is the loop's collection at its quiet point: the objects made
    since the freeze (young generations; every ``full_every``-th call all of them)."""

    def __init__(self, full_every: int = 10, collector: object = gc) -> None:
        self.full_every = max(1, int(full_every))
        self._gc = collector
        self._was_enabled = True
        self.collections = 0

    def __enter__(self) -> "QuietGC":
        g = self._gc
        self._was_enabled = g.isenabled()  # type: ignore[attr-defined]
        g.collect()  # type: ignore[attr-defined]
        g.freeze()  # type: ignore[attr-defined]
        g.disable()  # type: ignore[attr-defined]
        return self

    def collect(self) -> None:
        self.collections += 1
        self._gc.collect(2 if self.collections % self.full_every == 0 else 1)  # type: ignore[attr-defined]

    def __exit__(self, *exc: object) -> None:
        if self._was_enabled:
            self._gc.enable()  # type: ignore[attr-defined]
