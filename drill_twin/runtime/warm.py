"""Compile (or load from numba's cache) every kernel a twin process needs, before its clock starts.

With a cold cache (a fresh install, or any edit of a ``drill_twin/core`` file, since the cache
follows the source) the first call of the step compiles for about a minute on a 2-core machine.
A node that did that inside its first control period would start real time a minute late
(a watchdog trip, thousands of missed periods) and lock-step a minute slower. So the nodes
call :func:`warm_twin` / :func:`warm_controller` before they handshake and log how long it
took, and ``drill-twin warm`` (run by the install step) fills the cache for every path.

Every kernel is run on throwaway objects: the twin's own state and random stream are untouched.
"""

from __future__ import annotations

import time
from dataclasses import replace

from ..config import TwinConfig

__all__ = ["warm_twin", "warm_controller", "warm_all", "kernel_signatures"]


def kernel_signatures() -> int:
    """How many compiled (or cache-loaded) signatures the package's kernels hold now.

    A count that grows after :func:`warm_twin` means a kernel was compiled or loaded later: inside a
    control period, which is what warming prevents (the plant reports the difference)."""
    import sys

    from numba.core.registry import CPUDispatcher

    n = 0
    for name, mod in list(sys.modules.items()):
        if mod is None or not name.startswith("drill_twin.core"):
            continue
        for v in vars(mod).values():
            if isinstance(v, CPUDispatcher):
                n += len(v.signatures)
    return n


def warm_twin(cfg: TwinConfig, period_s: float) -> float:
    """Run one period of a throwaway :class:`~drill_twin.core.plant.SteppedTwin` of ``cfg`` (the plant
    node's kernels: the held and the prescribed step, the torque on bit, the internal speed loop); seconds it took."""
    from ..core.plant import SteppedTwin
    from ..core.simulate import make_controller

    t0 = time.perf_counter()
    twin = SteppedTwin(cfg, period_s)
    twin.step(make_controller(cfg).update(twin.top_speed, twin.period_s))
    twin.step_speed(twin.top_speed)  # the prescribed step (top_drive_mode: speed)
    _ = twin.tob
    return time.perf_counter() - t0


def warm_controller(cfg: TwinConfig, period_s: float) -> float:
    """One sample of a throwaway :class:`~drill_twin.core.controllers.PIController` of ``cfg``; seconds."""
    from ..core.simulate import make_controller

    t0 = time.perf_counter()
    ctrl = make_controller(cfg)
    ctrl.update(0.0, period_s)
    ctrl.update(0.0, period_s, applied_torque=0.0)
    return time.perf_counter() - t0


def warm_all(cfg: TwinConfig) -> dict[str, float]:
    """Every path's kernels for ``cfg``'s string and law (deterministic and stochastic; continuous,
    sampled and delayed control; one realization and a batch): seconds per part."""
    from ..config import TABLE3
    from ..core.batch import run
    from ..core.normals import stream_for
    from ..core.plant import make_dynamics
    from ..core.simulate import simulate

    sampled = cfg.controller if cfg.controller.sampled else replace(cfg.controller, control_period_s=0.01)
    out: dict[str, float] = {}
    sc = replace(cfg, controller=sampled)
    out["plant (held step)"] = warm_twin(sc, sampled.control_period_s)
    out["plant, stochastic"] = warm_twin(replace(sc, stochastic=cfg.stochastic or TABLE3), sampled.control_period_s)
    out["controller"] = warm_controller(sc, sampled.control_period_s)
    t0 = time.perf_counter()
    simulate(replace(cfg, controller=replace(sampled, control_period_s=0.0, delay_periods=0)), 0.02)
    simulate(replace(sc, controller=replace(sampled, delay_periods=1)), 0.02)
    out["simulate (continuous, sampled)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    st = replace(sc, stochastic=cfg.stochastic or TABLE3)
    x0 = make_dynamics(st).rest_state()
    run(st, 0.02, x0, [stream_for([0, 0, r]) for r in range(2)], window_s=0.01)
    out["Monte Carlo batch"] = time.perf_counter() - t0
    return out
