"""The kernel benchmark compares like with like: with the same normals the one step's severities are within
1e-6 of the frozen baseline kernel's (the accuracy bar; the step fuses multiply-adds, so the bits
differ), and benchmarks/bench_kernel.py runs (tiny sizes; it reports speed, tests never check wall-clock)."""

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
def test_step_is_within_1e6_of_the_frozen_baseline_kernel(baseline, continuous):
    """20 s of stochastic stick-slip (the baseline knows Eq. 5 only; the other laws are checked
    against the oracle in test_step.py)."""
    old, _ = baseline
    cfg = load_twin_config(overrides={"wob_kn": 245.0}, continuous=continuous)
    x0 = deterministic_run(cfg, 5.0).x_final[:, 0]
    s = replace(cfg, stochastic=TABLE3)
    a = old.run_batch(s, 20.0, x0, [realization_rng(2, 1, r) for r in range(20)], window_s=10.0)
    b = run_batch(s, 20.0, x0, [realization_rng(2, 1, r) for r in range(20)], window_s=10.0)
    assert np.all(np.isfinite(a.severity)) and np.ptp(a.severity) > 0.01  # stochastic stick-slip, not a flat line
    np.testing.assert_allclose(b.severity, a.severity, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.x_final, a.x_final, rtol=1e-6, atol=1e-6)


def test_bench_kernel_runs(baseline, capsys):
    _, bench = baseline
    assert bench.main(["--realizations", "4", "--seconds", "0.2", "--repeat", "1", "--plugin-realizations", "4",
                       "--plugin-seconds", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "within 1e-6 of the baseline's: True" in out and "plug-in / built-in" in out
