"""When Python's cyclic garbage collector may run in the real-time loop, free of ROS.

:class:`QuietGC` keeps the collector out of the periods: everything built before the loop is
frozen (``gc.freeze``: never scanned again; a full collection of the plant's start-up heap,
~140 000 objects, takes about 100 ms here), automatic collection is off while the loop runs,
and the loop collects what it made at a quiet point of its choosing (just after a tick).

``plant_node`` wraps its real-time loop in it; ``test/test_rtsched.py`` covers it without DDS.
"""

from __future__ import annotations

import gc

__all__ = ["QuietGC"]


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
