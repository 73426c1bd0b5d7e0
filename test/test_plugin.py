"""Plug-in controller laws (drill_twin/core/plugin.py): same map as the built-in law, bad plug-ins rejected."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main as cli_main
from drill_twin.config import TABLE3, load_twin_config
from drill_twin.core.plugin import law_for, make_plugin_law, parse_plugin
from drill_twin.core.simulate import simulate
from drill_twin.errors import ConfigError
from drill_twin.maps import MapSpec, compute_point

EXAMPLE = "plugin:drill_twin.plugins.example_pi:make_law"
ROOT = Path(__file__).resolve().parents[1]

BAD = '''
import numpy as np
def wrong_shape(cfg):
    return lambda w, t, ts, st: np.zeros(w.size + 1)
def non_finite(cfg):
    return lambda w, t, ts, st: np.where(ts > 0.005, np.inf, 0.0) * np.ones_like(w)
def raises(cfg):
    def law(w, t, ts, st):
        raise RuntimeError("boom")
    return law
def not_a_law(cfg):
    return 42
NOT_CALLABLE = 1
'''


@pytest.fixture(scope="module")
def bad_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("plug") / "bad_laws.py"
    p.write_text(BAD)
    return p


def _spec(controller: str, **kw) -> MapSpec:
    base = dict(rpm=(60.0, 120.0), wob_kn=(245.0,), stochastic=TABLE3, realizations=12, duration_s=8.0,
                window_s=4.0, control_rate_hz=100.0, seed=3)
    base.update(kw)
    return MapSpec(controller=controller, **base)


def test_plugin_copy_of_the_stiff_pi_gives_the_builtin_stiff_map_bit_for_bit():
    a, b = _spec("stiff"), _spec(EXAMPLE)
    for g in range(a.n_points):
        pa, pb = compute_point(a, g), compute_point(b, g)
        assert pa.det_severity == pb.det_severity
        assert pa.severities == pb.severities  # exact: the same torques, the same held step, the same draws
    assert max(pa.severities) > 0.8  # 120 rpm / 245 kN sticks and slips: the comparison is not trivial


def test_plugin_with_a_torque_limit_and_other_gains_still_matches():
    cfg = load_twin_config(overrides={"strategy": "stiff", "torque_limit_nm": 15e3, "stiff.kp": 5e4, "stiff.ki": 2e4})
    cfg = replace(cfg, stochastic=TABLE3, seed=4)
    ref = simulate(cfg, 10.0)
    got = simulate(cfg, 10.0, controller=EXAMPLE)
    np.testing.assert_array_equal(got.w_bit, ref.w_bit)
    np.testing.assert_array_equal(got.torque_top, ref.torque_top)
    assert np.max(np.abs(ref.torque_top)) == pytest.approx(15e3)  # the limit was reached


def test_law_state_is_its_own_and_repeated_per_realization():
    cfg = load_twin_config(overrides={"control_rate_hz": 100.0})
    law = make_plugin_law(EXAMPLE, cfg)
    law(np.array([1.0]), np.zeros(1), 0.0)
    many = law.repeated(5)
    assert many.state["z"].shape == (5,) and np.all(many.state["z"] == law.state["z"][0])
    many(np.full(5, 2.0), np.zeros(5), 0.01)
    assert law.state["z"].shape == (1,)  # the copy's state is separate


@pytest.mark.parametrize("attr,match", [
    ("wrong_shape", r"returned shape \(4,\), expected \(3,\)"),
    ("non_finite", r"non-finite torque"),
    ("raises", r"the law raised RuntimeError: boom"),
    ("not_a_law", r"not a callable law"),
    ("NOT_CALLABLE", r"is not callable"),
    ("missing", r"has no attribute 'missing'"),
])
def test_bad_plugins_are_config_errors(bad_file, attr, match):
    cfg = load_twin_config(overrides={"control_rate_hz": 100.0})
    from drill_twin.core.plugin import probe

    with pytest.raises(ConfigError, match=match):
        probe(f"plugin:{bad_file}:{attr}", cfg)


def test_bad_plugin_specs():
    with pytest.raises(ConfigError, match="no file"):
        law_for("plugin:/nonexistent/dir/law.py:make_law", load_twin_config(overrides={"control_rate_hz": 100.0}))
    with pytest.raises(ConfigError, match="cannot import module"):
        law_for("plugin:no_such_module_xyz:make_law", load_twin_config(overrides={"control_rate_hz": 100.0}))
    with pytest.raises(ConfigError, match="PATH.py:make_law"):
        parse_plugin("plugin:nothing")
    with pytest.raises(ConfigError, match="control rate"):
        law_for(EXAMPLE, load_twin_config(continuous=True))


@pytest.mark.parametrize("cmd", ["severity-map", "simulate"])
def test_cli_bad_plugin_is_one_error_line_exit_2(bad_file, tmp_path, capsys, cmd):
    args = [cmd, "--controller", f"plugin:{bad_file}:wrong_shape"]
    args += (["--rpm", "120", "--wob-kn", "245", "--duration", "2", "--window", "1", "--out", str(tmp_path / "m")]
             if cmd == "severity-map" else ["--duration", "2"])
    assert cli_main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: plug-in") and "expected (3,)" in err[0]


@pytest.mark.slow
def test_cli_map_with_the_example_plugin_on_two_workers(tmp_path):
    """The plug-in path through the CLI and spawned worker processes (a file path, loaded there)."""
    src = tmp_path / "my_pi.py"
    src.write_text((ROOT / "drill_twin" / "plugins" / "example_pi.py").read_text())
    common = ["--rpm", "60:120:2", "--wob-kn", "245", "--duration", "4", "--window", "2", "--stochastic", "table3",
              "--realizations", "4", "--no-progress"]
    r = subprocess.run([sys.executable, "-m", "drill_twin", "severity-map", "--controller", "plugin:my_pi.py:make_law",
                        "--workers", "2", "--out", "a", *common], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "drill_twin", "severity-map", "--controller", "stiff",
                        "--control-rate-hz", "100", "--out", "b", *common], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a" / "severity.csv").read_text() == (tmp_path / "b" / "severity.csv").read_text()


HALF_PI = '''
import numpy as np
def make_law(cfg):
    """A PI with half the configured KP (so that it is not the built-in stiff PI)."""
    omega, kp, ki, period = cfg.omega_set, 0.5 * cfg.controller.kp, cfg.controller.ki, cfg.controller.control_period_s
    def law(w_top, torque_top, t_s, state):
        z = state.setdefault("z", np.zeros_like(w_top))
        e = omega - w_top
        u = kp * e + ki * z
        z += period * e
        return u
    return law
'''


@pytest.mark.ros
def test_the_same_plugin_runs_in_controller_node_over_dds(tmp_path, ros_env):
    """`controller_node -p strategy:=plugin -p plugin:=PATH.py:make_law` over real DDS == simulate(controller=...)."""
    from rosutil import RosProbe, start_controller, start_plant

    law = tmp_path / "half_pi.py"
    law.write_text(HALF_PI)
    case = {"wob_kn": 245.0}
    await_probe = {"await_subscriber": "test_probe"}
    with RosProbe() as probe:
        bit = probe.collect("dmm/bit_speed")
        with start_controller({**case, "strategy": "plugin", "plugin": f"{law}:make_law"}) as ctrl:
            with start_plant({**case, "reply_timeout_s": 5.0, **await_probe, "duration_s": 2.0}) as plant:
                probe.spin_until(lambda: not plant.alive(), 120.0, "the plant to finish")
                probe.spin_until(lambda: len(bit) >= 101, 30.0, "101 bit-speed samples")
                assert plant.wait(5) == 0, plant.output()
            assert ctrl.alive(), ctrl.output()
    cfg = load_twin_config(overrides={**case, "control_rate_hz": 100.0})
    ref = simulate(cfg, 2.0, start="spinup", controller=f"plugin:{law}:make_law").w_bit[::2]
    stiff = simulate(cfg, 2.0, start="spinup").w_bit[::2]
    assert len(bit) == 101
    np.testing.assert_allclose(bit.data, ref, rtol=0, atol=1e-12)
    assert np.max(np.abs(ref - stiff)) > 1e-3  # the plug-in, not the built-in PI, ran on the graph
