"""`drill-twin warm` and the warm-up helpers."""

from __future__ import annotations

from drill_twin.cli import main as cli_main
from drill_twin.config import load_twin_config
from drill_twin.runtime.warm import kernel_signatures, warm_twin


def test_warm_fills_every_path_and_says_so(capsys):
    assert cli_main(["warm"]) == 0
    out = capsys.readouterr().out
    for part in ("plant (held step)", "plant, stochastic", "controller", "simulate", "Monte Carlo batch"):
        assert part in out
    assert "kernels ready in" in out


def test_after_warm_twin_a_plant_run_compiles_nothing_more():
    from drill_twin.runtime.supervisor import Supervisor

    cfg = load_twin_config(overrides={"stochastic": True})
    warm_twin(cfg, cfg.controller.control_period_s)
    n = kernel_signatures()
    sup = Supervisor(cfg, cfg.controller.control_period_s)
    for _ in range(3):
        sup.begin_sample()
        sup.step(sup.fallback_torque())  # the internal loop, the held step, the noise
    _ = sup.twin.tob
    assert kernel_signatures() == n and n > 0
