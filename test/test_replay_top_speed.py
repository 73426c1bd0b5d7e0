"""Replaying a logged top-drive speed: node 0 as a prescribed motion of the one compiled step."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main
from drill_twin.config import config_dir, load_twin_config
from drill_twin.core.replay import replay_lanes, replay_start_state, replay_top_speed, top_speed_grid
from drill_twin.core.simulate import simulate
from drill_twin.core.step import compile_twin

RIG = config_dir() / "rig_lab.yaml"


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def rig_cfg(**over: object):  # noqa: ANN201
    return load_twin_config(RIG, overrides=dict(over), continuous=True)


def test_node0_passes_through_the_interpolated_speed() -> None:
    """At every chunk boundary node 0 is at the logged speed linearly interpolated there (to rounding),
    whatever the rest of the string does; a coloured, noisy speed sampled off the chunk grid."""
    cfg = rig_cfg()
    rng = np.random.default_rng(1)
    t = np.cumsum(np.full(3000, 1.3e-3))  # a 769 Hz log: not a multiple of dt (0.5 ms)
    w = 3.0 + 0.8 * np.sin(2 * np.pi * 2.1 * t) + np.convolve(rng.standard_normal(t.size), np.ones(20) / 20, "same")
    res = replay_top_speed(cfg, t, w, wob_n=700.0)
    want = np.interp(t[0] + res.t, t, w)
    assert res.t[-1] <= t[-1] - t[0] + 1e-12 and res.t[-1] > t[-1] - t[0] - 2e-3
    np.testing.assert_allclose(res.w_top, want, rtol=0, atol=1e-12 * np.abs(w).max() * res.t.size)
    assert np.ptp(res.w_bit) > 0.5  # the bit end moves on its own


def test_replay_of_a_twin_run_converges_at_second_order() -> None:
    """The twin under its own (continuous) controller, its top speed recorded and replayed: the
    bit speed comes back over 4 s of stick-slip (9 cycles), the error falling about as the record
    period squared (the replay's one approximation is the linear interpolation of the top speed
    over a chunk; measured ratios 3.6 and 3.0 per halving, where first order would give 2: at 1 ms
    the step's own 0.5 ms error, which differs between the two drives, starts to show). Over longer
    runs the stick-slip cycle amplifies any difference (0.27 rad/s after 20 s at 1 ms)."""
    cfg = rig_cfg()
    errs = []
    for period in (4e-3, 2e-3, 1e-3):
        ref = simulate(cfg, 4.0, start="spinup", record_period_s=period)
        rp = replay_top_speed(cfg, ref.t, ref.w_top, w_bit0_rad_s=ref.w_bit[0], tob0_nm=ref.tob[0])
        n = min(rp.t.size, ref.t.size)
        errs.append(float(np.max(np.abs(rp.w_bit[:n] - ref.w_bit[:n]))))
        # the recorded drive torque is the controller's, to the same order
        scale = float(np.max(np.abs(ref.torque_top)))
        assert float(np.sqrt(np.mean((rp.torque_top[1:n - 1] - ref.torque_top[1:n - 1]) ** 2))) < 0.1 * scale
    assert errs[-1] < 0.01 * cfg.omega_set
    assert errs[0] / errs[1] > 2.7 and errs[1] / errs[2] > 2.7, errs


def test_lanes_are_independent() -> None:
    """Several replays as lanes of one call give each lane's replay alone, bit for bit."""
    cfg = rig_cfg()
    cm = compile_twin(cfg, 1e-3)
    t = np.arange(2001) * 1e-3
    profiles = np.column_stack([3.0 + a * np.sin(2 * np.pi * f * t) for a, f in ((0.5, 2.0), (1.0, 1.3), (0.2, 4.0))])
    x0 = np.column_stack([replay_start_state(cm.model, p[0], 0.0, 3.0) for p in profiles.T])
    xa = np.ascontiguousarray(x0.copy())
    rec_all, _ = replay_lanes(cm, xa, profiles, 700.0)
    for j in range(3):
        xj = np.ascontiguousarray(x0[:, j:j + 1].copy())
        rec_j, _ = replay_lanes(cm, xj, profiles[:, j], 700.0)
        assert np.array_equal(rec_j[:, :, 0], rec_all[:, :, j])
        assert np.array_equal(xj[:, 0], xa[:, j])


def test_start_state_carries_the_logged_torque() -> None:
    from drill_twin.core.string import build_model

    model = build_model(load_twin_config().string)  # the 18-node field string
    x = replay_start_state(model, 12.0, 2.0, 15e3)
    n = model.n
    spring = -np.diff(x[:n]) * model.stiffness
    np.testing.assert_allclose(spring, 15e3, rtol=1e-12)
    assert x[n] == 12.0 and x[2 * n - 1] == pytest.approx(2.0, abs=1e-12)
    assert np.all(np.diff(x[n:2 * n]) <= 0)


def test_top_speed_grid_refuses_bad_logs() -> None:
    from drill_twin.errors import ConfigError

    with pytest.raises(ConfigError, match="increase"):
        top_speed_grid(np.array([0.0, 1.0, 1.0, 2.0]), np.ones(4), 1e-3)
    with pytest.raises(ConfigError, match="NaN"):
        top_speed_grid(np.array([0.0, 1.0, 2.0]), np.array([1.0, np.nan, 1.0]), 1e-3)
    with pytest.raises(ConfigError, match="within the log"):
        top_speed_grid(np.array([0.0, 1.0, 2.0]), np.ones(3), 1e-3, duration_s=5.0)



def test_validation_refuses_a_bit_speed_log_with_repeated_stamps() -> None:
    """A bag whose bit-speed stamps collapsed (a recorder that lost its clock) has no sample rate:
    a clear error, not a ZeroDivisionError."""
    from drill_twin.core.replay import validate_replay
    from drill_twin.errors import ConfigError

    t = np.arange(2001) * 1e-3
    t_bit = np.repeat(t[::50], 50)[: t.size]  # every stamp 50 times over
    with pytest.raises(ConfigError, match="time stamps repeat"):
        validate_replay(rig_cfg(), t, np.full(t.size, 3.0), t_bit, np.full(t.size, 3.0), wob_n=700.0, window_s=1.0)


# --------------------------------------------------------------------------- the CLI
@pytest.fixture(scope="module")
def twin_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    """A 20 s stiff-controlled rig twin at 700 N, logged like a DAQ (rpm, clockwise negative, 1 kHz)."""
    from drill_twin.io.bags import write_float_bag

    cfg = rig_cfg()
    ref = simulate(cfg, 20.0, start="spinup", record_period_s=1e-3)
    t_ns = np.round(ref.t * 1e9).astype(np.int64) + 5_000_000_000  # the log does not start at 0
    rpm = 30.0 / math.pi
    out = tmp_path_factory.mktemp("replay") / "twin_log"
    write_float_bag(out, {"top_drive/speed": (t_ns, -ref.w_top * rpm), "dmm/bit_speed": (t_ns, -ref.w_bit * rpm),
                          "dmm/tob": (t_ns, -ref.tob), "dmm/wob": (t_ns, np.full(t_ns.size, 700.0))})
    return out, ref


def test_cli_replay_writes_the_log_long_trajectory(twin_log: tuple[Path, object], tmp_path: Path) -> None:
    bag, ref = twin_log
    csv = tmp_path / "replay.csv"
    rc, text, err = run_cli("simulate", "--config", str(RIG), "--top-speed-from", str(bag), "--top-speed-unit", "rpm",
                            "--csv", str(csv), "--json")
    assert rc == 0, err
    res = json.loads(text)
    assert "clockwise-negative" in err
    assert res["duration_s"] == pytest.approx(20.0, abs=1e-3) and res["wob"] == "logged"
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape[1] == 6 and data[-1, 0] == pytest.approx(20.0, abs=1e-3)
    n = min(data.shape[0], ref.t.size)
    np.testing.assert_allclose(data[:n, 2], ref.w_top[:n], rtol=1e-6, atol=1e-6)  # node 0 = the log (CSV digits)
    early = ref.t[:n] < 5.0  # the bit follows (later the stick-slip cycle amplifies the 1 ms interpolation error)
    assert float(np.max(np.abs(data[:n, 1] - ref.w_bit[:n])[early])) < 0.01 * ref.omega_set
    last = ref.t >= ref.t[-1] - res["window_s"] - 1e-9  # the same window: the replay's statistics are the run's
    assert res["bit_speed_mean_rad_s"] == pytest.approx(float(ref.w_bit[last].mean()), rel=0.02)
    assert res["bit_speed_std_rad_s"] == pytest.approx(float(ref.w_bit[last].std()), rel=0.05)


def test_cli_validate_tells_the_right_string_from_the_wrong_one(twin_log: tuple[Path, object]) -> None:
    bag, _ = twin_log
    common = ("--top-speed-from", str(bag), "--top-speed-unit", "rpm", "--validate", "--json")
    rc, text, err = run_cli("simulate", "--config", str(RIG), *common)
    assert rc == 0, err
    v = json.loads(text)["validation"]
    assert v["verdict"] is True and all(r["ok"] is not False for r in v["rows"].values()), v
    # the same log replayed through the packaged 5.2 km field string
    rc, text, err = run_cli("simulate", *common, "--wob-kn", "0.7")
    assert rc == 0, err
    v = json.loads(text)["validation"]
    assert v["verdict"] is False
    assert "warning: the replayed twin differs from the log" in err


@pytest.mark.parametrize("argv, words", [
    (("--validate",), ("--top-speed-from",)),
    (("--top-speed-from", "no_such_bag"), ("no_such_bag",)),
    (("--top-speed-topic", "nope"), ("nope", "top_drive/speed")),
    (("--duration", "50"), ("--duration",)),
    (("--log-window", "30:40"), ("--log-window",)),
    (("--start", "spinup"), ("--start",)),
    (("--validate", "--bit-speed-topic", "no/bit"), ("no/bit",)),
])
def test_cli_bad_replay_input_is_one_error_line(twin_log: tuple[Path, object], argv: tuple[str, ...],
                                                words: tuple[str, ...]) -> None:
    bag, _ = twin_log
    base = ("simulate", "--config", str(RIG))
    if "--top-speed-from" not in argv and argv != ("--validate",):
        base += ("--top-speed-from", str(bag))
    rc, text, err = run_cli(*base, *argv)
    assert rc == 2, text + err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("note:")]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert all(w in lines[0] for w in words), lines[0]


def test_a_stochastic_replay_is_seeded() -> None:
    """The stochastic twin replayed: the same seed gives the same numbers, another seed others, and the
    coupled process moves (H is not frozen at its burn-in)."""
    from dataclasses import replace

    from drill_twin.config import TABLE3

    cfg = replace(load_twin_config(overrides={"wob_kn": 245.0}, continuous=True), stochastic=TABLE3)
    t = np.arange(1001) * 0.01
    w = 12.57 + 0.5 * np.sin(2 * np.pi * 0.12 * t)
    a, b = (replay_top_speed(cfg, t, w, seed=3) for _ in range(2))
    c = replay_top_speed(cfg, t, w, seed=4)
    assert np.array_equal(a.w_bit, b.w_bit) and np.array_equal(a.H, b.H)
    assert not np.array_equal(a.H, c.H)
    assert np.ptp(a.H) > 0


@pytest.mark.ros
def test_a_recorded_ros_run_replays_through_the_twin(tmp_path: Path, ros_env: dict[str, str]) -> None:
    """plant_node + controller_node over DDS (lock-step, the sampled 100 Hz stiff PI, 245 kN: stick-slip),
    recorded by the real recorder_node; the bag's top_drive/speed replayed through the same twin (no
    controller) gives back the recorded bit speed's statistics: every validation row within tolerance."""
    from drill_twin.cli.up import closed_loop

    d = tmp_path / "run"
    res = closed_loop("stiff", "lockstep", 40.0, None, {"wob_kn": 245.0}, str(d),
                      record_topics=["top_drive/speed", "dmm/bit_speed", "dmm/tob", "dmm/wob"], env=ros_env)
    assert res.exit_code == 0, res
    rc, text, err = run_cli("simulate", "--top-speed-from", str(d), "--wob-kn", "245", "--window", "20",
                            "--validate", "--json")
    assert rc == 0, err
    out = json.loads(text)
    assert out["duration_s"] > 39.0
    v = out["validation"]
    assert v["verdict"] is True, v
    assert v["rows"]["period_s"]["ok"] is True and out["severity"] > 0.8
