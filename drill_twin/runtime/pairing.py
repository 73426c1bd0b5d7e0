"""Surface samples from two topics: each ``top_drive/speed`` with its period's ``top_drive/torque``.

ROS-free, with an injected clock; :mod:`drill_twin.ros.estimator_node` feeds it each message with
its writer's source timestamp and steps the filter on what it returns.

The plant publishes a period's torque just before the speed at its end, and each topic arrives in
order (one reliable writer each). The two topics do not arrive together: a reader matched late,
a retransmission or a loaded machine can put one topic hundreds of samples ahead of the other,
so how far one runs ahead says nothing about loss. A loss is only decided from order:

- a speed goes with the latest torque published before it; older torques still waiting are
  periods whose speed was lost (each a forecast with its torque, no update);
- a speed with no torque before it waits for the next torque: if that one was published after
  it, the speed's own torque was lost (a forecast with the last torque, no update), or, before
  anything was ever paired, it is a start-up sample (a reader matched after the first torques),
  not a period;
- a speed equal bit for bit to the last one, with no torque waiting, is sample 0 re-sent while
  the plant waits for its first reply: not a new period.

Only when one topic has stopped altogether (nothing of it for ``stall_s`` of wall time while the
other has waited that long) are the waiting messages taken as lost, so that a dead speed
topic still gives forecasts; the queues are also bounded at ``max_waiting`` messages.
A value of None is a rejected (non-finite) input: its period is kept, without that value.
What order cannot tell: a period's lost speed followed by the next period's lost torque reads
as one period (the torque of the first with the speed of the second), and so does a lost speed
while the speeds run ahead of the torques (the next speed comes before its torque). Without a
loss every period is paired exactly, however far apart the topics arrive.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable

__all__ = ["SurfacePairer", "Sample", "STALL_S", "MAX_WAITING"]

STALL_S = 5.0  # [s, wall] one topic silent this long while the other waits: its messages are taken as lost
MAX_WAITING = 5000  # messages one topic may have waiting (the readers' depth)

Clock = Callable[[], float]


@dataclass(frozen=True)
class Sample:
    """One period for the filter: the torque applied over it [N m] and the speed at its end [rad/s],
    None when the speed is lost or rejected (a forecast without an update)."""

    torque_nm: float
    speed_rad_s: float | None


class SurfacePairer:
    """Pairs torques and speeds by their writers' source timestamps [ns]; see the module text."""

    def __init__(self, clock: Clock, stall_s: float = STALL_S, max_waiting: int = MAX_WAITING) -> None:
        self._clock = clock
        self.stall_s = float(stall_s)
        self.max_waiting = int(max_waiting)
        # (source timestamp [ns], value or None, arrival [s]) in arrival (= publication) order
        self._torques: deque[tuple[int, float | None, float]] = deque()
        self._speeds: deque[tuple[int, float | None, float]] = deque()
        self._last_speed: float | None = None
        self._last_torque = 0.0
        self._last_torque_at: float | None = None  # arrivals [s]: which topic has gone silent
        self._last_speed_at: float | None = None
        self.ignored_speeds = 0  # start-up samples and sample 0 re-sent: not periods
        self.stalled = 0  # messages taken as lost because the other topic went silent

    @property
    def waiting(self) -> tuple[int, int]:
        """(torques, speeds) waiting for their other half."""
        return len(self._torques), len(self._speeds)

    def torque(self, stamp_ns: int, value: float | None) -> list[Sample]:
        now = self._clock()
        self._torques.append((int(stamp_ns), value, now))
        self._last_torque_at = now
        return self._pair(now)

    def speed(self, stamp_ns: int, value: float | None) -> list[Sample]:
        now = self._clock()
        self._speeds.append((int(stamp_ns), value, now))
        self._last_speed_at = now
        return self._pair(now)

    def _torque_sample(self, u: float | None, w: float | None) -> Sample:
        if u is None:  # a rejected torque: the period is forecast with the last one, without an update
            return Sample(self._last_torque, None)
        self._last_torque = u
        return Sample(u, w)

    def _silent(self, last_at: float | None, waited_since: float, now: float) -> bool:
        """The other topic has sent nothing for ``stall_s`` and the oldest waiting message is as old."""
        quiet_since = waited_since if last_at is None else max(last_at, waited_since)
        return now - quiet_since >= self.stall_s

    def _pair(self, now: float) -> list[Sample]:
        out: list[Sample] = []
        while self._speeds:
            ts, w, at = self._speeds[0]
            n_before = 0
            for tt, _, _ in self._torques:  # in publication order
                if tt > ts:
                    break
                n_before += 1
            if n_before:
                for _ in range(n_before - 1):  # older torques still waiting: their speeds were lost
                    _, u, _ = self._torques.popleft()
                    out.append(self._torque_sample(u, None))
                _, u, _ = self._torques.popleft()
                self._speeds.popleft()
                if w is not None:
                    self._last_speed = w
                out.append(self._torque_sample(u, None if u is None else w))
                continue
            if not self._torques:
                if w is not None and w == self._last_speed:
                    self._speeds.popleft()
                    self.ignored_speeds += 1  # sample 0 re-sent: no new period
                    continue
                if len(self._speeds) <= self.max_waiting and not self._silent(self._last_torque_at, at, now):
                    break  # its torque may still be on its way
                self.stalled += 1
            # the next torque was published after this speed (or none for too long): its own was lost
            self._speeds.popleft()
            if self._last_speed is None:
                self.ignored_speeds += 1  # before anything was paired (a reader matched late): not a period
            else:
                out.append(Sample(self._last_torque, None))
        # torques with no speed: wait for a speed, unless the speeds have stopped
        while self._torques and (len(self._torques) > self.max_waiting
                                 or self._silent(self._last_speed_at, self._torques[0][2], now)):
            _, u, _ = self._torques.popleft()
            self.stalled += 1
            out.append(self._torque_sample(u, None))
        return out
