"""ROS-free timing state machines of the plant, each with an injected clock (times are passed in).

- :class:`RealtimePacer`: when the next real-time tick is due (an absolute deadline), how many
  control periods it must step (and when sim time is let slip rather than race to catch up);
- :class:`MonitorBatcher`: the ``twin/monitor`` rows buffered between batches, a batch every
  ``period_s`` of wall time, buffering only while someone reads them.

``plant_node`` wires them to its loop and publishers; ``test/test_pacing.py`` drives them with
made-up times, without DDS.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["RealtimePacer", "Due", "MonitorBatcher", "MAX_CATCH_UP"]

MAX_CATCH_UP = 5  # periods stepped in one late tick before sim time is let slip


@dataclass(frozen=True)
class Due:
    """What one tick must do: step ``steps`` periods; ``missed`` (more than one was due: a
    deadline miss); ``slipped`` periods given up (sim time now lags wall time by that much more)."""

    steps: int
    missed: bool = False
    slipped: int = 0


class RealtimePacer:
    """State k of the run is due at ``t0 + (k - step0) * period_s`` of wall time (a tick 5 % of a
    period early counts as on time). A tick more than ``max_catch_up`` periods behind steps one
    period and starts a new time base there: sim time slips rather than races."""

    def __init__(self, period_s: float, max_catch_up: int = MAX_CATCH_UP) -> None:
        if not period_s > 0 or max_catch_up < 1:
            raise ValueError(f"period_s must be > 0 and max_catch_up >= 1, got {period_s}, {max_catch_up}")
        self.period_s = float(period_s)
        self.max_catch_up = int(max_catch_up)
        self.t0 = 0.0
        self.step0 = 0

    def start(self, now: float, steps: int = 0) -> None:
        """State ``steps`` is now (the clock starts)."""
        self.t0, self.step0 = float(now), int(steps)

    def next_due(self, steps: int) -> float:
        """Wall time at which state ``steps + 1`` is due (the loop's next absolute deadline; a tick
        then steps at least one period)."""
        return self.t0 + (steps + 1 - self.step0) * self.period_s

    def tick(self, now: float, steps: int) -> Due:
        """The tick at wall time ``now``, with ``steps`` periods stepped so far."""
        due = self.step0 + int((now - self.t0) / self.period_s + 0.05) - steps
        if due < 1:
            return Due(0)
        if due > self.max_catch_up:
            self.t0, self.step0 = float(now), steps + 1
            return Due(1, missed=True, slipped=due - 1)
        return Due(due, missed=due > 1)


@dataclass
class MonitorBatcher:
    """Rows of the monitor stream, flat, since the last batch.

    :meth:`add` buffers a row while :attr:`on` (a reader was there at the last batch; from the
    start, so a viewer matched before step 0 gets the run from step 0); :meth:`take` returns the
    batch to publish when one is due (every ``period_s`` [wall], and at the end) and whether
    anyone reads, which decides whether the next rows are buffered."""

    period_s: float
    on: bool = True
    rows: list[float] = field(default_factory=list)
    _next: float = 0.0

    def add(self, now: float, row: tuple[float, ...]) -> None:
        if not self._next:
            self._next = now + self.period_s
        if self.on:
            self.rows.extend(row)

    def due(self, now: float, final: bool = False) -> bool:
        return final or now >= self._next

    def take(self, now: float, readers: bool) -> list[float] | None:
        """The batch (None when empty or nobody reads); the next is due ``period_s`` from ``now``."""
        self._next = now + self.period_s
        self.on = readers
        batch, self.rows = self.rows, []
        return batch if batch and readers else None
