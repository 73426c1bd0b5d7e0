"""The launch file and `drill-twin up` start the same graph: the same nodes, the same own parameters.

There is no ROS 2 ``launch`` package on these machines (not on PyPI), so the few launch
classes the file uses are stood in by recorders of their arguments; what is checked is
our launch file's content (which nodes, with which parameters, for each argument value),
not the ROS graph.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from drill_twin.cli.up import node_ros_args
from drill_twin.errors import ConfigError
from drill_twin.runtime.graph import CONTROLLERS, MODES, twin_node_params

ROOT = Path(__file__).resolve().parent.parent


class _Arg:
    def __init__(self, name, default_value=None, description=""):
        self.name, self.default_value = name, default_value


class _Config:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


class _Opaque:
    def __init__(self, function):
        self.function = function


class _Description:
    def __init__(self, entities):
        self.entities = entities


class _Node:
    def __init__(self, **kw):
        self.kw = kw


@pytest.fixture
def launch_file(monkeypatch):
    mods = {
        "launch": types.SimpleNamespace(LaunchDescription=_Description),
        "launch.actions": types.SimpleNamespace(DeclareLaunchArgument=_Arg, OpaqueFunction=_Opaque),
        "launch.substitutions": types.SimpleNamespace(LaunchConfiguration=_Config),
        "launch_ros": types.SimpleNamespace(),
        "launch_ros.actions": types.SimpleNamespace(Node=_Node),
        "ament_index_python": types.SimpleNamespace(),
        "ament_index_python.packages": types.SimpleNamespace(get_package_share_directory=lambda pkg: f"/opt/{pkg}"),
    }
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("twin_launch", ROOT / "launch" / "twin_launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ld = module.generate_launch_description()
    defaults = {e.name: e.default_value for e in ld.entities if isinstance(e, _Arg)}
    (opaque,) = [e for e in ld.entities if isinstance(e, _Opaque)]

    def nodes(**args):
        return [n.kw for n in opaque.function({**defaults, **args})]

    return defaults, nodes


def _parse(args):
    """``-p k:=v`` arguments -> {k: v} with ROS's literal rules for the values up writes."""
    out = {}
    for flag, kv in zip(args[::2], args[1::2]):
        assert flag == "-p"
        k, v = kv.split(":=", 1)
        out[k] = {"true": True, "false": False}.get(v, v)
    return out


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_launch_and_up_give_each_node_the_same_own_parameters(launch_file, mode, controller):
    defaults, nodes = launch_file
    launched = nodes(mode=mode, controller=controller, namespace="rig1")
    by_name = {n["name"]: n for n in launched}
    up = {name: _parse(args) for name, args in node_ros_args(mode, controller).items()}
    assert set(by_name) == set(up) == ({"plant_node"} if controller == "none" else {"plant_node", "controller_node"})
    for name, n in by_name.items():
        params_file, own = n["parameters"]
        assert params_file == "/opt/drill_twin/config/twin.yaml" and n["namespace"] == "rig1"
        assert n["executable"] == name
        assert own == up[name]


def test_the_plant_is_the_clock_in_lockstep_and_nobody_uses_sim_time_in_real_time():
    lock = twin_node_params("lockstep", "stiff")
    assert "use_sim_time" not in lock["plant_node"] and lock["controller_node"]["use_sim_time"] is True
    real = twin_node_params("realtime", "softspeed")
    assert real["controller_node"]["use_sim_time"] is False and real["plant_node"]["mode"] == "realtime"
    assert real["plant_node"]["strategy"] == real["controller_node"]["strategy"] == "softspeed"


def test_defaults_agree_and_bad_values_are_errors(launch_file):
    import drill_twin.cli.up as up

    defaults, nodes = launch_file
    assert defaults["mode"] == "lockstep" and defaults["controller"] == "stiff"
    import inspect

    sig = inspect.signature(up.closed_loop)
    assert sig.parameters["mode"].default == defaults["mode"]
    assert sig.parameters["controller"].default == defaults["controller"]
    with pytest.raises(ConfigError, match="mode"):
        nodes(mode="fast")
    with pytest.raises(ConfigError, match="controller"):
        nodes(controller="bogus")
