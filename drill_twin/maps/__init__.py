"""Severity maps over (top speed, WOB): deterministic and stochastic Monte Carlo.

The package's seams:

* :mod:`.spec` -- :class:`MapSpec` (grid, run settings, limits) and :func:`parse_range`;
* :mod:`.point` -- one grid point (:func:`compute_point`, :class:`PointResult`, :func:`assemble`);
* :mod:`.result` -- :class:`MapResult`, the map in memory, and its statistics;
* :mod:`.store` -- the output directory (settings, point log, lock, result files);
* :mod:`.executors` -- generic serial / process-pool / Dask execution of tasks.

Reproducibility: realization ``r`` at grid point ``g`` (``g = i_rpm * n_wob + i_wob``)
draws from the counter-based stream (seed, g, r) (:mod:`drill_twin.core.normals`) -- independent of how the grid is
scheduled (one process, ``--workers N``, a Dask cluster, an interrupted and resumed run),
so the same seed gives the same map on every path. Finished points are appended to
``DIR/points.jsonl`` as they arrive, so an interrupted run keeps them and ``resume=True``
continues where it stopped.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterator, TextIO

from ..errors import ConfigError
from .executors import Progress, run_tasks
from .point import PointResult, assemble, compute_point, reference_point
from .result import MapResult
from .spec import FIELD_POINTS, MapSpec, parse_range, stochastic_from_arg
from .store import POINTS_FILE, SETTINGS_FILE, PointLog, prepare_out_dir, read_map, unlock_dir, write_outputs

__all__ = [
    "parse_range",
    "MapSpec",
    "PointResult",
    "MapResult",
    "compute_point",
    "reference_point",
    "run_map",
    "prepare_out_dir",
    "assemble",
    "stochastic_from_arg",
    "read_map",
    "write_outputs",
    "Progress",
    "POINTS_FILE",
    "SETTINGS_FILE",
    "FIELD_POINTS",
]


def run_map(spec: MapSpec, out_dir: str | os.PathLike, *, workers: int = 1, scheduler: str | None = None,
            resume: bool = False, progress: bool = True, stream: TextIO | None = None,
            on_point: Callable[[PointResult], None] | None = None,
            finished: dict[int, PointResult] | None = None) -> MapResult:
    """Compute every grid point not yet in ``out_dir`` and write the outputs.

    ``finished``: the result of :func:`prepare_out_dir` if already called (the CLI checks
    the directory before any work). Raises KeyboardInterrupt after saving what finished.
    """
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    out = Path(out_dir)
    done = prepare_out_dir(out, spec, resume) if finished is None else finished
    todo = [g for g in range(spec.n_points) if g not in done]
    prog = Progress(spec.n_points, len(done), stream) if progress else None
    log = PointLog(out / POINTS_FILE)
    try:
        base = spec.base_config() if todo else None
        it: Iterator[PointResult] = run_tasks(compute_point, [(spec, g, base) for g in todo], workers=workers,
                                              scheduler=scheduler)
        try:
            for p in it:
                done[p.g] = p
                log.write(p)
                if on_point is not None:
                    on_point(p)
                if prog is not None:
                    prog.update()
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()
    except KeyboardInterrupt:
        log.close()
        write_outputs(assemble(spec, done.values()), out)  # the points so far, no figure
        unlock_dir(out)
        raise
    except BaseException:
        log.close()
        unlock_dir(out)
        raise
    log.close()
    try:
        result = assemble(spec, done.values())
        write_outputs(result, out)
        from .plot import plot_map  # matplotlib only where a figure is drawn

        plot_map(result, Path(out) / "severity.png")
    finally:
        unlock_dir(out)
    return result
