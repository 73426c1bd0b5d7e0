"""One grid point: its deterministic run, its stochastic realizations, its JSON line.

One grid point = one deterministic run (its severity is the deterministic map, its end
state is where the stochastic realizations start, as in the paper) plus, when stochastic,
``realizations`` runs of the batch kernel (:mod:`drill_twin.core.batch`). Realization
``r`` at point ``g`` draws from the counter-based stream (seed, g, r)
(:func:`drill_twin.core.batch.realization_rng`, :mod:`drill_twin.core.normals`).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, replace
from typing import Iterable

import numpy as np
from numpy.typing import NDArray

from ..config import TwinConfig
from ..core.batch import deterministic_run, realization_rng, run_batch
from ..core.plant import make_dynamics
from ..core.plugin import law_for
from .result import MapResult
from .spec import MapSpec

__all__ = ["PointResult", "compute_point", "reference_point", "assemble"]


@dataclass(frozen=True)
class PointResult:
    """One grid point: deterministic severity and the per-realization severities.

    ``severities`` holds NaN where a realization blew up; ``blowups`` lists
    ``(realization, t_s)`` (realization -1 = the deterministic run).
    """

    g: int
    rpm: float
    wob_kn: float
    det_severity: float
    severities: tuple[float, ...] = ()
    blowups: tuple[tuple[int, float], ...] = ()
    wall_s: float = 0.0

    def to_json(self) -> str:
        d = asdict(self)
        d["severities"] = [None if math.isnan(v) else v for v in self.severities]
        d["det_severity"] = None if math.isnan(self.det_severity) else self.det_severity
        return json.dumps(d)

    @classmethod
    def from_json(cls, line: str) -> "PointResult":
        d = json.loads(line)
        nan = float("nan")
        return cls(g=int(d["g"]), rpm=float(d["rpm"]), wob_kn=float(d["wob_kn"]),
                   det_severity=nan if d["det_severity"] is None else float(d["det_severity"]),
                   severities=tuple(nan if v is None else float(v) for v in d["severities"]),
                   blowups=tuple((int(r), float(t)) for r, t in d["blowups"]), wall_s=float(d.get("wall_s", 0.0)))


def _det_start(spec: MapSpec, cfg: TwinConfig) -> NDArray[np.float64]:
    plant = make_dynamics(cfg)
    if spec.start == "equilibrium":
        return plant.equilibrium_state(cfg.omega_set, cfg.wob_n, cfg.controller.ki)
    return plant.rest_state()


def compute_point(spec: MapSpec, g: int, base: TwinConfig | None = None) -> PointResult:
    """Run grid point ``g`` with the batch kernel (the task every executor runs).

    ``base`` is the loaded base config; executors ship it with the task so that workers
    (possibly on other machines) never need the config files.
    """
    t0 = time.perf_counter()
    cfg = spec.point_config(g, base)
    law = law_for(spec.controller, cfg)  # a plug-in controller law (None: the built-in PI)
    det = deterministic_run(cfg, spec.duration_s, window_s=spec.window_s, record_period_s=spec.record_period_s,
                            x0=_det_start(spec, cfg), law=law)
    blowups: list[tuple[int, float]] = []
    det_sev = float(det.severity[0])
    sevs: tuple[float, ...] = ()
    if det.blowup_index[0] >= 0:
        blowups.append((-1, float(det.blowup_index[0] * det.period_s)))
        sevs = (float("nan"),) * (spec.realizations if spec.stochastic is not None else 0)
    elif spec.stochastic is not None:
        rngs = [realization_rng(spec.seed, g, r) for r in range(spec.realizations)]
        res = run_batch(replace(cfg, stochastic=spec.stochastic), spec.duration_s, det.x_final[:, 0], rngs,
                        window_s=spec.window_s, record_period_s=spec.record_period_s, time_chunk_s=5.0,
                        law=None if law is None else law.repeated(spec.realizations))
        sevs = tuple(float(v) for v in res.severity)
        blowups += [(int(r), float(res.blowup_index[r] * res.period_s)) for r in res.blown_up]
    i, j = spec.indices(g)
    return PointResult(g=int(g), rpm=spec.rpm[i], wob_kn=spec.wob_kn[j], det_severity=det_sev, severities=sevs,
                       blowups=tuple(blowups), wall_s=time.perf_counter() - t0)


def reference_point(spec: MapSpec, g: int, realizations: Iterable[int] | None = None) -> PointResult:
    """The same grid point by the plain single-trajectory path (:func:`simulate`), for checks.

    ``realizations`` picks which realizations to run (default all); the others are NaN.
    """
    from ..core.simulate import simulate
    from ..errors import BlowUpError

    t0 = time.perf_counter()
    cfg = spec.point_config(g)
    kw = dict(window_s=spec.window_s, record_period_s=spec.record_period_s)
    det = simulate(cfg, spec.duration_s, x0=_det_start(spec, cfg), **kw)
    sevs = []
    blowups: list[tuple[int, float]] = []
    if spec.stochastic is not None:
        chosen = set(range(spec.realizations) if realizations is None else realizations)
        scfg = replace(cfg, stochastic=spec.stochastic)
        for r in range(spec.realizations):
            if r not in chosen:
                sevs.append(float("nan"))
                continue
            try:
                sevs.append(simulate(scfg, spec.duration_s, x0=det.x_final, seed=[spec.seed, g, r], **kw).severity)
            except BlowUpError:
                sevs.append(float("nan"))
                blowups.append((r, float("nan")))
    i, j = spec.indices(g)
    return PointResult(g=int(g), rpm=spec.rpm[i], wob_kn=spec.wob_kn[j], det_severity=det.severity,
                       severities=tuple(sevs), blowups=tuple(blowups), wall_s=time.perf_counter() - t0)


def assemble(spec: MapSpec, points: Iterable[PointResult]) -> MapResult:
    """The map of ``spec`` from the finished points (NaN where none)."""
    nr, nw = spec.shape
    det = np.full((nr, nw), np.nan)
    done = np.zeros((nr, nw), dtype=bool)
    sev = np.full((nr, nw, spec.realizations), np.nan) if spec.stochastic is not None else None
    blow: list[tuple[float, float, int, float]] = []
    for p in sorted(points, key=lambda p: p.g):
        i, j = spec.indices(p.g)
        det[i, j] = p.det_severity
        done[i, j] = True
        if sev is not None:
            sev[i, j] = p.severities
        blow += [(p.rpm, p.wob_kn, r, t) for r, t in p.blowups]
    return MapResult(spec_settings=spec.settings(), rpm=np.array(spec.rpm), wob_kn=np.array(spec.wob_kn), det=det,
                     sev=sev, percentile=spec.percentile, done=done, blowups=tuple(blow))
