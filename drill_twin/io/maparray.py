"""Severity-map files: ``severity.csv`` (one row per grid point) and ``severity.nc``.

The NetCDF file (NetCDF-3 64-bit offset, written by xarray with its scipy engine: no HDF5 library needed) is self-describing: dims
``rpm``, ``wob_kn``, ``realization``; variables ``severity_deterministic``,
``severity_stochastic`` (every realization), the percentile/mean/std maps, blow-up
counts and a ``done`` mask; the run's full settings (grid, controller, stochastic
parameters, seeds, every twin parameter) as JSON in the ``settings`` attribute.
No ROS import here.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from ..maps import MapResult

__all__ = ["write_csv", "write_netcdf", "read_netcdf", "read_map", "write_outputs", "csv_columns"]


def _pct_name(q: float) -> str:
    return f"severity_p{q:g}".replace(".", "_")


def csv_columns(res: "MapResult") -> list[str]:
    cols = ["rpm", "wob_kn", "severity_deterministic"]
    if res.stochastic:
        cols += [_pct_name(res.percentile), "severity_mean", "severity_std", "p_severe", "n_valid", "n_blown_up"]
    return cols


def _fmt(v: float) -> str:
    return "nan" if not math.isfinite(v) else repr(float(v))


def write_csv(res: "MapResult", path: str | os.PathLike) -> None:
    """One row per finished grid point (rpm outer, WOB inner), full float precision."""
    st = res.stats()
    tmp = Path(str(path) + ".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(csv_columns(res))
        for i, rpm in enumerate(res.rpm):
            for j, wob in enumerate(res.wob_kn):
                if not res.done[i, j]:
                    continue
                row = [_fmt(rpm), _fmt(wob), _fmt(res.det[i, j])]
                if res.stochastic:
                    row += [_fmt(st["pct"][i, j]), _fmt(st["mean"][i, j]), _fmt(st["std"][i, j]), _fmt(st["p_severe"][i, j]),
                            str(int(st["n_valid"][i, j])), str(int(st["n_blown_up"][i, j]))]
                w.writerow(row)
    os.replace(tmp, path)


def write_netcdf(res: "MapResult", path: str | os.PathLike) -> None:
    import xarray as xr

    coords = {"rpm": ("rpm", res.rpm, {"units": "rpm", "long_name": "top-drive set speed"}),
              "wob_kn": ("wob_kn", res.wob_kn, {"units": "kN", "long_name": "weight on bit"})}
    data = {
        "severity_deterministic": (("rpm", "wob_kn"), res.det,
                                   {"units": "1", "long_name": "stick-slip severity (Eq. 33), deterministic run"}),
        "done": (("rpm", "wob_kn"), res.done.astype(np.int8), {"long_name": "1 where the grid point is finished"}),
    }
    if res.stochastic:
        st = res.stats()
        coords["realization"] = ("realization", np.arange(res.sev.shape[2]), {})
        data["severity_stochastic"] = (("rpm", "wob_kn", "realization"), res.sev,
                                       {"units": "1", "long_name": "severity per realization (NaN = blew up)"})
        data["severity_percentile"] = (("rpm", "wob_kn"), st["pct"],
                                       {"units": "1", "percentile": res.percentile,
                                        "long_name": f"{res.percentile:g}th percentile of the stochastic severity"})
        data["severity_mean"] = (("rpm", "wob_kn"), st["mean"], {"units": "1"})
        data["severity_std"] = (("rpm", "wob_kn"), st["std"], {"units": "1", "ddof": 1})
        data["p_severe"] = (("rpm", "wob_kn"), st["p_severe"],
                            {"units": "1", "long_name": "fraction of valid realizations with severity > 0.8"})
        data["n_blown_up"] = (("rpm", "wob_kn"), st["n_blown_up"].astype(np.int32), {})
    blow = np.array([b for b in res.blowups], dtype=float).reshape(-1, 4)
    ds = xr.Dataset({k: xr.Variable(*v) for k, v in data.items()},
                    coords={k: xr.Variable(*v) for k, v in coords.items()})
    ds["blowups"] = xr.Variable(("blowup", "blowup_field"), blow,
                                {"long_name": "realizations whose state became non-finite",
                                 "columns": "rpm, wob_kn, realization (-1 = deterministic run), t_s"})
    ds.attrs.update({
        "title": "drill_twin torsional stick-slip severity map",
        "settings": json.dumps(res.spec_settings, sort_keys=True),
        "percentile": res.percentile,
        "severity_definition": "(max - min of bit speed) / (2 Omega) over the last window_s seconds",
        "conventions": "severity_stochastic[rpm, wob_kn, r] uses numpy.random.default_rng([seed, g, r]), "
                       "g = i_rpm * n_wob + i_wob",
    })
    tmp = Path(str(path) + ".tmp")
    ds.to_netcdf(tmp, engine="scipy")
    os.replace(tmp, path)


def read_netcdf(path: str | os.PathLike) -> "MapResult":
    """Read a ``severity.nc`` back into a :class:`~drill_twin.maps.MapResult`."""
    import xarray as xr

    from ..maps import MapResult

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"no severity map file at {p}")
    try:
        with xr.open_dataset(p, engine="scipy") as ds:
            ds = ds.load()
    except (OSError, ValueError) as err:
        raise ConfigError(f"{p} is not a readable severity map: {err}") from err
    if "severity_deterministic" not in ds:
        raise ConfigError(f"{p} is not a drill_twin severity map (no severity_deterministic)")
    sev = ds["severity_stochastic"].values if "severity_stochastic" in ds else None
    blow = tuple((float(a), float(b), int(c), float(d)) for a, b, c, d in ds["blowups"].values)
    return MapResult(spec_settings=json.loads(ds.attrs.get("settings", "{}")), rpm=ds["rpm"].values,
                     wob_kn=ds["wob_kn"].values, det=ds["severity_deterministic"].values, sev=sev,
                     percentile=float(ds.attrs.get("percentile", 95.0)), done=ds["done"].values.astype(bool),
                     blowups=blow)


def read_map(path: str | os.PathLike) -> "MapResult":
    """A map from a run directory (its ``severity.nc``) or a ``.nc`` file."""
    p = Path(path)
    return read_netcdf(p / "severity.nc" if p.is_dir() else p)


def write_outputs(res: "MapResult", out_dir: str | os.PathLike, plot: bool = True) -> None:
    """``severity.csv``, ``severity.nc`` and (when ``plot``) ``severity.png`` in ``out_dir``."""
    d = Path(out_dir)
    write_csv(res, d / "severity.csv")
    write_netcdf(res, d / "severity.nc")
    if plot:
        from ..mapplot import plot_map

        plot_map(res, d / "severity.png")
