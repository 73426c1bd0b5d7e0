"""Severity maps over (top speed, WOB): deterministic and stochastic Monte Carlo.

One grid point = one deterministic spin-up run (its severity is the deterministic map,
its end state is where the stochastic realizations start, as in the paper) plus, when
stochastic, ``realizations`` runs of the batch kernel (:mod:`drill_twin.core.batch`).

Reproducibility: realization ``r`` at grid point ``g`` (``g = i_rpm * n_wob + i_wob``)
draws from ``numpy.random.default_rng([seed, g, r])`` -- independent of how the grid is
scheduled (one process, ``--workers N``, a Dask cluster, an interrupted and resumed run),
so the same seed gives the same map on every path.

Execution: in-process (``workers=1``), a pool of local processes, or a Dask distributed
cluster (``scheduler`` = an address such as ``tcp://10.0.0.5:8786``, or ``local`` for a
:class:`distributed.LocalCluster` on 127.0.0.1). Finished points are appended to
``DIR/points.jsonl`` as they arrive, so an interrupted run keeps them and ``resume=True``
continues where it stopped.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, TextIO

import numpy as np
from numpy.typing import NDArray

from .config import StochasticParams, TwinConfig, load_stochastic, load_twin_config
from .core.batch import deterministic_run, realization_rng, run_batch
from .core.plant import make_plant
from .core.severity import SEVERE
from .errors import ConfigError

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
    "Progress",
    "POINTS_FILE",
    "SETTINGS_FILE",
    "FIELD_POINTS",
]

POINTS_FILE = "points.jsonl"
SETTINGS_FILE = "settings.json"
FIELD_POINTS = ((120.0, 245.0), (120.0, 191.0))  # (rpm, WOB kN) of the paper's field logs


# --------------------------------------------------------------------------- grid spec
def parse_range(spec: str, name: str, unit: str) -> tuple[float, ...]:
    """``A:B:N`` -> N points from A to B inclusive (``A`` alone = one point)."""
    s = str(spec).strip()
    parts = s.split(":")
    try:
        if len(parts) == 1:
            vals = (float(parts[0]),)
            a = b = vals[0]
            n = 1
        elif len(parts) == 3:
            a, b = float(parts[0]), float(parts[1])
            if float(parts[2]) != int(float(parts[2])):
                raise ValueError
            n = int(float(parts[2]))
        else:
            raise ValueError
    except ValueError:
        raise ConfigError(f"{name} range '{s}' must be A:B:N (N points from A to B [{unit}]) or one number") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ConfigError(f"{name} range '{s}': bounds must be finite [{unit}]")
    if n < 1:
        raise ConfigError(f"{name} range '{s}' is empty: N must be >= 1")
    if b < a:
        raise ConfigError(f"{name} range '{s}' is reversed: B ({b:g}) < A ({a:g}) [{unit}]")
    if n > 1 and b == a:
        raise ConfigError(f"{name} range '{s}' is empty: A = B with N = {n} points")
    if n == 1 and b != a:
        raise ConfigError(f"{name} range '{s}': N = 1 needs A = B (or give one number)")
    if a < 0:
        raise ConfigError(f"{name} range '{s}': values must be >= 0 [{unit}]")
    return tuple(float(v) for v in np.linspace(a, b, n))


# --------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class MapSpec:
    """Everything that defines a map (hashable; the fingerprint guards ``--resume``).

    ``stochastic=None`` is a deterministic map. ``control_rate_hz=None`` is the paper's
    continuous-time controller. ``start``: ``spinup`` (from rest, the paper's stick-slip)
    or ``equilibrium`` for the deterministic run.
    """

    controller: str
    rpm: tuple[float, ...]
    wob_kn: tuple[float, ...]
    stochastic: StochasticParams | None = None
    stochastic_label: str = ""
    realizations: int = 400
    percentile: float = 95.0
    duration_s: float = 150.0
    window_s: float = 60.0
    seed: int = 0
    config_path: str | None = None
    control_rate_hz: float | None = None
    start: str = "spinup"
    record_period_s: float = 0.01

    def __post_init__(self) -> None:
        if not self.rpm or not self.wob_kn:
            raise ConfigError("the grid is empty")
        if self.stochastic is not None:
            if not isinstance(self.realizations, int) or self.realizations < 1:
                raise ConfigError(f"realizations must be an integer >= 1, got {self.realizations!r}")
            if not (0.0 < self.percentile <= 100.0):
                raise ConfigError(f"percentile must be in (0, 100], got {self.percentile:g}")
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise ConfigError(f"duration must be > 0 [s], got {self.duration_s:g}")
        if not (0 < self.window_s <= self.duration_s):
            raise ConfigError(f"window must be in (0, duration = {self.duration_s:g}] [s], got {self.window_s:g}")
        if self.start not in ("spinup", "equilibrium"):
            raise ConfigError(f"start must be 'spinup' or 'equilibrium', got {self.start!r}")
        if self.control_rate_hz is not None and not (self.control_rate_hz > 0):
            raise ConfigError(f"control rate must be > 0 [Hz], got {self.control_rate_hz!r}")
        if not (0 <= self.seed < 2**63):
            raise ConfigError(f"seed must be a non-negative integer, got {self.seed!r}")

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.rpm), len(self.wob_kn)

    @property
    def n_points(self) -> int:
        return len(self.rpm) * len(self.wob_kn)

    def indices(self, g: int) -> tuple[int, int]:
        return divmod(int(g), len(self.wob_kn))

    def base_config(self) -> TwinConfig:
        """The deterministic twin config (validated; raises ConfigError on bad input)."""
        return _base_config(self.config_path, self.controller, self.control_rate_hz)

    def point_config(self, g: int, base: TwinConfig | None = None) -> TwinConfig:
        """Deterministic config of grid point ``g`` (from ``base`` if given, else loaded)."""
        i, j = self.indices(g)
        return replace(base or self.base_config(), set_speed_rpm=self.rpm[i], wob_kn=self.wob_kn[j])

    def settings(self) -> dict[str, Any]:
        """JSON-able settings, including every parameter of the base config."""
        d = asdict(self)
        d["rpm"] = list(self.rpm)
        d["wob_kn"] = list(self.wob_kn)
        d["stochastic"] = None if self.stochastic is None else asdict(self.stochastic)
        base = self.base_config()
        d["twin_config"] = json.loads(json.dumps(asdict(base), default=str))
        d["grid_index"] = "g = i_rpm * n_wob + i_wob"
        d["random_stream"] = "numpy.random.default_rng([seed, g, r]) per realization r"
        return d

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.settings(), sort_keys=True).encode()).hexdigest()[:16]


@lru_cache(maxsize=8)
def _base_config(config_path: str | None, controller: str, control_rate_hz: float | None) -> TwinConfig:
    over: dict[str, Any] = {"strategy": controller}
    if control_rate_hz is not None:
        over["control_rate_hz"] = float(control_rate_hz)
    cfg = load_twin_config(config_path, over, continuous=control_rate_hz is None)
    return replace(cfg, stochastic=None)


def stochastic_from_arg(arg: str, config_path: str | None) -> StochasticParams:
    """``table3``, ``table4``, ``config`` (the nu1/nu2/a0m of --config) or a YAML file."""
    if arg == "config":
        from .config import load_params, config_dir

        p = load_params(config_path or config_dir() / "twin.yaml")
        try:
            return StochasticParams(float(p.get("nu1", 0.3220)), float(p.get("nu2", 0.0368)), float(p.get("a0m", 0.2150)))
        except (TypeError, ValueError) as err:
            raise ConfigError(f"stochastic parameters in {config_path}: {err}") from err
    return load_stochastic(arg)


# --------------------------------------------------------------------------- one point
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
    plant = make_plant(cfg)
    if spec.start == "equilibrium":
        return plant.equilibrium_state(cfg.omega_set, cfg.wob_n, cfg.controller.ki)
    return plant.rest_state()


def compute_point(spec: MapSpec, g: int, base: TwinConfig | None = None) -> PointResult:
    """Run grid point ``g`` with the batch kernel (what every executor calls).

    ``base`` is the loaded base config; executors ship it with the task so that workers
    (possibly on other machines) never need the config files.
    """
    t0 = time.perf_counter()
    cfg = spec.point_config(g, base)
    det = deterministic_run(cfg, spec.duration_s, window_s=spec.window_s, record_period_s=spec.record_period_s,
                            x0=_det_start(spec, cfg))
    blowups: list[tuple[int, float]] = []
    det_sev = float(det.severity[0])
    sevs: tuple[float, ...] = ()
    if det.blowup_index[0] >= 0:
        blowups.append((-1, float(det.blowup_index[0] * det.period_s)))
        sevs = (float("nan"),) * (spec.realizations if spec.stochastic is not None else 0)
    elif spec.stochastic is not None:
        rngs = [realization_rng(spec.seed, g, r) for r in range(spec.realizations)]
        res = run_batch(replace(cfg, stochastic=spec.stochastic), spec.duration_s, det.x_final[:, 0], rngs,
                        window_s=spec.window_s, record_period_s=spec.record_period_s, time_chunk_s=5.0)
        sevs = tuple(float(v) for v in res.severity)
        blowups += [(int(r), float(res.blowup_index[r] * res.period_s)) for r in res.blown_up]
    i, j = spec.indices(g)
    return PointResult(g=int(g), rpm=spec.rpm[i], wob_kn=spec.wob_kn[j], det_severity=det_sev, severities=sevs,
                       blowups=tuple(blowups), wall_s=time.perf_counter() - t0)


def reference_point(spec: MapSpec, g: int, realizations: Iterable[int] | None = None) -> PointResult:
    """The same grid point by the plain single-trajectory path (:func:`simulate`), for checks.

    ``realizations`` picks which realizations to run (default all); the others are NaN.
    """
    from .core.simulate import simulate
    from .errors import BlowUpError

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


# --------------------------------------------------------------------------- the whole map
@dataclass(frozen=True)
class MapResult:
    """A (possibly partial) map: arrays indexed [i_rpm, i_wob(, r)]; NaN where missing."""

    spec_settings: dict[str, Any]
    rpm: NDArray[np.float64]
    wob_kn: NDArray[np.float64]
    det: NDArray[np.float64]
    sev: NDArray[np.float64] | None  # (n_rpm, n_wob, R) or None (deterministic map)
    percentile: float
    done: NDArray[np.bool_]
    blowups: tuple[tuple[float, float, int, float], ...] = field(default=())  # (rpm, wob, r, t)

    @property
    def stochastic(self) -> bool:
        return self.sev is not None

    def stats(self) -> dict[str, NDArray[np.float64]]:
        """Percentile, mean, std (ddof=1), ``p_severe`` (fraction with SSS > 0.8) and counts
        over the valid realizations."""
        if self.sev is None:
            return {}
        shp = self.det.shape
        out = {k: np.full(shp, np.nan) for k in ("pct", "mean", "std", "p_severe")}
        out["n_valid"] = np.zeros(shp)
        out["n_blown_up"] = np.zeros(shp)
        for i in range(shp[0]):
            for j in range(shp[1]):
                if not self.done[i, j]:
                    continue
                s = self.sev[i, j]
                v = s[np.isfinite(s)]
                out["n_valid"][i, j] = v.size
                out["n_blown_up"][i, j] = s.size - v.size
                if v.size:
                    out["pct"][i, j] = np.percentile(v, self.percentile)
                    out["mean"][i, j] = v.mean()
                    out["std"][i, j] = v.std(ddof=1) if v.size > 1 else 0.0
                    out["p_severe"][i, j] = np.count_nonzero(v > SEVERE) / v.size
        return out

    def map_value(self) -> NDArray[np.float64]:
        """The map a plot shows: the stochastic percentile if stochastic, else deterministic."""
        return self.stats()["pct"] if self.stochastic else self.det


def assemble(spec: MapSpec, points: Iterable[PointResult]) -> MapResult:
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


# --------------------------------------------------------------------------- output dir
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
    _lock(d)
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
    if old.get("fingerprint") != fp:
        changed = [k for k, v in spec.settings().items() if old.get("settings", {}).get(k) != json.loads(json.dumps(v))]
        raise ConfigError(f"cannot resume {d}: its settings differ ({', '.join(changed) or 'fingerprint'}); "
                          "use the same options or another --out")
    done: dict[int, PointResult] = {}
    if points_path.exists():
        for line in points_path.read_text().splitlines():
            try:
                p = PointResult.from_json(line)
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by the interruption
            if 0 <= p.g < spec.n_points:
                done[p.g] = p
    return done


_LOCKS: dict[str, Any] = {}


def _lock(d: Path) -> None:
    """Hold an exclusive lock on ``d/.lock`` until :func:`_unlock`: one run per directory."""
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


def _unlock(d: Path) -> None:
    fh = _LOCKS.pop(str(d.resolve()), None)
    if fh is not None:
        fh.close()


class _PointLog:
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


# --------------------------------------------------------------------------- progress
class Progress:
    """A bar with ETA on a terminal; plain periodic lines otherwise."""

    def __init__(self, total: int, already: int, stream: TextIO | None = None, every_s: float = 10.0) -> None:
        self.total, self.count, self.start_count = total, already, already
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self.last = -math.inf
        self.every_s = every_s

    def _eta(self) -> str:
        new = self.count - self.start_count
        if new <= 0:
            return "?"
        rate = (time.monotonic() - self.t0) / new
        return _fmt_s(rate * (self.total - self.count))

    def update(self, n: int = 1) -> None:
        self.count += n
        now = time.monotonic()
        if self.tty:
            w = 30
            k = int(w * self.count / max(1, self.total))
            self.stream.write(f"\r[{'#' * k}{'.' * (w - k)}] {self.count}/{self.total} points, "
                              f"elapsed {_fmt_s(now - self.t0)}, ETA {self._eta()}   ")
            if self.count >= self.total:
                self.stream.write("\n")
            self.stream.flush()
        elif now - self.last >= self.every_s or self.count >= self.total:
            self.last = now
            self.stream.write(f"severity-map: {self.count}/{self.total} points, elapsed {_fmt_s(now - self.t0)}, "
                              f"ETA {self._eta()}\n")
            self.stream.flush()


def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


# --------------------------------------------------------------------------- executors
def _serial(spec: MapSpec, todo: list[int]) -> Iterator[PointResult]:
    base = spec.base_config()
    for g in todo:
        yield compute_point(spec, g, base)


def _init_worker() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and terminates us


def _pool(spec: MapSpec, todo: list[int], workers: int) -> Iterator[PointResult]:
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    pool = ctx.Pool(workers, initializer=_init_worker)
    try:
        base = spec.base_config()
        results = [pool.apply_async(compute_point, (spec, g, base)) for g in todo]
        pending = list(results)
        while pending:
            for r in list(pending):
                if r.ready():
                    pending.remove(r)
                    yield r.get()
            if pending:
                pending[0].wait(0.05)
        pool.close()
        pool.join()
    finally:
        pool.terminate()
        pool.join()


def _dask(spec: MapSpec, todo: list[int], scheduler: str, workers: int) -> Iterator[PointResult]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as err:  # pragma: no cover - pinned dependency
        raise ConfigError("--scheduler needs the 'distributed' package") from err
    cluster = None
    try:
        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from err
    try:
        n = len(todo)
        futures = client.map(compute_point, [spec] * n, todo, [spec.base_config()] * n, pure=False)
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.cancel(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_map(spec: MapSpec, out_dir: str | os.PathLike, *, workers: int = 1, scheduler: str | None = None,
            resume: bool = False, progress: bool = True, stream: TextIO | None = None,
            on_point: Callable[[PointResult], None] | None = None,
            finished: dict[int, PointResult] | None = None) -> MapResult:
    """Compute every grid point not yet in ``out_dir`` and write the outputs.

    ``finished``: the result of :func:`prepare_out_dir` if already called (the CLI checks
    the directory before any work). Raises KeyboardInterrupt after saving what finished.
    """
    from .io.maparray import write_outputs

    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    out = Path(out_dir)
    done = prepare_out_dir(out, spec, resume) if finished is None else finished
    todo = [g for g in range(spec.n_points) if g not in done]
    prog = Progress(spec.n_points, len(done), stream) if progress else None
    log = _PointLog(out / POINTS_FILE)
    try:
        if not todo:
            it: Iterator[PointResult] = iter(())
        elif scheduler is not None:
            it = _dask(spec, todo, scheduler, workers)
        elif workers > 1 and len(todo) > 1:
            it = _pool(spec, todo, min(workers, len(todo)))
        else:
            it = _serial(spec, todo)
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
        write_outputs(assemble(spec, done.values()), out, plot=False)
        _unlock(out)
        raise
    except BaseException:
        log.close()
        _unlock(out)
        raise
    log.close()
    try:
        result = assemble(spec, done.values())
        write_outputs(result, out)
    finally:
        _unlock(out)
    return result
