"""Map runner: grid parsing, fast vs plain per grid point, every executor gives the same map.

Runs here are short (a few seconds of simulated time, a handful of realizations): these
tests check bookkeeping, seeding and equality between paths, which do not depend on the
run length; the physics claims live in ``test_maps_faithfulness.py`` at paper length.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drill_twin.config import TABLE3
from drill_twin.errors import ConfigError
from drill_twin.maps import read_map
from drill_twin.maps import MapSpec, compute_point, parse_range, prepare_out_dir, reference_point, run_map


def _spec(**kw) -> MapSpec:
    base = dict(controller="stiff", rpm=(80.0, 120.0), wob_kn=(191.0, 245.0), stochastic=TABLE3,
                stochastic_label="table3", realizations=4, percentile=95.0, duration_s=6.0, window_s=3.0, seed=11)
    base.update(kw)
    return MapSpec(**base)


@pytest.mark.parametrize("text,expected", [("40:200:5", (40.0, 80.0, 120.0, 160.0, 200.0)), ("120", (120.0,)),
                                           ("245:245:1", (245.0,)), ("0:1:3", (0.0, 0.5, 1.0))])
def test_parse_range(text, expected):
    assert parse_range(text, "--rpm", "rpm") == pytest.approx(expected)


@pytest.mark.parametrize("text,word", [("200:40:5", "reversed"), ("40:200:0", "empty"), ("100:100:3", "empty"),
                                       ("a:b:c", "A:B:N"), ("1:2", "A:B:N"), ("1:2:2.5", "A:B:N"),
                                       ("-5:5:3", ">= 0"), ("1:nan:3", "finite")])
def test_parse_range_rejects(text, word):
    with pytest.raises(ConfigError, match=word):
        parse_range(text, "--rpm", "rpm")


@pytest.mark.parametrize("kw,word", [({"realizations": 0}, "realizations"), ({"percentile": 0.0}, "percentile"),
                                     ({"percentile": 100.5}, "percentile"), ({"window_s": 7.0}, "window")])
def test_spec_rejects(kw, word):
    with pytest.raises(ConfigError, match=word):
        _spec(**kw)


def test_fast_path_matches_plain_path_per_grid_point():
    spec = _spec(duration_s=8.0, window_s=4.0, realizations=2)
    for g in range(spec.n_points):
        fast = compute_point(spec, g)
        plain = reference_point(spec, g)
        # the same compiled step, in a batch and alone (simulate): the same bits
        assert fast.det_severity == plain.det_severity, g
        assert list(fast.severities) == list(plain.severities), g
        assert not fast.blowups and not plain.blowups


def _run(tmp: Path, name: str, spec: MapSpec, **kw) -> bytes:
    run_map(spec, tmp / name, progress=False, **kw)
    return (tmp / name / "severity.csv").read_bytes()


@pytest.mark.slow
def test_same_seed_same_map_on_every_executor(tmp_path):
    """Serial, 2 local processes and a real Dask LocalCluster on loopback: byte-equal CSVs."""
    from distributed import LocalCluster

    spec = _spec()
    serial = _run(tmp_path, "serial", spec, workers=1)
    pool = _run(tmp_path, "pool", spec, workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dask = _run(tmp_path, "dask", spec, scheduler=cluster.scheduler_address)
    assert serial == pool == dask
    rows = serial.decode().splitlines()
    assert rows[0].split(",") == ["rpm", "wob_kn", "severity_deterministic", "severity_p95", "severity_mean",
                                  "severity_std", "p_severe", "n_valid", "n_blown_up"]
    assert len(rows) == 1 + spec.n_points
    other_seed = _run(tmp_path, "seed12", _spec(seed=12), workers=1)
    assert other_seed != serial  # the seed reaches the realizations


def test_outputs_are_self_describing(tmp_path):
    spec = _spec()
    res = run_map(spec, tmp_path / "m", progress=False)
    back = read_map(tmp_path / "m")
    assert np.array_equal(back.sev, res.sev, equal_nan=True)
    assert back.spec_settings["seed"] == 11 and back.spec_settings["stochastic"]["nu1"] == TABLE3.nu1
    assert back.spec_settings["twin_config"]["controller"]["strategy"] == "stiff"
    st = res.stats()
    i, j = 1, 1
    v = res.sev[i, j]
    assert st["pct"][i, j] == pytest.approx(np.percentile(v, 95.0))
    assert st["std"][i, j] == pytest.approx(np.std(v, ddof=1))
    assert st["p_severe"][i, j] == np.mean(v > 0.8)
    assert (tmp_path / "m" / "severity.png").stat().st_size > 10_000


def test_resume_refuses_changed_settings_and_new_run_refuses_old_dir(tmp_path):
    spec = _spec(rpm=(120.0,), wob_kn=(245.0,))
    run_map(spec, tmp_path / "m", progress=False)
    with pytest.raises(ConfigError, match="already holds"):
        prepare_out_dir(tmp_path / "m", spec, resume=False)
    with pytest.raises(ConfigError, match="differ"):
        prepare_out_dir(tmp_path / "m", _spec(rpm=(120.0,), wob_kn=(245.0,), seed=3), resume=True)
    assert len(prepare_out_dir(tmp_path / "m", spec, resume=True)) == 1


def test_deterministic_blowup_is_reported_not_averaged(tmp_path):
    """KP = 1e8 N m s/rad makes the Heun step unstable (KP dt / Ir >> 2): every run blows up."""
    cfg = tmp_path / "unstable.yaml"
    cfg.write_text("stiff:\n  kp: 1.0e8\n")
    spec = _spec(rpm=(120.0,), wob_kn=(245.0,), config_path=str(cfg))
    res = run_map(spec, tmp_path / "m", progress=False)
    assert math.isnan(res.det[0, 0]) and np.isnan(res.sev).all()
    assert res.blowups and res.blowups[0][:3] == (120.0, 245.0, -1)
    row = (tmp_path / "m" / "severity.csv").read_text().splitlines()[1].split(",")
    assert row[2] == "nan" and row[-2] == "0" and row[-1] == "4"


@pytest.mark.slow
def test_one_run_per_directory(tmp_path):
    """A second run (e.g. a --resume started while the first still runs) is refused."""
    import subprocess
    import sys

    spec = _spec(rpm=(120.0,), wob_kn=(245.0,))
    prepare_out_dir(tmp_path / "m", spec, resume=False)  # holds the lock, as a running map does
    code = ("import sys; from drill_twin.cli import main; sys.exit(main(['severity-map', '--rpm', '120', "
            f"'--wob-kn', '245', '--duration', '6', '--window', '3', '--out', {str(tmp_path / 'm')!r}, '--resume']))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "another severity-map run" in r.stderr


def test_realization_blowup_reported_by_point_and_realization(tmp_path, monkeypatch, capsys):
    """One realization starts non-finite (injected into the real kernel's start state): the
    CLI names its grid point and realization, the statistics use the other three."""
    import drill_twin.maps.point as point
    from drill_twin.cli import main
    from drill_twin.core.state import StateLayout

    real = point.run_batch

    def poisoned(cfg, duration_s, x0, rngs, **kw):
        x = np.repeat(np.asarray(x0, float)[:, None], len(rngs), axis=1)
        if cfg.wob_kn == 245.0:
            x[StateLayout((x.shape[0] - 3) // 2).bit_w, 2] = np.inf  # bit speed of realization 2
        return real(cfg, duration_s, x, rngs, **kw)

    monkeypatch.setattr(point, "run_batch", poisoned)
    args = ["severity-map", "--rpm", "120", "--wob-kn", "191:245:2", "--stochastic", "table3", "--realizations", "4",
            "--duration", "6", "--window", "3", "--workers", "1", "--no-progress", "--out", str(tmp_path / "m")]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "blow-up (state non-finite or a speed beyond 100x the set speed) at rpm=120, wob_kn=245, realization 2, t=0.01 s" in err
    res = read_map(tmp_path / "m")
    st = res.stats()
    assert st["n_blown_up"].tolist() == [[0.0, 1.0]]
    assert st["mean"][0, 1] == pytest.approx(np.mean(res.sev[0, 1, [0, 1, 3]]))
    assert res.blowups == ((120.0, 245.0, 2, 0.01),)
