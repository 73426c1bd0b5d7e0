"""What the dashboard shows: per twin (namespace), the last minute of the DMM stream, the
running severity, the health and controller state, sim time against wall time.

Pure Python (no rclpy): the view node feeds decoded samples in (``on_float``,
``on_clock``, ``on_diagnostics``, all with the wall time of arrival [s, monotonic]),
the dashboard server reads :meth:`TwinView.snapshot`. Thread-safe (one lock).

Rows: one per ``dmm/bit_speed`` sample, with the latest ``top_drive/speed``, ``dmm/tob``
and ``dmm/wob`` of the same DMM sample (a row is final when the next bit-speed sample
arrives, or ``pending_s`` of wall time later). Speeds are kept in rpm, TOB in N m, WOB
in N; :func:`display_units` picks kN m / kN, or N m / N at lab scale.

Time axis: the plant's sim time when its ``twin/monitor`` batches feed the view (base
``'monitor'``: :meth:`TwinView.on_monitor`, the cheap path); else the twin's sim time
while ``/clock`` is fresh (lock-step, ``play --clock``):
the ``/clock`` at the first DMM sample of the run plus ``k / dmm_rate_hz`` for sample k
(the two streams arrive on separate readers, not in step); else wall time since the
stream started (real time: sim time is wall time). Severity (Eq. 33) is the core's :func:`drill_twin.core.severity.severity_from_extrema`
over the last ``window_s`` of that time axis, with the plant's set speed.

Estimate (``estimate/*`` of an ``estimator_node``, optional): one point per
``estimate/bit_speed`` message, with the ``estimate/bit_speed_std``, ``estimate/tob`` and
``estimate/severity`` published with it (grouped by the writer's source timestamps: the
four of one sample are published together, before the next sample's), kept in SI
(rad/s, N m, -) in the snapshot's ``estimate`` list. Its time: the estimator publishes
one estimate per DMM sample, after that sample, so the first estimate of a stream goes
with the last DMM sample published before it (the plant's monitor wall time or the DMM
topic's source timestamp, against the estimate's source timestamp), and estimate j of
the stream with that sample's time plus ``j / dmm_rate_hz`` (a count, as for ``/clock``:
an estimator that falls behind a fast lock-step twin is drawn where its samples were, not
where it caught up). Without a DMM stream (a real rig: the estimate is the only bit
speed) the estimate has its own time base, ``/clock`` or wall time as above. The twin
is live while either stream flows; no estimator, no estimate points.

"Waiting": no DMM sample (and no estimate) for ``stale_s`` of wall time. Data after a wait, or time going
backwards, starts a new *epoch* (the twin restarted): the page clears its charts.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

from ..core.severity import SEVERE, severity_from_extrema
from .. import topics

__all__ = ["TwinView", "display_units", "RPM_PER_RAD_S", "split_topic", "split_estimate", "StatusRecord",
           "ESTIMATE_COLUMNS"]

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
# relative names the dashboard reads, by role
_ROLES = {topics.BIT_SPEED: "bit", topics.TOB: "tob", topics.WOB: "wob", topics.TOP_SPEED: "top"}
# the estimator's topics, by column of an estimate point (estimate/bit_speed makes the point)
_EST_COLS = {topics.ESTIMATE_BIT_SPEED: 0, topics.ESTIMATE_BIT_SPEED_STD: 1, topics.ESTIMATE_TOB: 2,
             topics.ESTIMATE_SEVERITY: 3}
# the snapshot's estimate points, SI (rad/s, N m, -); a value rejected or never received is null
ESTIMATE_COLUMNS = ("seq", "t_s", "bit_rad_s", "bit_std_rad_s", "tob_nm", "severity")
_ANCHOR_WAIT_S = 0.5  # wall time a stream's first estimate waits for the DMM sample it follows


def split_topic(name: str) -> tuple[str, str] | None:
    """``'/rig1/dmm/bit_speed'`` -> ``('/rig1', 'dmm/bit_speed')``; None for topics the dashboard ignores."""
    for rel in _ROLES:
        if name == "/" + rel or name.endswith("/" + rel):
            return name[: len(name) - len(rel) - 1], rel
    return None


def split_estimate(name: str) -> tuple[str, str] | None:
    """``'/rig1/estimate/tob'`` -> ``('/rig1', 'estimate/tob')``; None for any other topic."""
    for rel in _EST_COLS:
        if name == "/" + rel or name.endswith("/" + rel):
            return name[: len(name) - len(rel) - 1], rel
    return None


def display_units(max_abs_tob_nm: float, max_abs_wob_n: float) -> dict[str, Any]:
    """Display units: TOB in kN m, WOB in kN; at lab scale N m and N.

    Lab scale: |TOB| < 100 N m on a string under less than 10 kN (a field string spinning
    up from rest has a small TOB too, under its full WOB); WOB in N below 1 kN.
    Returns ``{'tob': unit, 'tob_scale': factor from N m, 'wob': unit, 'wob_scale': factor from N}``.
    """
    lab_tob = max_abs_tob_nm < 100.0 and max_abs_wob_n < 10e3
    lab_wob = max_abs_wob_n < 1000.0
    return {"tob": "N m" if lab_tob else "kN m", "tob_scale": 1.0 if lab_tob else 1e-3,
            "wob": "N" if lab_wob else "kN", "wob_scale": 1.0 if lab_wob else 1e-3}


@dataclass(frozen=True)
class StatusRecord:
    """One ``diagnostic_msgs/DiagnosticStatus``, decoded (level as an int 0..3)."""

    name: str
    level: int
    message: str
    hardware_id: str
    values: Mapping[str, str]


@dataclass
class _Twin:
    ns: str
    window_s: float
    rows: deque = field(default_factory=deque)  # (seq, t_s, bit_rpm, top_rpm, tob_nm, wob_n)
    sev: deque = field(default_factory=deque)  # (seq, t_s, sss)
    pending: list | None = None  # [t_s, bit_rpm, top_rpm, tob_nm, wob_n, wall_s]
    top_rpm: float | None = None
    tob_nm: float | None = None
    wob_n: float | None = None
    last_data_wall: float | None = None
    t0_wall: float = 0.0
    t0_sim: float = 0.0
    base: str = ""  # 'monitor', 'clock' or 'wall'
    epoch: int = 0
    stale: bool = True
    samples: int = 0
    plant: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)
    plant_wall: float | None = None
    controller_wall: float | None = None
    # DMM samples of this epoch: (publish time [s, the writer's clock, else arrival], t_s), for the estimate
    dmm_pub: deque = field(default_factory=lambda: deque(maxlen=4096))
    est: deque = field(default_factory=deque)  # (seq, t_s, bit_rad_s, std_rad_s, tob_nm, severity)
    est_open: deque = field(default_factory=deque)  # [n, src_s, arrival, t_s|None, [bit, std, tob, sev], [set?]*4]
    est_extra: dict = field(default_factory=dict)  # column -> deque of (src_s, value|None) not yet in a point
    est_n: int = 0  # estimate/bit_speed messages of this stream
    est_anchor: tuple | None = None  # (n, t_s): the stream's time origin
    est_own: bool = False  # the estimate has its own time base (no DMM stream): this epoch is the estimate's
    est_wall: float | None = None  # arrival of the last estimate [s, monotonic]
    est_samples: int = 0


class TwinView:
    """Aggregates the twin(s) on the graph for the dashboard (see the module docstring)."""

    def __init__(self, window_s: float = 60.0, stale_s: float = 2.0, pending_s: float = 0.1,
                 clock_fresh_s: float = 1.0, max_rows: int = 20000, dmm_rate_hz: float = 50.0) -> None:
        if not (window_s > 0 and stale_s > 0):
            raise ValueError(f"window_s ({window_s} s) and stale_s ({stale_s} s) must be > 0")
        self.window_s, self.stale_s, self.pending_s = float(window_s), float(stale_s), float(pending_s)
        self.clock_fresh_s, self.max_rows = float(clock_fresh_s), int(max_rows)
        if not dmm_rate_hz > 0:
            raise ValueError(f"dmm_rate_hz must be > 0 Hz, got {dmm_rate_hz}")
        self.dmm_period_s = 1.0 / float(dmm_rate_hz)
        self._lock = threading.Lock()
        self._twins: dict[str, _Twin] = {}
        self._seq = 0
        self._epochs = 0
        self._clock_s: float | None = None
        self._clock_wall: float | None = None
        self.rejected = 0  # non-finite or undecodable samples

    # ------------------------------------------------------------------ input
    def _twin(self, ns: str) -> _Twin:
        tw = self._twins.get(ns)
        if tw is None:
            tw = self._twins[ns] = _Twin(ns, self.window_s)
        return tw

    def on_clock(self, sim_ns: int, wall_s: float) -> None:
        with self._lock:
            self._clock_s, self._clock_wall = sim_ns * 1e-9, wall_s

    def on_float(self, topic: str, value: float, wall_s: float, src_s: float | None = None) -> None:
        """A sample of a dashboard topic (``dmm/*``, ``top_drive/speed``, ``estimate/*``, any namespace) [SI].

        ``src_s``: the writer's source timestamp [s] (places the estimate against the DMM samples);
        without it, the arrival ``wall_s`` stands in for it.
        """
        if split_estimate(topic) is not None:
            self.on_estimate(topic, value, wall_s, src_s)
            return
        where = split_topic(topic)
        if where is None:
            return
        ns, rel = where
        if not math.isfinite(value):
            self.rejected += 1
            return
        role = _ROLES[rel]
        with self._lock:
            tw = self._twin(ns)
            if tw.base == "monitor" and not tw.stale:
                return  # the plant's monitor feeds this twin (the same samples, with their sim time)
            if role == "top":
                tw.top_rpm = value * RPM_PER_RAD_S
                if tw.pending is not None:
                    tw.pending[2] = tw.top_rpm
                return
            if role == "tob":
                tw.tob_nm = value
                if tw.pending is not None:
                    tw.pending[3] = value
                return
            if role == "wob":
                tw.wob_n = value
                if tw.pending is not None:
                    tw.pending[4] = value
                return
            # a bit-speed sample: a new DMM sample; the previous one is final
            self._finalize(tw)
            clock_ok = self._clock_wall is not None and wall_s - self._clock_wall <= self.clock_fresh_s
            base = "clock" if clock_ok else "wall"
            restarted = tw.stale and tw.last_data_wall is not None
            if tw.last_data_wall is None or restarted or base != tw.base:
                self._new_epoch(tw, wall_s, base)
            if base == "clock":
                # sample k of the run is at t0 + k / dmm_rate: /clock and the DMM arrive on separate
                # readers (the clock is not in step with each sample), so /clock gives the origin
                # and a restart (sim time going back), the count gives the time
                if tw.samples and self._clock_s < tw.t0_sim + tw.samples * self.dmm_period_s - 10.0:
                    self._new_epoch(tw, wall_s, base)  # /clock far behind the count: a new run
                if not tw.samples:
                    tw.t0_sim = self._clock_s
                t = tw.t0_sim + tw.samples * self.dmm_period_s
            else:
                t = wall_s - tw.t0_wall
                if tw.rows and t < tw.rows[-1][1] - 1e-9:
                    self._new_epoch(tw, wall_s, base)
                    t = 0.0
            tw.pending = [t, value * RPM_PER_RAD_S, tw.top_rpm, tw.tob_nm, tw.wob_n, wall_s]
            tw.last_data_wall = wall_s
            tw.stale = False
            tw.samples += 1
            tw.dmm_pub.append((wall_s if src_s is None else src_s, t))
            self._settle_estimate(tw, wall_s)

    def on_monitor(self, ns: str, rows: Iterable[tuple[float, ...]], wall_s: float) -> None:
        """DMM samples of twin ``ns`` from its plant's ``twin/monitor`` batches, in order [SI].

        ``rows``: (sim time [s], bit speed [rad/s], top speed [rad/s], TOB [N m], WOB [N]), and
        optionally the plant's wall time of the step [s since the epoch, its ``wall_s`` column:
        the estimate is placed against it; else the arrival ``wall_s`` stands in]. The
        time axis is the plant's own sim time (time base ``'monitor'``); while the monitor
        feeds a twin, the same twin's single-topic samples (``on_float``) are ignored.
        """
        with self._lock:
            tw = self._twin(ns)
            for row in rows:
                t, bit, top, tob, wob = row[:5]
                pub = row[5] if len(row) > 5 and math.isfinite(row[5]) else wall_s
                if not (math.isfinite(t) and math.isfinite(bit) and math.isfinite(top) and math.isfinite(tob)
                        and math.isfinite(wob)):
                    self.rejected += 1
                    continue
                restarted = tw.stale and tw.last_data_wall is not None
                last_t = tw.pending[0] if tw.pending is not None else (tw.rows[-1][1] if tw.rows else None)
                if tw.base != "monitor" or restarted or (last_t is not None and t < last_t - 1e-9):
                    self._new_epoch(tw, wall_s, "monitor")
                self._finalize(tw)
                tw.top_rpm, tw.tob_nm, tw.wob_n = top * RPM_PER_RAD_S, tob, wob
                tw.pending = [t, bit * RPM_PER_RAD_S, tw.top_rpm, tob, wob, wall_s]
                tw.last_data_wall = wall_s
                tw.stale = False
                tw.samples += 1
                tw.dmm_pub.append((pub, t))
            self._finalize(tw)  # a monitor row is complete
            self._settle_estimate(tw, wall_s)

    def on_estimate(self, topic: str, value: float, wall_s: float, src_s: float | None = None) -> None:
        """A sample of ``estimate/*`` (any namespace) [SI]; ``src_s`` its writer's source timestamp [s].

        A non-finite value is rejected and counted: its point keeps its place on the time axis,
        with that column null (never drawn).
        """
        where = split_estimate(topic)
        if where is None:
            return
        ns, rel = where
        col = _EST_COLS[rel]
        ok = math.isfinite(value)
        if not ok:
            self.rejected += 1
        v = float(value) if ok else None
        src = wall_s if src_s is None else float(src_s)
        with self._lock:
            tw = self._twin(ns)
            if col:
                tw.est_extra.setdefault(col, deque(maxlen=4096)).append((src, v))
                self._settle_estimate(tw, wall_s)
                return
            # a new point: a stream that paused for stale_s (the estimator restarted) starts again
            if tw.est_wall is not None and wall_s - tw.est_wall > self.stale_s:
                self._reset_estimate(tw, points=False)
            dmm_fresh = tw.last_data_wall is not None and wall_s - tw.last_data_wall <= self.stale_s
            if tw.est_anchor is None and not tw.est_open and not dmm_fresh:
                # no DMM stream: the estimate is the twin's only bit speed, on its own time base
                clock_ok = self._clock_wall is not None and wall_s - self._clock_wall <= self.clock_fresh_s
                self._new_epoch(tw, wall_s, "clock" if clock_ok else "wall")
                tw.est_own = True
                tw.est_anchor = (0, self._clock_s if clock_ok else 0.0)
            t = None
            if tw.est_own:
                if tw.base == "wall":
                    t = wall_s - tw.t0_wall
                    if tw.est and t < tw.est[-1][1] - 1e-9:  # time going back: a new run
                        self._new_epoch(tw, wall_s, "wall")
                        tw.est_own, tw.est_anchor, t = True, (0, 0.0), 0.0
                else:
                    if self._clock_s is not None and tw.est_n and \
                            self._clock_s < tw.est_anchor[1] + tw.est_n * self.dmm_period_s - 10.0:
                        self._new_epoch(tw, wall_s, "clock")  # /clock far behind the count: a new run
                        tw.est_own, tw.est_anchor = True, (0, self._clock_s)
                    t = tw.est_anchor[1] + (tw.est_n - tw.est_anchor[0]) * self.dmm_period_s
            tw.est_open.append([tw.est_n, src, wall_s, t, [v, None, None, None], [True, False, False, False]])
            tw.est_n += 1
            tw.est_wall = wall_s
            tw.est_samples += 1
            self._settle_estimate(tw, wall_s)

    def _reset_estimate(self, tw: _Twin, points: bool = True) -> None:
        """A new estimate stream: no anchor, no open point (and, with ``points``, none drawn: a new epoch)."""
        if points:
            tw.est.clear()
        tw.est_open.clear()
        tw.est_extra.clear()
        tw.est_n, tw.est_anchor, tw.est_own = 0, None, False

    def _settle_estimate(self, tw: _Twin, wall_s: float, force: bool = False) -> None:
        """Anchor the estimate stream on the DMM samples, group the columns, finalize points (lock held)."""
        if not tw.est_open:
            return
        if tw.est_anchor is None:
            first = tw.est_open[0]
            src = first[1]
            later = bool(tw.dmm_pub) and tw.dmm_pub[-1][0] > src  # every DMM sample before it has arrived
            if later or (force and wall_s - first[2] > _ANCHOR_WAIT_S):
                if not tw.dmm_pub:  # no DMM sample in this epoch after all: its own time base
                    tw.est_own = True
                    tw.est_anchor = (first[0], wall_s - tw.t0_wall if tw.base == "wall" else
                                     (self._clock_s if self._clock_s is not None else 0.0))
                else:
                    t0 = tw.dmm_pub[0][1]
                    for pub, t in tw.dmm_pub:
                        if pub > src:
                            break
                        t0 = t
                    tw.est_anchor = (first[0], t0)
            else:
                return
        n0, t0 = tw.est_anchor
        while tw.est_open:
            p = tw.est_open[0]
            nxt = tw.est_open[1][1] if len(tw.est_open) > 1 else None
            done = True
            for col in (1, 2, 3):
                q = tw.est_extra.get(col)
                while q and q[0][0] < p[1]:
                    q.popleft()  # published before this point: a sample whose estimate/bit_speed was missed
                if not p[5][col]:
                    if q and (nxt is None or q[0][0] < nxt):
                        p[4][col] = q.popleft()[1]
                        p[5][col] = True
                    elif not (q and nxt is not None):  # (a value after the next point: this one's was lost)
                        done = False
            if not done and not (force and wall_s - p[2] > self.pending_s):
                return
            tw.est_open.popleft()
            t = p[3] if p[3] is not None else t0 + (p[0] - n0) * self.dmm_period_s
            self._seq += 1
            tw.est.append((self._seq, t, *p[4]))
            cut = t - self.window_s * 1.05
            while tw.est and (tw.est[0][1] < cut or len(tw.est) > self.max_rows):
                tw.est.popleft()

    def on_diagnostics(self, statuses: Iterable[StatusRecord], wall_s: float) -> None:
        """The plant's and the controller's statuses (by name suffix ``: plant`` / ``: controller``)."""
        with self._lock:
            for st in statuses:
                hw = st.hardware_id
                ns = hw[len("drill_twin"):] if hw.startswith("drill_twin") else ""
                d = dict(st.values)
                d["level"] = _LEVELS.get(st.level, str(st.level))
                d["message"] = st.message
                d["name"] = st.name
                if st.name.endswith(": plant"):
                    tw = self._twin(ns)
                    tw.plant, tw.plant_wall = d, wall_s
                elif st.name.endswith(": controller"):
                    tw = self._twin(ns)
                    tw.controller, tw.controller_wall = d, wall_s

    def _new_epoch(self, tw: _Twin, wall_s: float, base: str) -> None:
        self._epochs += 1
        tw.epoch = self._epochs
        tw.rows.clear()
        tw.sev.clear()
        tw.pending = None
        tw.t0_wall = wall_s
        tw.base = base
        tw.samples = 0
        tw.dmm_pub.clear()
        self._reset_estimate(tw)

    def _finalize(self, tw: _Twin) -> None:
        p = tw.pending
        if p is None:
            return
        tw.pending = None
        self._seq += 1
        tw.rows.append((self._seq, p[0], p[1], p[2], p[3], p[4]))
        cut = p[0] - self.window_s * 1.05
        while tw.rows and (tw.rows[0][1] < cut or len(tw.rows) > self.max_rows):
            tw.rows.popleft()

    # ------------------------------------------------------------------ periodic
    def tick(self, wall_s: float) -> None:
        """Finalize late rows, mark stale twins, append a running-severity point (call at ~10-20 Hz)."""
        with self._lock:
            for tw in self._twins.values():
                if tw.pending is not None and wall_s - tw.pending[5] > self.pending_s:
                    self._finalize(tw)
                self._settle_estimate(tw, wall_s, force=True)
                if tw.last_data_wall is None or wall_s - tw.last_data_wall > self.stale_s:
                    tw.stale = True
                    continue
                omega = self._omega_rad_s(tw)
                if omega is None or not tw.rows:
                    continue
                t_end = tw.rows[-1][1]
                if tw.sev and tw.sev[-1][1] >= t_end:
                    continue
                lo = t_end - self.window_s
                w = [r[2] for r in tw.rows if r[1] >= lo - 1e-9]
                sss = float(severity_from_extrema(max(w) / RPM_PER_RAD_S, min(w) / RPM_PER_RAD_S, omega))
                self._seq += 1
                tw.sev.append((self._seq, t_end, sss))
                while tw.sev and tw.sev[0][1] < t_end - self.window_s * 1.05:
                    tw.sev.popleft()

    @staticmethod
    def _omega_rad_s(tw: _Twin) -> float | None:
        for d in (tw.plant, tw.controller):
            try:
                rpm = float(d["set_speed_rpm"])
            except (KeyError, TypeError, ValueError):
                continue
            if rpm > 0 and math.isfinite(rpm):
                return rpm / RPM_PER_RAD_S
        return None

    # ------------------------------------------------------------------ output
    def namespaces(self) -> list[str]:
        with self._lock:
            return sorted(self._twins)

    def snapshot(self, ns: str | None = None, since_seq: int = 0, epoch: int = -1, wall_s: float = 0.0,
                 max_points: int = 5000) -> dict[str, Any]:
        """The dashboard's state of twin ``ns`` (default: the first) as a JSON-able dict.

        Rows and severity points newer than ``since_seq`` when ``epoch`` is the twin's
        current one (a delta), else all of them with ``reset: True``.
        """
        with self._lock:
            names = sorted(self._twins)
            if ns not in self._twins:
                ns = "" if "" in self._twins else (names[0] if names else None)
            tw = self._twins.get(ns) if ns is not None else None
            out: dict[str, Any] = {"namespaces": names, "ns": ns, "seq": self._seq, "severe": SEVERE,
                                   "window_s": self.window_s, "rejected": self.rejected}
            if tw is None:
                out.update(status="waiting", reason="nothing is publishing the twin's topics yet", epoch=0,
                           reset=True, rows=[], severity=[], estimate=[], estimate_columns=list(ESTIMATE_COLUMNS),
                           latest={}, units=display_units(1e9, 1e9), plant={}, controller={}, time={})
                return out
            stale = tw.stale or tw.last_data_wall is None or wall_s - tw.last_data_wall > self.stale_s
            est_live = tw.est_wall is not None and wall_s - tw.est_wall <= self.stale_s
            reset = epoch != tw.epoch
            since = 0 if reset else since_seq
            rows = [r for r in tw.rows if r[0] > since]
            sev = [s for s in tw.sev if s[0] > since]
            est = [e for e in tw.est if e[0] > since]
            if len(rows) > max_points or len(est) > max_points:
                rows, reset = list(tw.rows)[-max_points:], True
                sev, est = list(tw.sev), list(tw.est)[-max_points:]
            tob_max = max((abs(r[4]) for r in tw.rows if r[4] is not None), default=abs(tw.tob_nm or 0.0))
            wob_max = max((abs(r[5]) for r in tw.rows if r[5] is not None), default=abs(tw.wob_n or 0.0))
            last = tw.rows[-1] if tw.rows else None
            latest: dict[str, Any] = {}
            if last is not None:
                latest = {"t_s": last[1], "bit_rpm": last[2], "top_rpm": last[3], "tob_nm": last[4], "wob_n": last[5]}
            if tw.sev:
                latest["severity"] = tw.sev[-1][2]
            if tw.est:
                latest["estimate"] = dict(zip(ESTIMATE_COLUMNS[1:], tw.est[-1][1:]))
            plant_age = None if tw.plant_wall is None else float(round(wall_s - tw.plant_wall))  # [s], whole
            sim_axis = tw.base in ("clock", "monitor")
            t = {"base": tw.base, "sim_s": last[1] if (last is not None and sim_axis) else None}
            if t["sim_s"] is None and tw.est_own and tw.est and sim_axis:
                t["sim_s"] = tw.est[-1][1]
            if tw.plant:
                for k in ("sim_time_s", "wall_s", "realtime_factor", "mode"):
                    t[k] = _num(tw.plant.get(k))
                if t["sim_s"] is None:
                    t["sim_s"] = t.get("sim_time_s")
            if stale and not est_live:
                reason = "no DMM sample for %.0f s" % (wall_s - tw.last_data_wall) if tw.last_data_wall else \
                    "no DMM sample yet"
            else:
                reason = ""
            out.update(status="waiting" if (stale and not est_live) else "live", reason=reason, epoch=tw.epoch,
                       reset=reset, rows=rows, severity=sev, estimate=est, estimate_columns=list(ESTIMATE_COLUMNS),
                       latest=latest, units=display_units(tob_max, wob_max),
                       plant=dict(tw.plant, age_s=plant_age), controller=dict(tw.controller), time=t,
                       samples=tw.samples, estimate_samples=tw.est_samples)
            return out


def _num(v: Any) -> Any:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return v
    return f if math.isfinite(f) else None
