#!/usr/bin/env python3
"""Make ``bags/rig_lab_log.csv``: a synthetic laboratory test-rig log, written WITHOUT the twin.

A separately written simulator of a torsional lab rig (``python bags/make_rig_log.py``):
a speed-controlled motor with a flywheel (1.2 kg m^2), a thin steel shaft (8 mm, 1.5 m,
22.9 N m/rad, with its own viscous damping) and a lower disk (0.12 kg m^2) rubbing on a
brake pad pressed with a weight on bit. Nothing here comes from drill_twin: the friction
is an exponential Stribeck law with *true* sticking (a Karnopp stick/slip switch, not the
twin's tanh regularisation), integrated by semi-implicit Euler at 10 kHz (the twin uses
stochastic Heun), and the friction level is modulated by coloured noise (a resonant
second-order filter of white noise at 3 Hz: not an Ornstein-Uhlenbeck process). What a
real DAQ adds is added too: the speed sensor is low-pass filtered (2nd-order Butterworth,
25 Hz) and noisy (so the stuck disk reads slightly negative speeds now and then), the
torque sensor low-passed at 20 Hz, the WOB load cell noisy and drifting; the rig turns
clockwise and the DAQ counts clockwise negative (speed and torque both negative), in rpm,
N m and N, stamped in milliseconds, at 1 kHz, with DAQ-style headers.

The run (40 s): the motor ramps to 30 rpm over 3 s at WOB 300 N, where rotation is
steady (the friction's velocity weakening is weaker than the damping); at 15-16 s the WOB
is raised to 700 N, the steady rotation loses stability and stick-slip sets in (the disk
is stuck ~14 % of the time). Calibrate with ``--steady-window 4:15 --stick-slip-window
20:40``; see docs/calibration.md.

Ground truth (``TRUTH``): the Stribeck coefficients mu_s, mu_c, v_s and viscous c_v of the
pad, with Tb = WOB R [mu_c + (mu_s - mu_c) exp(-|w|/v_s) + c_v |w|] sgn(w) while slipping.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np
from scipy.signal import butter, lfilter

HERE = Path(__file__).resolve().parent
OUT = HERE / "rig_lab_log.csv"
SEED = 2026
DURATION_S = 40.0
HEADER = ("Time [ms]", "Bit Speed [rpm]", "Torque on Bit [N m]", "WOB [N]")

#: The rig (SI). Shaft: G J / L with G = 85.3 GPa, J = pi/32 d^4, d = 8 mm, L = 1.5 m.
RIG = {
    "j_motor_kg_m2": 1.2,
    "j_disk_kg_m2": 0.12,
    "k_shaft_nm_rad": 85.3e9 * math.pi / 32 * 0.008**4 / 1.5,
    "c_shaft_nms_rad": 0.15,
    "r_bit_m": 0.025,
    "kp": 30.0,
    "ki": 60.0,
    "rpm": 30.0,
}
#: The pad's friction (exponential Stribeck with a viscous term).
TRUTH = {"mu_s": 0.30, "mu_c": 0.12, "v_s_rad_s": 2.0, "viscous_s_rad": 0.002}
#: Coloured friction noise: resonant 2nd-order filter, 3 Hz, damping ratio 0.15, 4 % std.
NOISE = {"f_hz": 3.0, "zeta": 0.15, "std": 0.04}
WOB_STEPS = ((0.0, 300.0), (15.0, 300.0), (16.0, 700.0))


def wob_schedule(t: np.ndarray) -> np.ndarray:
    ts, ws = zip(*WOB_STEPS)
    return np.interp(t, ts, ws)


def coloured_noise(n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """x'' + 2 zeta w0 x' + w0^2 x = white, sampled every dt, scaled to NOISE['std']."""
    w0 = 2 * math.pi * NOISE["f_hz"]
    z = NOISE["zeta"]
    x = np.zeros(n)
    v = 0.0
    xi = rng.standard_normal(n) / math.sqrt(dt)
    xc = 0.0
    for i in range(n):
        a = xi[i] - 2 * z * w0 * v - w0 * w0 * xc
        v += dt * a
        xc += dt * v
        x[i] = xc
    burn = int(5.0 / (z * w0 * dt)) if n > 10 else 0
    x -= x[burn:].mean() if burn < n else x.mean()
    s = x[burn:].std() if burn < n else x.std()
    return x * (NOISE["std"] / s)


def simulate_rig(seed: int = SEED, duration_s: float = DURATION_S, dt: float = 1e-4, log_every: int = 10
                 ) -> dict[str, np.ndarray]:
    """True rig signals at the log rate (dt * log_every): t, disk speed, bit torque, WOB."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / dt))
    jm, jd, k, c = RIG["j_motor_kg_m2"], RIG["j_disk_kg_m2"], RIG["k_shaft_nm_rad"], RIG["c_shaft_nms_rad"]
    R, kp, ki = RIG["r_bit_m"], RIG["kp"], RIG["ki"]
    omega = RIG["rpm"] * math.pi / 30
    mu_s, mu_c, vs, cv = TRUTH["mu_s"], TRUTH["mu_c"], TRUTH["v_s_rad_s"], TRUTH["viscous_s_rad"]
    nz = coloured_noise(n, dt, rng)
    tt = np.arange(n) * dt
    wob = wob_schedule(tt)
    th_m = th_d = w_m = w_d = integ = 0.0
    nl = n // log_every
    out_w = np.empty(nl)
    out_tb = np.empty(nl)
    out_wob = np.empty(nl)
    out_wm = np.empty(nl)
    out_tm = np.empty(nl)
    w_tol = 1e-4
    for i in range(n):
        t = tt[i]
        ref = omega * min(1.0, t / 3.0)
        err = ref - w_m
        integ += err * dt
        tm = kp * err + ki * integ
        ts = k * (th_m - th_d) + c * (w_m - w_d)  # shaft torque on the disk
        scale = wob[i] * R * (1.0 + nz[i])
        if abs(w_d) < w_tol and abs(ts) <= scale * mu_s:
            tb = ts  # stuck: the pad holds whatever the shaft applies
            w_d = 0.0
            acc_d = 0.0
        else:
            s = math.copysign(1.0, w_d if abs(w_d) >= w_tol else ts)
            tb = s * scale * (mu_c + (mu_s - mu_c) * math.exp(-abs(w_d) / vs) + cv * abs(w_d))
            acc_d = (ts - tb) / jd
        acc_m = (tm - ts) / jm
        w_m += dt * acc_m
        w_new = w_d + dt * acc_d
        if w_d != 0.0 and w_new * w_d < 0:  # crossing zero while slipping: stop, the switch decides next
            w_new = 0.0
        w_d = w_new
        th_m += dt * w_m
        th_d += dt * w_d
        if i % log_every == 0:
            j = i // log_every
            out_w[j], out_tb[j], out_wob[j] = w_d, tb, wob[i]
            out_wm[j], out_tm[j] = w_m, tm
    t_log = np.arange(nl) * dt * log_every
    return {"t_s": t_log, "w_rad_s": out_w, "tob_nm": out_tb, "wob_n": out_wob, "w_motor_rad_s": out_wm,
            "t_motor_nm": out_tm, "rng": rng}  # type: ignore[dict-item]


def daq(true: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]:
    """What the DAQ logs: filtered, noisy, clockwise-negative, in rpm / N m / N / ms."""
    fs = 1.0 / float(true["t_s"][1] - true["t_s"][0])
    n = true["t_s"].size
    b2, a2 = butter(2, 25.0, fs=fs)
    b1, a1 = butter(1, 20.0, fs=fs)
    w = lfilter(b2, a2, true["w_rad_s"]) + 0.02 * rng.standard_normal(n)
    tb = lfilter(b1, a1, true["tob_nm"]) + 0.02 * rng.standard_normal(n)
    wob = lfilter(b1, a1, true["wob_n"] + 8.0 * np.sin(2 * np.pi * true["t_s"] / 13.0)) + 3.0 * rng.standard_normal(n)
    return {
        "Time [ms]": np.round(true["t_s"] * 1e3).astype(np.int64),
        "Bit Speed [rpm]": np.round(-w * 30 / math.pi, 3),
        "Torque on Bit [N m]": np.round(-tb, 4),
        "WOB [N]": np.round(wob, 1),
    }


#: The surface channels (issue 17): the drive's encoder speed and its torque (from the motor current).
SURFACE_HEADER = ("Top Speed [rpm]", "Top Torque [N m]")


def daq_surface(true: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The drive's own signals, as its DAQ logs them: encoder speed low-passed by a 1st-order 40 Hz
    filter, torque (from the motor current) by a 2nd-order 60 Hz Butterworth, both noisy, and a 0.5 %
    gain error on the speed against the bit's sensor; clockwise negative, rpm and N m. Drawn after
    :func:`daq` from the same generator, so the downhole columns stay those of :func:`daq`."""
    fs = 1.0 / float(true["t_s"][1] - true["t_s"][0])
    n = true["t_s"].size
    b1, a1 = butter(1, 40.0, fs=fs)
    b2, a2 = butter(2, 60.0, fs=fs)
    w = 1.005 * lfilter(b1, a1, true["w_motor_rad_s"]) + 0.01 * rng.standard_normal(n)
    tm = lfilter(b2, a2, true["t_motor_nm"]) + 0.03 * rng.standard_normal(n)
    return {"Top Speed [rpm]": np.round(-w * 30 / math.pi, 3), "Top Torque [N m]": np.round(-tm, 4)}


def make_surface_log(seed: int = SEED, duration_s: float = DURATION_S) -> dict[str, np.ndarray]:
    """:func:`make_rig_log`'s columns plus the drive's speed and torque (:data:`SURFACE_HEADER`)."""
    true = simulate_rig(seed, duration_s)
    rng = true.pop("rng")  # type: ignore[arg-type]
    cols = daq(true, rng)  # type: ignore[arg-type]
    cols.update(daq_surface(true, rng))  # type: ignore[arg-type]
    return cols


def make_rig_log(seed: int = SEED, duration_s: float = DURATION_S) -> dict[str, np.ndarray]:
    true = simulate_rig(seed, duration_s)
    return daq(true, true.pop("rng"))  # type: ignore[arg-type]


def write_csv(cols: dict[str, np.ndarray], path: Path) -> Path:
    header = HEADER + tuple(h for h in SURFACE_HEADER if h in cols)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in zip(*(cols[h] for h in header)):
            w.writerow([int(row[0]), *(f"{v:g}" for v in row[1:])])
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--duration-s", type=float, default=DURATION_S)
    ap.add_argument("--surface", action="store_true", help="log the drive's speed and torque too")
    a = ap.parse_args()
    p = write_csv((make_surface_log if a.surface else make_rig_log)(a.seed, a.duration_s), Path(a.out))
    print(f"wrote {p} ({p.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
