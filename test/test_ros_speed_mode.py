"""The plant in ``top_drive_mode: speed`` over real DDS reproduces the offline replay of the same speed series.

A probe in the test process answers each ``top_drive/speed`` sample k with ``top_drive/speed_ref``
= the k-th value of a known series (as a played bag or a user's node would publish it); the
plant moves node 0 to each reference over the next period through the one compiled step. Its
``dmm/bit_speed`` and ``top_drive/torque`` must equal :func:`drill_twin.core.replay.replay_lanes`
driven by the same series from the plant's own start state and random stream: the same compiled
code and DDS carries doubles unchanged, so they are bit for bit equal (tolerance 1e-12
relative). A NaN and a reference beyond ``max_speed_ref_rad_s`` in the series are rejected and
counted, the last good reference is held, and the run goes on (the offline series holds the
same reference there).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drill_twin.config import load_twin_config
from drill_twin.core.plant import SteppedTwin
from drill_twin.core.replay import replay_lanes
from drill_twin.core.step import compile_twin, speed_bound
from rosutil import RosProbe, start_plant

pytestmark = pytest.mark.ros
RTOL = 1e-12
PATIENT = {"reply_timeout_s": 5.0}  # an exactness test: a loaded machine's stall must not trip the watchdog
AWAIT_PROBE = {"await_subscriber": "test_probe"}
CASE = {"stochastic": True, "seed": 7, "wob_kn": 245.0, "top_drive_mode": "speed"}
DURATION = 2.0  # [s] sim time: 200 periods at 100 Hz


def speed_series(n: int, omega: float) -> list[float]:
    """A top-drive speed reference [rad/s]: a 1 s ramp to ``omega`` with a 0.4 rad/s, 2 Hz wobble."""
    k = np.arange(n)
    return list(omega * np.minimum(1.0, (k + 1) / 100.0) + 0.4 * np.sin(2 * np.pi * 2.0 * (k + 1) / 100.0))


class SpeedRefResponder:
    """Answers the k-th ``top_drive/speed`` sample with ``series[k]`` on ``top_drive/speed_ref``.

    Replies are held until the writer has matched the plant's reader, so the first is not lost.
    """

    def __init__(self, probe: RosProbe, series: list[float]) -> None:
        from rclpy.event_handler import PublisherEventCallbacks
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        self._Float64 = Float64
        self.series = series
        self.k = 0
        self._held: list[float] = []
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = probe.node.create_publisher(Float64, "top_drive/speed_ref", qos,
                                               event_callbacks=PublisherEventCallbacks(matched=self._on_matched))
        probe.node.create_subscription(Float64, "top_drive/speed", self._on_speed, qos)

    def _on_speed(self, msg) -> None:  # noqa: ANN001
        self._held.append(self.series[self.k] if self.k < len(self.series) else self.series[-1])
        self.k += 1
        if self.pub.get_subscription_count() > 0:
            self._flush()

    def _on_matched(self, info) -> None:  # noqa: ANN001
        if info.current_count > 0:
            self._flush()

    def _flush(self) -> None:
        for v in self._held:
            self.pub.publish(self._Float64(data=v))
        self._held.clear()


def test_speed_mode_lockstep_reproduces_the_offline_replay_and_rejects_bad_references(tmp_path, ros_env):
    cfg = load_twin_config(overrides={k: v for k, v in CASE.items() if k != "top_drive_mode"})
    n = int(round(DURATION / cfg.controller.control_period_s))
    series = speed_series(n, cfg.omega_set)
    bad = {60: math.nan, 120: 1e3}  # 1e3 rad/s: beyond max_speed_ref_rad_s (100 rad/s)
    sent = [bad.get(k, v) for k, v in enumerate(series)]
    summary = tmp_path / "summary.json"
    with RosProbe() as probe:
        bit = probe.collect("dmm/bit_speed")
        top = probe.collect("top_drive/speed")
        torque = probe.collect("top_drive/torque")
        responder = SpeedRefResponder(probe, sent)
        plant = start_plant({**CASE, **PATIENT, **AWAIT_PROBE, "duration_s": DURATION, "summary_path": str(summary)})
        with plant:
            probe.spin_until(lambda: not plant.alive(), 120.0, "the plant to finish its duration", procs=[plant])
            probe.spin_until(lambda: len(bit) >= n // 2 + 1 and len(torque) >= n + 1, 30.0,
                             "every DMM and torque sample", procs=[plant])
            probe.spin_for(0.2)  # anything beyond the counts would show up now
            assert plant.wait(5) == 0, plant.output()
    assert responder.k == n and len(top) == n  # one sample per state 0..n-1, no re-sends
    assert len(bit) == n // 2 + 1 and len(torque) == n + 1

    # offline: the plant's start state and stream, node 0 along the same references (a rejected one: the last good held)
    tw = SteppedTwin(cfg, cfg.controller.control_period_s)
    held, last = [], None
    for v in sent:
        last = v if (math.isfinite(v) and abs(v) <= 100.0) else last
        held.append(last)
    assert held[60] == series[59] and held[120] == series[119]
    cm = compile_twin(cfg, tw.period_s)
    x = tw.x.reshape(-1, 1).copy()
    grid = np.concatenate([[tw.top_speed], held])
    rec, blow = replay_lanes(cm, x, grid, cfg.wob_n, streams=np.array([tw.rng.words()], dtype=np.uint64),
                             w_bound=speed_bound(cfg.omega_set), central_torque=False)
    assert blow[0] == -1
    np.testing.assert_allclose(bit.data, rec[::2, 0, 0], rtol=RTOL, atol=0)
    np.testing.assert_allclose(top.data, rec[:n, 1, 0], rtol=RTOL, atol=1e-15)
    assert torque.data[0] == 0.0  # state 0: no motion taken yet
    np.testing.assert_allclose(torque.data[1:], rec[1:, 2, 0], rtol=RTOL, atol=0)
    # node 0 reached each reference at the end of its period (to rounding)
    np.testing.assert_allclose(top.data[1:], held[:n - 1], rtol=1e-12, atol=1e-12)
    rep = json.loads(summary.read_text())
    assert rep["top_drive_mode"] == "speed" and rep["command_topic"] == "top_drive/speed_ref"
    assert rep["complete"] and rep["fault"] is None and rep["watchdog_trips"] == 0
    assert rep["rejected_commands"] == 2 and rep["implausible_commands"] == 1 and rep["clamped_commands"] == 0
    assert rep["steps"] == n and rep["unsolicited_replies"] == 0 and rep["conflicts"] == 0
