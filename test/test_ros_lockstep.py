"""Lock-step over real DDS between real processes reproduces the offline core exactly.

The ROS layer adds no physics: the same case and seed (stochastic bit-rock on) give the
same bit-speed trace as :func:`drill_twin.core.simulate.simulate` with the sampled
controller. Float64 crosses DDS bit for bit, so the stated tolerance is 1e-12 rad/s.
"""

from __future__ import annotations

import json
import math
import re
import threading

import numpy as np
import pytest

from drill_twin.config import load_twin_config
from drill_twin.core.plant import SteppedTwin
from drill_twin.core.simulate import make_controller, simulate
from rosutil import ExternalController, RosProbe, finite, start_controller, start_plant

pytestmark = pytest.mark.ros
TOL = 1e-12  # [rad/s]: DDS carries the doubles unchanged and the loop is the same
PATIENT = {"reply_timeout_s": 5.0}  # exactness tests: a loaded machine's stall must not trip the watchdog
# The plant (and the controller) start only once their writers have matched the probe's readers
# (await_subscriber), and a bounded run ends only when every reader has acknowledged every
# sample: the probe gets every sample, exactly once. Counts are exact.
AWAIT_PROBE = {"await_subscriber": "test_probe"}


def _wait_samples(probe, coll, n, plant=None):
    """Spin until ``coll`` holds ``n`` samples; on timeout say how many came (and the plant's log)."""
    try:
        probe.spin_until(lambda: len(coll) >= n, 30.0, f"{n} samples of {coll.topic}")
    except AssertionError as err:
        log = plant.output()[-2000:] if plant is not None else ""
        raise AssertionError(f"{err}: got {len(coll)}\n{log}") from None
    probe.spin_for(0.2)  # anything beyond n would show up now


def test_lockstep_reproduces_offline_core_stochastic(tmp_path, ros_env):
    case = {"stochastic": True, "seed": 7, "wob_kn": 245.0}
    duration = 3.0
    summary = tmp_path / "summary.json"
    with RosProbe() as probe:
        bit = probe.collect("dmm/bit_speed")
        top = probe.collect("top_drive/speed")
        cmd = probe.collect("top_drive/torque_cmd")
        with start_controller({**case, **AWAIT_PROBE}) as ctrl:
            plant = start_plant({**case, **PATIENT, **AWAIT_PROBE, "duration_s": duration,
                                 "summary_path": str(summary)})
            probe.spin_until(lambda: not plant.alive(), 120.0, "the plant to finish its duration")
            _wait_samples(probe, bit, 151, plant)
            _wait_samples(probe, cmd, 300, plant)
            with plant:
                assert plant.wait(5) == 0, plant.output()
            assert ctrl.alive(), ctrl.output()
    res = simulate(load_twin_config(overrides=case), duration, start="spinup", seed=7)
    ref_bit = res.w_bit[::2]  # DMM at 50 Hz = every second 100 Hz control period
    assert len(ref_bit) == 151 and len(bit) == 151
    assert len(top) == 300 and len(cmd) == 300  # one sample per state 0..299, one reply each: no re-sends
    np.testing.assert_allclose(bit.data, ref_bit, rtol=0, atol=TOL)
    np.testing.assert_allclose(top.data, res.w_top[:300], rtol=0, atol=TOL)
    np.testing.assert_allclose(cmd.data, res.torque_top[1:301], rtol=0, atol=1e-6)  # [N m]
    rep = json.loads(summary.read_text())
    assert rep["complete"] and rep["fault"] is None and rep["watchdog_trips"] == 0 and rep["unacked_topics"] == []
    assert rep["unsolicited_replies"] == 0 and rep["conflicts"] == 0
    assert rep["steps"] == 300 and math.isclose(rep["sim_time_s"], duration)
    w = res.w_bit
    assert math.isclose(rep["severity"], (w.max() - w.min()) / (2 * res.omega_set), rel_tol=1e-12)


def test_lockstep_ztorque_in_a_namespace_matches_offline_core(ros_env):
    """ZTorque reads top_drive/torque too; `-r __ns:=/rig1` moves the whole twin."""
    case = {"strategy": "ztorque", "wob_kn": 230.0}
    with RosProbe() as probe:
        bit = probe.collect("/rig1/dmm/bit_speed")
        with start_controller(case, namespace="/rig1"):
            with start_plant({**case, **PATIENT, **AWAIT_PROBE, "duration_s": 2.0}, namespace="/rig1") as plant:
                probe.spin_until(lambda: not plant.alive(), 120.0, "the plant to finish")
                _wait_samples(probe, bit, 101, plant)
                assert plant.wait(5) == 0, plant.output()
    ref = simulate(load_twin_config(overrides=case), 2.0, start="spinup").w_bit[::2]
    assert len(bit) == 101
    np.testing.assert_allclose(bit.data, ref, rtol=0, atol=TOL)


def test_external_controller_in_the_controller_slot_nan_and_implausible_rejected(ros_env):
    """`up --controller none` + a third-party PI in the test process.

    NaN/inf replies and one of 1e12 N m (no torque limit set) are rejected and counted, never
    integrated; the law runs exactly once per sample (no re-sends).
    """
    from drill_twin.cli.up import closed_loop

    cfg = load_twin_config(overrides={"wob_kn": 200.0})
    kp, ki, dt, omega = 120e3, 120e3, 0.01, cfg.omega_set
    state = {"z": 0.0, "k": 0}
    bad_at = {150: math.nan, 200: math.inf, 220: 1e12, 250: -math.nan}

    def pi_law(w: float) -> float | None:  # an independent PI, not drill_twin's
        k = state["k"]
        state["k"] += 1
        if k in bad_at:
            return bad_at[k]
        e = omega - w
        u = kp * e + ki * state["z"]
        state["z"] += dt * e
        return u

    out: dict = {}
    with RosProbe() as probe:
        ExternalController(probe, pi_law)
        bit = probe.collect("dmm/bit_speed")
        th = threading.Thread(target=lambda: out.update(r=closed_loop(
            "none", "lockstep", 3.0, overrides={"wob_kn": 200.0, **AWAIT_PROBE, **PATIENT}, env=ros_env)), daemon=True)
        th.start()
        probe.spin_until(lambda: not th.is_alive(), 120.0, "drill-twin up to finish")
        _wait_samples(probe, bit, 151)
    r = out["r"]
    assert r.exit_code == 0, r
    rep = r.report
    assert rep["complete"] and rep["rejected_commands"] == 4 and rep["implausible_commands"] == 1
    assert rep["watchdog_trips"] == 0 and rep["conflicts"] == 0
    assert state["k"] == 300  # one law evaluation per sample
    assert finite(bit.data) and len(bit) == 151
    # up to the first bad reply (step 150) the trace is the core's sampled simulation, bit for bit
    ref = simulate(cfg, 3.0, start="spinup").w_bit[::2]
    np.testing.assert_allclose(bit.data[:76], ref[:76], rtol=0, atol=TOL)


def _offline_with_wob_schedule(cfg, n_steps, changes):
    """SteppedTwin + the sampled PI, WOB changed before the step of each (step, wob_kn) in ``changes``."""
    tw = SteppedTwin(cfg, cfg.controller.control_period_s)
    ctrl = make_controller(cfg)
    sched = dict(changes)
    w = [tw.bit_speed]
    for k in range(n_steps):
        u = ctrl.update(tw.top_speed, tw.period_s)
        if k in sched:
            tw.wob_n = sched[k] * 1e3
        tw.step(u)
        w.append(tw.bit_speed)
    return np.array(w)


@pytest.mark.slow
def test_wob_up_into_stick_slip_and_back_down_while_running(ros_env):
    """A driller's WOB changes over the parameter service: the plant follows them, physics unchanged."""
    # at sim time [s] -> WOB [kN], from 191 kN. The model is bistable: 245 kN tips the string into
    # stick-slip only while the spin-up oscillation lasts (a change landing in 5.25-10 s does, offline).
    plan = [(6.0, 245.0), (24.0, 100.0)]
    end = 46.0
    case = {"wob_kn": 191.0}
    with RosProbe() as probe:
        bit = probe.collect("dmm/bit_speed")
        wob = probe.collect("dmm/wob")
        results = []
        with start_controller(case), start_plant({**case, **PATIENT, **AWAIT_PROBE, "duration_s": end}) as plant:
            for t_change, kn in plan:
                probe.spin_until(lambda: len(bit) * 0.02 >= t_change, 120.0, f"sim time {t_change} s")
                results += probe.set_params("/plant_node", {"wob_kn": kn})
            probe.spin_until(lambda: not plant.alive(), 120.0, "the plant to finish")
            _wait_samples(probe, bit, int(end * 50) + 1, plant)
            assert plant.wait(5) == 0
            log = plant.output()
    assert all(r.successful for r in results), results
    w = np.array(bit.data)
    wobs = np.array(wob.data)
    assert len(w) == len(wobs) == int(end * 50) + 1
    # a change takes effect at a step boundary: the plant applies it just before it publishes
    # state k (its log says "from step k"), so the step k -> k+1 is the first to use it and the
    # first DMM sample showing it is that of state k (or k+1 when k is no DMM step)
    steps = [int(m) for m in re.findall(r"WOB -> [0-9.]+ kN from step (\d+)", log)]
    assert len(steps) == 2, log[-3000:]
    for k, (_, kn) in zip(steps, plan):
        assert int(np.argmax(np.isclose(wobs, kn * 1e3))) == (k + 1) // 2
    cfg = load_twin_config(overrides=case)
    ref = _offline_with_wob_schedule(cfg, int(end * 100), list(zip(steps, [kn for _, kn in plan])))[::2]
    err = np.max(np.abs(ref - w))
    assert err <= TOL, f"DDS trace differs from the core by {err} rad/s"
    sss = lambda a, b: np.ptp(w[int(a * 50):int(b * 50)]) / (2 * cfg.omega_set)  # noqa: E731
    high = sss(10.0, 24.0)
    assert high > 0.8  # into severe stick-slip at 245 kN
    assert w[int(10 * 50):int(24 * 50)].min() < 0.5  # the bit (nearly) sticks
    assert sss(41.0, 46.0) < min(0.8, high / 2)  # and out of it again at 100 kN


def test_a_reader_of_top_drive_speed_is_not_taken_for_the_controller(tmp_path, ros_env):
    """A view or recorder reading top_drive/speed before the controller exists: the plant waits for
    the controller's own reader (the node that publishes torque_cmd), so sample 0 reaches it and is
    answered at once; the run is the same full lock-step run as without the extra reader."""
    summary = tmp_path / "summary.json"
    with RosProbe("decoy_reader") as probe:
        top = probe.collect("top_drive/speed")
        plant = start_plant({"duration_s": 1.0, "startup_timeout_s": 120.0, "summary_path": str(summary)})
        with plant:
            # the plant's writer has matched the decoy (it is the only reader of top_drive/speed)
            probe.spin_until(lambda: probe.node.count_publishers("top_drive/speed") == 1, 60, "the plant's writer",
                             procs=[plant])
            # the plant is in its wait for a controller (it says so after 2 s of waiting) and has sent nothing
            probe.spin_until(lambda: "waiting for a controller" in plant.output(), 60, "the plant's wait",
                             procs=[plant])
            assert len(top) == 0, "the plant started without a controller"
            with start_controller() as ctrl:
                probe.spin_until(lambda: not plant.alive(), 120.0, "the plant to finish its duration", procs=[plant])
                assert plant.wait(5) == 0, plant.output()
                assert ctrl.alive(), ctrl.output()
            out = plant.output()
    assert "no reply to the first" not in out, out
    rep = json.loads(summary.read_text())
    assert rep["complete"] and rep["fault"] is None and rep["watchdog_trips"] == 0, rep
    assert rep["steps"] == 100 and not rep.get("fallback_steps"), rep


def test_a_lost_first_sample_is_sent_again(ros_env):
    """Sample 0 lost (its first copy can beat the match of the controller's reader on a loaded machine;
    simulated: the controller leaves it unanswered): the plant sends sample 0 again after FIRST_RESEND_S
    instead of waiting startup_timeout_s for nothing, and the run completes with one law call per step."""
    from drill_twin.ros.plant_node import FIRST_RESEND_S

    seen: list[float] = []

    def law(w_top):
        seen.append(w_top)
        return None if len(seen) == 1 else 0.0

    with RosProbe() as probe:
        ExternalController(probe, law)
        probe.collect("dmm/bit_speed")  # (what await_subscriber waits for)
        with start_plant({"duration_s": 0.2, "startup_timeout_s": 600.0, **AWAIT_PROBE, **PATIENT}) as plant:
            probe.spin_until(lambda: not plant.alive(), 2 * FIRST_RESEND_S + 20, "the plant to finish",
                             procs=[plant])
            assert plant.proc.returncode == 0, plant.output()
            out = plant.output()
    assert "sending it again" in out, out
    assert seen[0] == seen[1]  # the copy sent again is sample 0 itself
    assert len(seen) >= 21  # the lost copy, then one answered sample per step


def test_the_nodes_take_the_twin_transport_profile_unless_the_user_has_one(tmp_path, ros_env):
    """ros.transport: a node started with no Fast DDS profile of the user's runs on the packaged one
    (a reliable writer's heartbeat every 50 ms); a user's FASTDDS_DEFAULT_PROFILES_FILE is left alone."""
    from drill_twin.ros.transport import PROFILE

    own = tmp_path / "own_profile.xml"
    own.write_text(PROFILE.read_text())  # a valid profile of the user's own (a copy, at another path)
    for env, want in (({"FASTDDS_DEFAULT_PROFILES_FILE": ""}, str(PROFILE)),
                      ({"FASTDDS_DEFAULT_PROFILES_FILE": str(own)}, str(own))):
        summary = tmp_path / "summary.json"
        with start_plant({"duration_s": 0.3, "summary_path": str(summary)}, env=env) as plant, \
                start_controller(env=env):
            assert plant.wait(120) == 0, plant.output()
        assert json.loads(summary.read_text())["dds_profile"] == want
        summary.unlink()
