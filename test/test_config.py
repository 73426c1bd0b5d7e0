"""Configuration: one schema, one YAML, validated frozen dataclasses."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from drill_twin.config import (TABLE3, ControllerConfig, Section, StochasticParams, config_dir, load_params,
                               load_stochastic, load_twin_config, twin_config)
from drill_twin.core.simulate import simulate
from drill_twin.errors import ConfigError
from drill_twin.params import PARAMS, PARAMS_BY_NAME, ParamSpec, change_error, defaults


def test_twin_yaml_holds_exactly_the_schema_defaults():
    p = load_params(config_dir() / "twin.yaml")
    assert p == defaults()
    assert set(p) == {s.name for s in PARAMS}


def test_defaults_build_the_papers_case():
    cfg = load_twin_config(continuous=True)
    assert cfg == twin_config({}, continuous=True)
    assert cfg.controller.strategy == "stiff" and cfg.controller.kp == 120e3 and not cfg.controller.sampled
    assert cfg.controller.torque_limit_nm == math.inf
    assert cfg.set_speed_rpm == 120.0 and cfg.wob_kn == 245.0 and cfg.stochastic is None
    assert cfg.string.ir_kg_m2 == 900.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.wob_kn = 1.0  # type: ignore[misc]


def test_ros_params_file_sections_and_nesting(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    wob_kn: 200.0\n    softspeed:\n      kp: 1000.0\n"
                 "/rig1/plant_node:\n  ros__parameters:\n    wob_kn: 210.0\n"
                 "controller_node:\n  ros__parameters:\n    strategy: softspeed\n")
    p = load_params(f)
    assert p == {"wob_kn": 210.0, "softspeed.kp": 1000.0, "strategy": "softspeed"}
    cfg = twin_config(p)
    assert cfg.controller.kp == 1000.0 and cfg.wob_kn == 210.0


def test_stochastic_specs(tmp_path):
    assert load_stochastic("table3") == TABLE3
    f = tmp_path / "s.yaml"
    f.write_text("/**:\n  ros__parameters:\n    nu1: 0.3\n    nu2: 0.03\n    a0m: 0.2\n")
    assert load_stochastic(f) == StochasticParams(0.3, 0.03, 0.2)
    f.write_text("nu1: 0.3\n")
    with pytest.raises(ConfigError, match="lacks nu2, a0m"):
        load_stochastic(f)


@pytest.mark.parametrize(("params", "needle"), [
    ({"wob_kn": -1.0}, "wob_kn"),
    ({"strategy": "pid"}, "strategy"),
    ({"n_pipe_elements": 2.5}, "n_pipe_elements must be a finite integer"),
    ({"stochastic": "yes"}, "stochastic must be bool"),
    ({"stochastic": True, "nu1": 0.01, "nu2": 0.5}, "sqrt(2 nu1)"),
    ({"control_rate_hz": 300.0}, "whole multiple of dt_s"),
])
def test_bad_parameters_name_the_field(params, needle):
    with pytest.raises(ConfigError) as e:
        twin_config(params)
    assert needle in str(e.value)


def test_dataclass_validation_messages():
    with pytest.raises(ConfigError, match="di_m .* smaller than do_m"):
        Section("pipe", do_m=0.1, di_m=0.2, length_m=10.0)
    with pytest.raises(ConfigError, match="unknown controller 'x'"):
        ControllerConfig(strategy="x")
    with pytest.raises(ConfigError, match="torque_limit_nm"):
        ControllerConfig(torque_limit_nm=-5.0)


def test_stochastic_run_starts_from_the_deterministic_end_state():
    det = load_twin_config(continuous=True)
    d = simulate(det, 20.0)
    s = simulate(dataclasses.replace(det, stochastic=TABLE3), 20.0, seed=1)
    assert s.w_bit[0] == d.w_bit[-1] and s.w_top[0] == d.w_top[-1]
    # H burned in: a draw of the stationary law, not zero
    assert s.H[0] != 0.0 and abs(s.H[0]) < 5 * math.sqrt(TABLE3.variance)
    assert np.all(np.isfinite(s.w_bit))


def test_a_runtime_change_is_refused_for_a_non_finite_float_or_a_choice_outside_the_spec():
    own = {**PARAMS_BY_NAME, "fallback": ParamSpec("fallback", "internal", "", choices=("internal", "hold", "zero"))}
    assert change_error([("wob_kn", 200.0), ("strategy", "ztorque"), ("fallback", "hold")], own) is None
    assert change_error([("wob_kn", 200.0), ("a0", math.nan)]) == "a0 must be finite, got nan"
    assert change_error([("wob_kn", -math.inf)]) == "wob_kn must be finite, got -inf"
    assert change_error([("fallback", "brake")], own) == "fallback 'brake': choose one of internal, hold, zero"
    assert change_error([("strategy", "pid")]) == "strategy 'pid': choose one of stiff, softspeed, ztorque"
    assert change_error([("fallback", "brake")]) is None  # not the schema's: the node's own specs say
    assert change_error([("n_pipe_elements", 10)]) is None  # an int is the descriptor's to check
