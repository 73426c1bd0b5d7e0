"""Severity-map files: ``severity.csv`` (one row per grid point) and ``severity.nc``.

The NetCDF file (NetCDF-3 64-bit offset, written by xarray with its scipy engine: no HDF5 library needed) is self-describing: dims
``rpm``, ``wob_kn``, ``realization``; variables ``severity_deterministic``,
``severity_stochastic`` (every realization), the percentile/mean/std maps, blow-up
counts and a ``done`` mask; the run's full settings (grid, controller, stochastic
parameters, seeds, every twin parameter) as JSON in the ``settings`` attribute.
No ROS import, and no import of :mod:`drill_twin.maps`: the writers take any object with
a map's fields (:class:`MapLike`, e.g. :class:`drill_twin.maps.MapResult`) and
:func:`read_arrays` returns those fields (``drill_twin.maps.read_map`` builds the result).
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..core.normals import STREAM_DESCRIPTION
from ..core.severity import SEVERE
from ..errors import ConfigError

__all__ = ["MapLike", "write_csv", "write_netcdf", "read_arrays", "csv_columns"]


class MapLike(Protocol):
    """What the writers need of a map (:class:`drill_twin.maps.MapResult` is one)."""

    spec_settings: dict[str, Any]
    rpm: NDArray[np.float64]
    wob_kn: NDArray[np.float64]
    det: NDArray[np.float64]
    sev: NDArray[np.float64] | None
    percentile: float
    done: NDArray[np.bool_]
    blowups: tuple[tuple[float, float, int, float], ...]

    @property
    def stochastic(self) -> bool: ...

    def stats(self) -> dict[str, NDArray[np.float64]]: ...


def _pct_name(q: float) -> str:
    return f"severity_p{q:g}".replace(".", "_")


def csv_columns(res: MapLike) -> list[str]:
    cols = ["rpm", "wob_kn", "severity_deterministic"]
    if res.stochastic:
        cols += [_pct_name(res.percentile), "severity_mean", "severity_std", "p_severe", "n_valid", "n_blown_up"]
    return cols


def _fmt(v: float) -> str:
    return "nan" if not math.isfinite(v) else repr(float(v))


def write_csv(res: MapLike, path: str | os.PathLike) -> None:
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


def write_netcdf(res: MapLike, path: str | os.PathLike) -> None:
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
                            {"units": "1", "threshold": SEVERE,
                             "long_name": f"fraction of valid realizations with severity > {SEVERE:g}"})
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
        "conventions": "severity_stochastic[rpm, wob_kn, r] uses the normals of stream (seed, g, r): "
                       + STREAM_DESCRIPTION + "; "
                       "g = i_rpm * n_wob + i_wob",
    })
    tmp = Path(str(path) + ".tmp")
    ds.to_netcdf(tmp, engine="scipy")
    os.replace(tmp, path)


def read_arrays(path: str | os.PathLike) -> dict[str, Any]:
    """The fields of the map in a ``severity.nc`` (keyword arguments of ``MapResult``).

    A file that is missing, not NetCDF, cut short or lacking a variable is a
    :class:`ConfigError` saying so.
    """
    import xarray as xr

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"no severity map file at {p}")
    try:
        with xr.open_dataset(p, engine="scipy") as ds:
            ds = ds.load()
    except Exception as err:  # noqa: BLE001 - scipy/xarray raise many types on a corrupt file
        raise ConfigError(f"{p} is not a readable severity map ({type(err).__name__}: "
                          f"{str(err).splitlines()[0] if str(err) else 'corrupt'})") from err
    missing = [v for v in ("severity_deterministic", "done", "blowups", "rpm", "wob_kn") if v not in ds.variables]
    if missing:
        raise ConfigError(f"{p} is not a drill_twin severity map (no {', '.join(missing)})")
    try:
        sev = ds["severity_stochastic"].values if "severity_stochastic" in ds else None
        blow = tuple((float(a), float(b), int(c), float(d)) for a, b, c, d in ds["blowups"].values)
        settings = json.loads(ds.attrs.get("settings", "{}"))
        fields = dict(spec_settings=settings if isinstance(settings, dict) else {}, rpm=ds["rpm"].values,
                      wob_kn=ds["wob_kn"].values, det=ds["severity_deterministic"].values, sev=sev,
                      percentile=float(ds.attrs.get("percentile", 95.0)), done=ds["done"].values.astype(bool),
                      blowups=blow)
    except (ValueError, TypeError, KeyError) as err:
        raise ConfigError(f"{p} is a damaged severity map: {err}") from err
    shape = (fields["rpm"].size, fields["wob_kn"].size)
    if fields["det"].shape != shape or fields["done"].shape != shape or (sev is not None and sev.shape[:2] != shape):
        raise ConfigError(f"{p} is a damaged severity map: array shapes disagree with the grid {shape}")
    return fields
