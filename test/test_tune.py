"""Gain tuning (drill_twin/maps/tune.py, ``drill-twin tune``): never worse than the start, reproducible, usable output."""

from __future__ import annotations


import numpy as np
import pytest

from drill_twin.cli import main as cli_main
from drill_twin.config import TABLE3, load_twin_config
from drill_twin.errors import ConfigError
from drill_twin.maps import MapSpec
from drill_twin.maps.tune import Score, evaluate, score_map, tune

GRID = dict(rpm=(60.0, 120.0), wob_kn=(191.0, 245.0), duration_s=12.0, window_s=6.0, control_rate_hz=100.0)


def test_score_is_lexicographic_and_counts_blow_ups_as_severe():
    assert score_map(np.array([[0.5, 0.9], [np.nan, 0.1]])) == Score(0.5, pytest.approx(0.5))
    a, b = Score(0.25, 1.4), Score(0.5, 0.1)
    assert a < b and a.scalar(4) < b.scalar(4)  # one severe point fewer outweighs any mean
    assert Score(0.25, 0.3) < Score(0.25, 0.4)


@pytest.mark.parametrize("method", ["nelder-mead", "de"])
def test_tuned_gains_are_never_worse_than_the_start_and_reproduce(method):
    spec = MapSpec(controller="stiff", **GRID)
    res = tune(spec, method=method, max_evals=6, seed=1)
    assert res.start.index == 0 and res.start.gains == (120e3, 120e3)  # the configured stiff gains, exactly
    assert res.best.score <= res.start.score
    assert res.best.score == min(e.score for e in res.history)
    assert len(res.history) <= 6
    lo, hi = res.bounds
    assert all(lo[0] <= e.gains[0] <= lo[1] and hi[0] <= e.gains[1] <= hi[1] for e in res.history)
    again, vals = evaluate(spec, spec.base_config(), *res.best.gains)  # same grid, same seeds: same answer
    assert again == res.best.score
    np.testing.assert_array_equal(vals, res.best.values)


def test_stochastic_tuning_compares_on_the_same_draws():
    spec = MapSpec(controller="softspeed", stochastic=TABLE3, realizations=3, **{**GRID, "rpm": (120.0,)})
    res = tune(spec, max_evals=4)
    assert res.best.score <= res.start.score
    s0, _ = evaluate(spec, spec.base_config(), *res.start.gains)
    assert s0 == res.start.score  # the start re-evaluated: identical (draws keyed by seed, point, realization)


def test_bad_tuning_arguments():
    spec = MapSpec(controller="stiff", **GRID)
    with pytest.raises(ConfigError, match="outside its bounds"):
        tune(spec, bounds=((1.0, 10.0), (1.0, 1e6)), max_evals=1)
    with pytest.raises(ConfigError, match="> 0"):
        tune(spec, start=(0.0, 1.0), max_evals=1)
    with pytest.raises(ConfigError, match="unknown tuning method"):
        tune(spec, method="bfgs")


def test_cli_writes_params_maps_and_history(tmp_path, capsys):
    out = tmp_path / "tuned"
    rc = cli_main(["tune", "--controller", "plugin:drill_twin.plugins.example_pi:make_law", "--rpm", "120",
                   "--wob-kn", "191:245:2", "--duration", "10", "--window", "5", "--max-evals", "3", "--workers", "1",
                   "--no-progress", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    for f in ("params.yaml", "history.csv", "maps.csv", "before_after.png"):
        assert (out / f).stat().st_size > 0
    cfg = load_twin_config(out / "params.yaml")  # the params file loads and carries the tuned gains
    hist = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    best = int(hist["best_so_far"][-1])
    assert cfg.controller.kp == hist["kp"][best] and cfg.controller.ki == hist["ki"][best]
    assert hist["share_severe"][best] <= hist["share_severe"][0]
    rows = np.genfromtxt(out / "maps.csv", delimiter=",", names=True)
    assert rows.size == 2 and np.all(np.isfinite(rows["severity_start"]))


@pytest.mark.parametrize("args,msg", [
    (["--kp-bounds", "5:1"], "--kp-bounds"),
    (["--kp", "-3"], "--kp"),
    (["--rpm", "x"], "--rpm"),
    (["--controller", "plugin:/no/such/file.py:make_law"], "no file"),
])
def test_cli_bad_input_is_one_error_line(tmp_path, capsys, args, msg):
    rc = cli_main(["tune", "--rpm", "120", "--wob-kn", "245", "--duration", "4", "--window", "2", "--max-evals", "1",
                   "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error:") and msg in err[0]
