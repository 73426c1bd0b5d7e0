"""A map's output directory: settings, the durable point log, the lock, the result files.

``DIR/settings.json`` (fingerprint + settings, guards ``--resume``), ``DIR/points.jsonl``
(one line per finished point, fsynced), ``DIR/.lock`` (one run per directory), and the
outputs ``severity.csv``, ``severity.nc`` (:mod:`drill_twin.io.maparray`) and
``severity.png`` is drawn beside it by :func:`drill_twin.maps.run_map` (:mod:`drill_twin.maps.plot`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..io.maparray import read_arrays, write_csv, write_netcdf
from .point import PointResult
from .result import MapResult
from .spec import MapSpec

__all__ = ["POINTS_FILE", "SETTINGS_FILE", "prepare_out_dir", "PointLog", "write_outputs", "read_map",
           "lock_dir", "unlock_dir"]

POINTS_FILE = "points.jsonl"
SETTINGS_FILE = "settings.json"


def prepare_out_dir(out: str | os.PathLike, spec: MapSpec, resume: bool) -> dict[int, PointResult]:
    """Check ``out`` is writable and consistent; return the points already finished.

    A new run refuses a directory that already holds one (use ``--resume`` or another
    ``--out``); ``--resume`` refuses one whose settings differ.
    """
    d = Path(out)
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = d / ".write_probe"
        probe.write_text("ok")
        probe.unlink()
    except OSError as err:
        raise ConfigError(f"output directory {d} is not writable: {err.strerror or err}") from err
    lock_dir(d)
    settings_path = d / SETTINGS_FILE
    points_path = d / POINTS_FILE
    fp = spec.fingerprint()
    if not resume:
        # a directory whose run finished no point yet (e.g. the scheduler was unreachable) is reused
        if points_path.exists() and points_path.stat().st_size > 0:
            raise ConfigError(f"{d} already holds a severity map: continue it with --resume or choose another --out")
        settings_path.write_text(json.dumps({"fingerprint": fp, "settings": spec.settings()}, indent=1))
        return {}
    if not settings_path.exists():
        raise ConfigError(f"nothing to resume in {d} (no {SETTINGS_FILE}); run without --resume")
    try:
        old = json.loads(settings_path.read_text())
    except (OSError, ValueError) as err:
        raise ConfigError(f"{settings_path} is unreadable: {err}") from err
    if not isinstance(old, dict) or old.get("fingerprint") != fp:
        prev = old.get("settings", {}) if isinstance(old, dict) else {}
        changed = [k for k, v in spec.settings().items() if prev.get(k) != json.loads(json.dumps(v))]
        raise ConfigError(f"cannot resume {d}: its settings differ ({', '.join(changed) or 'fingerprint'}); "
                          "use the same options or another --out")
    done: dict[int, PointResult] = {}
    if points_path.exists():
        for line in points_path.read_text(errors="replace").splitlines():
            try:
                p = PointResult.from_json(line)
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by the interruption
            if 0 <= p.g < spec.n_points:
                done[p.g] = p
    return done


_LOCKS: dict[str, Any] = {}


def lock_dir(d: Path) -> None:
    """Hold an exclusive lock on ``d/.lock`` until :func:`unlock_dir`: one run per directory."""
    import fcntl

    key = str(d.resolve())
    if key in _LOCKS:
        return
    fh = (d / ".lock").open("w")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise ConfigError(f"another severity-map run is using {d}; wait for it or choose another --out") from None
    _LOCKS[key] = fh


def unlock_dir(d: Path) -> None:
    fh = _LOCKS.pop(str(d.resolve()), None)
    if fh is not None:
        fh.close()


class PointLog:
    """Appends finished points to ``points.jsonl`` durably (a line per point)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        # a line cut short by a kill would glue onto the next one: start on a fresh line
        if path.exists() and path.stat().st_size and not path.read_bytes().endswith(b"\n"):
            with path.open("a") as fh:
                fh.write("\n")
        self.fh = path.open("a")

    def write(self, p: PointResult) -> None:
        self.fh.write(p.to_json() + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()


def write_outputs(res: MapResult, out_dir: str | os.PathLike) -> None:
    """``severity.csv`` and ``severity.nc`` in ``out_dir`` (the figure: :func:`drill_twin.maps.plot.plot_map`)."""
    d = Path(out_dir)
    write_csv(res, d / "severity.csv")
    write_netcdf(res, d / "severity.nc")


def read_map(path: str | os.PathLike) -> MapResult:
    """A map from a run directory (its ``severity.nc``) or a ``.nc`` file."""
    p = Path(path)
    return MapResult(**read_arrays(p / "severity.nc" if p.is_dir() else p))
