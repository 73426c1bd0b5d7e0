"""The kernel benchmark compares like with like: the one step equals the frozen baseline kernel bit for bit,
and benchmarks/bench_kernel.py runs (tiny sizes; it reports speed, tests never check wall-clock)."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from drill_twin.config import TABLE3, load_twin_config
from drill_twin.core.batch import deterministic_run, realization_rng, run_batch

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def baseline():
    sys.path.insert(0, str(BENCH))
    try:
        import baseline_kernel
        import bench_kernel
    finally:
        sys.path.remove(str(BENCH))
    return baseline_kernel, bench_kernel


@pytest.mark.parametrize("continuous", [True, False])
def test_step_equals_the_frozen_baseline_kernel(baseline, continuous):
    old, _ = baseline
    cfg = load_twin_config(overrides={"wob_kn": 245.0}, continuous=continuous)
    x0 = deterministic_run(cfg, 5.0).x_final[:, 0]
    s = replace(cfg, stochastic=TABLE3)
    a = old.run_batch(s, 3.0, x0, [realization_rng(2, 1, r) for r in range(40)], window_s=2.0)
    b = run_batch(s, 3.0, x0, [realization_rng(2, 1, r) for r in range(40)], window_s=2.0)
    np.testing.assert_array_equal(a.severity, b.severity)
    np.testing.assert_array_equal(a.x_final, b.x_final)


def test_bench_kernel_runs(baseline, capsys):
    _, bench = baseline
    assert bench.main(["--realizations", "4", "--seconds", "0.2", "--repeat", "1", "--plugin-realizations", "4",
                       "--plugin-seconds", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "severities identical to the baseline's: True" in out and "plug-in / built-in" in out
