"""The nodes' parameters come from the one schema, and a params file configures nodes and CLIs alike.

The nodes are built in a subprocess (rclpy stays out of this test process's imports),
from ``--ros-args --params-file F``; their TwinConfig must equal what the CLIs'
``load_twin_config(F)`` builds, and each live parameter's descriptor must carry the
schema's range, unit and read-only flag.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from drill_twin.config import load_twin_config
from drill_twin.params import PARAMS, PARAMS_BY_NAME

pytestmark = pytest.mark.ros

PARAMS_FILE = """\
/**:
  ros__parameters:
    ir_kg_m2: 1100.0
    n_pipe_elements: 12
    wob_kn: 200.0
    set_speed_rpm: 90.0
    stochastic: true
    nu1: 0.0317
    nu2: 0.0167
    a0m: 0.2290
    seed: 42
    control_rate_hz: 200.0
    strategy: ztorque
    torque_limit_nm: 40000.0
    ztorque:
      mobility: 0.3
plant_node:
  ros__parameters:
    wob_kn: 230.0
"""

SCRIPT = textwrap.dedent("""
    import json, sys
    import rclpy
    from drill_twin.ros.plant_node import PlantNode
    from drill_twin.ros.controller_node import ControllerNode
    rclpy.init(args=["--ros-args", "--params-file", sys.argv[1]])
    out = {}
    for cls in (PlantNode, ControllerNode):
        n = cls()
        descs = {}
        for name in n._parameters:
            d = n.describe_parameter(name)
            descs[name] = {"description": d.description, "read_only": d.read_only,
                           "fmin": [r.from_value for r in d.floating_point_range],
                           "fmax": [r.to_value for r in d.floating_point_range],
                           "imin": [r.from_value for r in d.integer_range],
                           "imax": [r.to_value for r in d.integer_range]}
        out[n.get_name()] = {"cfg": repr(n.cfg), "descriptors": descs}
        n.destroy_node()
    rclpy.shutdown()
    print(json.dumps(out))
""")


@pytest.fixture(scope="module")
def nodes(tmp_path_factory):
    from conftest import require_loopback_env  # module scope: the function-scoped ros_env can't be used

    f = tmp_path_factory.mktemp("params") / "twin.yaml"
    f.write_text(PARAMS_FILE)
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(f)], env=require_loopback_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-3000:]
    return f, json.loads(r.stdout.strip().splitlines()[-1])


def test_params_file_gives_the_plant_the_same_twin_config_as_the_cli(nodes):
    f, out = nodes
    cli_cfg = load_twin_config(f)  # what `drill-twin simulate --config F` builds
    assert out["plant_node"]["cfg"] == repr(cli_cfg)
    assert cli_cfg.wob_kn == 230.0 and cli_cfg.stochastic is not None and cli_cfg.seed == 42  # file really read


def test_params_file_gives_the_controller_the_same_controller_config(nodes):
    f, out = nodes
    cli_cfg = load_twin_config(f)
    ctrl = out["controller_node"]["cfg"]
    assert repr(cli_cfg.controller) in ctrl and repr(cli_cfg.string) in ctrl
    assert cli_cfg.controller.strategy == "ztorque" and cli_cfg.controller.control_period_s == 0.005


@pytest.mark.parametrize("node", ["plant_node", "controller_node"])
def test_live_parameters_match_the_schema(nodes, node):
    _, out = nodes
    descs = out[node]["descriptors"]
    expected = {p.name for p in PARAMS} if node == "plant_node" else None
    declared = {n for n in descs if n in PARAMS_BY_NAME}
    if expected is not None:
        assert declared == expected
    assert {"strategy", "set_speed_rpm", "torque_limit_nm", "stiff.kp", "ir_kg_m2"} <= declared
    for name in declared:
        spec = PARAMS_BY_NAME[name]
        d = descs[name]
        assert spec.description in d["description"], name
        if spec.unit:
            assert f"[{spec.unit}]" in d["description"], name
        if spec.read_only:
            assert d["read_only"], name
        if spec.min is not None and isinstance(spec.default, float):
            assert d["fmin"] == [spec.min] and d["fmax"] == [spec.max], name
        elif spec.min is not None and isinstance(spec.default, int) and not isinstance(spec.default, bool):
            assert d["imin"] == [spec.min] and d["imax"] == [spec.max], name
    # runtime-changeable where a driller or an operator needs it, read-only where a restart is needed
    assert not descs["set_speed_rpm"]["read_only"] and descs["ir_kg_m2"]["read_only"]
    if node == "plant_node":
        assert not descs["wob_kn"]["read_only"] and descs["mode"]["read_only"]


@pytest.mark.parametrize("override, expect", [("wob_kn:=200", "write e.g. 200.0"), ("mode:=fast", "mode 'fast'"),
                                              ("nu2:=0.9", "nu2"),
                                              ("await_subscriber:=recorder,estimator_node:top_drive/sped",
                                               "await_subscriber entry 'estimator_node:top_drive/sped'")])
def test_bad_start_parameters_are_one_error_line_exit_2(override, expect, ros_env):
    extra = ["-p", "stochastic:=true"] if override.startswith("nu2") else []
    r = subprocess.run([sys.executable, "-m", "drill_twin.ros.plant_node", "--ros-args", "-p", override, *extra],
                       env=ros_env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr[-2000:]
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and expect in errors[0], r.stderr[-2000:]
    assert "Traceback" not in r.stderr
