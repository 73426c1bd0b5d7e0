"""estimator_node over real DDS: a lock-step plant and controller and the estimator in real processes.

The estimator reads only the plant's surface topics; its estimate must be the offline core's
(:class:`~drill_twin.core.estimation.EnsembleEstimator` fed the same samples): DDS carries the
doubles unchanged and the same compiled step and numpy run on them. The statistical accuracy
of the filter is tested offline (test_estimation.py). A bad message never stops the node.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from drill_twin.config import load_twin_config
from drill_twin.core.estimation import EnsembleEstimator, EstimatorConfig
from drill_twin.core.simulate import simulate
from rosutil import NodeProcess, RosProbe, diagnostics_values, start_controller, start_plant

pytestmark = pytest.mark.ros
ESTIMATE = ("estimate/bit_speed", "estimate/bit_speed_std", "estimate/tob", "estimate/severity")
MODEL = {"seed": 4, "members": 16}  # the estimator's own seed; the model is the nominal twin
RIG = {"stochastic": True, "seed": 3, "a0m": 0.2150 * 0.8}  # the plant's rock is 20 % weaker


def start_estimator(params=None, **kw) -> NodeProcess:
    kw.setdefault("name", "estimator")
    return NodeProcess("drill_twin.ros.estimator_node", params or {}, **kw)


def test_the_node_is_the_offline_estimator(ros_env):
    duration, join = 6.0, 1.0
    with RosProbe() as probe:
        got = {name: probe.collect(name) for name in ESTIMATE}
        probe.collect("dmm/bit_speed")  # the plant awaits this reader (await_subscriber)
        with start_estimator({**MODEL, "join_after_s": join}) as est:
            # the estimator is on the graph (its readers) and warm (its writers come after the kernels)
            probe.wait_for_subscribers("top_drive/speed")
            probe.wait_for_subscribers("top_drive/torque")
            probe.spin_until(lambda: all(probe.node.count_publishers(n) >= 1 for n in ESTIMATE), 60.0,
                             "the estimator's publishers", procs=[est])
            with start_controller(RIG):
                # the plant, a new participant, has discovered and matched the estimator's readers (and
                # the probe's) before its first step: the estimator counts samples from the first it gets
                plant = start_plant({**RIG, "duration_s": duration, "reply_timeout_s": 5.0,
                                     "await_subscriber": "test_probe,estimator_node:top_drive/speed"})
                with plant:
                    probe.spin_until(lambda: not plant.alive(), 120.0, "the plant to finish", procs=[plant])
                    assert plant.wait(5) == 0, plant.output()
                n = int(round((duration - join) / 0.01)) // 2  # samples k = 100..599, published at even k
                probe.spin_until(lambda: all(len(got[t]) >= n for t in ESTIMATE), 60.0,
                                 f"{n} estimates on each topic", procs=[est])
                probe.spin_for(0.3)  # anything beyond n would show up now
            assert est.alive(), est.output()
    # the same samples offline: sample 0 is the rest state with no torque yet, then (torque over (k-1, k], speed at k)
    res = simulate(load_twin_config(overrides=RIG), duration, start="spinup", seed=3)
    cfg = replace(load_twin_config(overrides={"stochastic": True, "seed": 4}))
    ref = EnsembleEstimator(cfg, EstimatorConfig(members=16, seed=4), 0.01)
    rows = []
    for k in range(int(round(duration / 0.01))):
        if k < int(round(join / 0.01)):
            continue
        e = ref.step(0.0 if k == 0 else float(res.torque_top[k]), float(res.w_top[k]))
        if k % 2 == 0:
            rows.append((e.bit_speed_rad_s, e.bit_speed_std_rad_s, e.tob_nm, e.severity))
    ref_rows = np.array(rows)
    assert all(len(got[t]) == n for t in ESTIMATE) and ref_rows.shape == (n, 4), ([len(got[t]) for t in ESTIMATE],
                                                                                ref_rows.shape)
    for i, name in enumerate(ESTIMATE):
        np.testing.assert_allclose(got[name].data, ref_rows[:, i], rtol=1e-12, atol=1e-9, err_msg=name)


def test_bad_messages_are_rejected_and_the_node_keeps_going(ros_env):
    from std_msgs.msg import Float64
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from diagnostic_msgs.msg import DiagnosticArray

    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    with RosProbe() as probe:
        bit = probe.collect("estimate/bit_speed")
        diag = probe.collect("/diagnostics", DiagnosticArray)
        pub_t = probe.node.create_publisher(Float64, "top_drive/torque", qos)
        pub_w = probe.node.create_publisher(Float64, "top_drive/speed", qos)
        # the DMM rate = the surface rate: one estimate per sample
        with start_estimator({"members": 8, "diagnostics_period_s": 0.2, "dmm_rate_hz": 100.0}) as est:
            probe.spin_until(lambda: pub_t.get_subscription_count() >= 1 and pub_w.get_subscription_count() >= 1
                             and probe.node.count_publishers("estimate/bit_speed") >= 1, 60.0,
                             "the estimator matched", procs=[est])
            samples = [(12e3, 12.5)] * 20 + [(math.nan, 12.5), (12e3, math.inf), (12e3, 12.5)] * 5 + [(12e3, 12.5)] * 20
            for i, (u, w) in enumerate(samples):  # one pair at a time: each is answered by one estimate
                pub_t.publish(Float64(data=u))
                pub_w.publish(Float64(data=w))
                probe.spin_until(lambda: len(bit) >= i + 1, 30.0, f"the estimate of sample {i}", procs=[est])
            pub_w.publish(Float64(data=12.5))  # a speed without a torque (a re-sent sample): not a new period

            def reported():
                v = diagnostics_values(diag, "estimator")
                return bool(v) and int(v[-1]["ignored_speeds"]) == 1 and int(v[-1]["samples"]) == len(samples)

            probe.spin_until(reported, 30.0, "diagnostics counting the rejected inputs", procs=[est])
            assert est.alive(), est.output()
    v = diagnostics_values(diag, "estimator")[-1]
    assert int(v["rejected_inputs"]) == 10 and int(v["forecasts_only"]) == 10
    assert int(v["updates"]) == len(samples) - 10
    assert len(bit) == len(samples) and all(math.isfinite(x) for x in bit.data)


def test_up_estimator_records_its_topics(tmp_path, ros_env):
    """``drill-twin up --estimator --record DIR``: the estimate joins after the spin-up and is in the bag."""
    import subprocess
    import sys

    from drill_twin.cli.up import ESTIMATOR_JOIN_S
    from drill_twin.io.bags import read_float_series

    duration = ESTIMATOR_JOIN_S + 6.0
    bag = tmp_path / "bag"
    r = subprocess.run([sys.executable, "-m", "drill_twin", "up", "--estimator", "--duration", str(duration),
                        "--record", str(bag), "-p", "stochastic:=true"],
                       env=ros_env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    s = read_float_series(bag, ["dmm/bit_speed", *ESTIMATE])
    n = int(round((duration - ESTIMATOR_JOIN_S) / 0.02))  # samples k = 2000..2599, published at even k
    assert all(len(s[t]) == n for t in ESTIMATE), ({t: len(s[t]) for t in ESTIMATE}, r.stderr[-3000:])
    assert "warning: the estimator" not in r.stderr, r.stderr[-3000:]  # it counted the plant's periods
    # estimate i is sample k = 2000 + 2 i, the DMM's sample k / 2 (the model is the plant's: it must follow)
    truth = s["dmm/bit_speed"].values[int(ESTIMATOR_JOIN_S / 0.02):][:n]
    err = np.asarray(s["estimate/bit_speed"].values) - truth
    assert np.all(np.isfinite(err)) and np.all(np.asarray(s["estimate/bit_speed_std"].values) > 0)
    assert float(np.sqrt(np.mean(err[n // 2:] ** 2))) < 3.0
