"""The plain-numpy reference of the twin: the oracle the compiled step is checked against.

An independent, deliberately simple transcription of model-notes (Eq. 1-5, 14-18, the
stochastic Heun step, the PI law and its sampled form, the static-friction laws of section 9):
dense ``A @ x``, libm ``tanh``/``exp``, early returns. It lives in test/ only; no production
path calls it. Slow (Python per step): keep durations short.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from drill_twin.config import TwinConfig
from drill_twin.core.bitrock import burn_in_h
from drill_twin.core.normals import stream_for
from drill_twin.core.string import build_model


def law_torque(p, w: float, wob_n: float, r: float, a0_eff: float | None = None, scale: float = 1.0) -> float:
    """Tb [N m] of model-notes' laws, plainly."""
    if p.law == "eq5":
        a0 = p.a0 if a0_eff is None else a0_eff
        return wob_n * r * a0 * (math.tanh(p.a1 * w) + p.a2 * w / (1.0 + p.a3 * w * w))
    sgn = math.tanh(w / p.sign_eps_rad_s)
    if p.law == "stribeck":
        mu = p.mu_c + (p.mu_s - p.mu_c) * math.exp(-abs(w) / p.v_s_rad_s)
        return scale * wob_n * r * (mu * sgn + p.viscous_s_rad * w)
    return scale * wob_n * r * max(p.mu_s - p.gamma_s_rad * abs(w), p.mu_min) * sgn


def pi_law(c, omega: float, w_top: float, t_hat: float, z: float, lp: float, impedance: float):
    e = omega - w_top
    dlp = 0.0
    if c.strategy == "ztorque":
        e -= c.mobility * (t_hat - lp) / impedance
        dlp = (t_hat - lp) / c.hp_tau_s
    u = c.kp * e + c.ki * z
    lim = c.torque_limit_nm
    if u > lim:
        return lim, (0.0 if e > 0 else e), dlp
    if u < -lim:
        return -lim, (0.0 if e < 0 else e), dlp
    return u, e, dlp


class OraclePlant:
    def __init__(self, cfg: TwinConfig) -> None:
        self.cfg = cfg
        self.model = build_model(cfg.string)
        n = self.model.n
        self.n = n
        self.A = self.model.A
        self.Ir = float(self.model.inertia[0])
        self.Ib = float(self.model.inertia[-1])
        self.r = self.model.bit_radius_m
        self.size = 2 * n + 3

    def tob(self, x: np.ndarray, wob_n: float) -> float:
        n, sp, p = self.n, self.cfg.stochastic, self.cfg.bitrock
        w, H = x[2 * n - 1], x[2 * n]
        if sp is None:
            return law_torque(p, w, wob_n, self.r)
        return law_torque(p, w, wob_n, self.r, a0_eff=sp.a0m * (sp.h + H) ** 2, scale=(sp.h + H) ** 2)

    def f(self, x: np.ndarray, wob_n: float, torque: float | None) -> np.ndarray:
        n = self.n
        c = self.cfg.controller
        out = np.zeros(self.size)
        out[: 2 * n] = self.A @ x[: 2 * n]
        if torque is None:  # continuous PI
            t_hat = -self.Ir * out[n]
            torque, out[2 * n + 1], out[2 * n + 2] = pi_law(c, self.cfg.omega_set, x[n], t_hat, x[2 * n + 1],
                                                            x[2 * n + 2], self.cfg.string.pipe_impedance)
        out[n] += torque / self.Ir
        out[2 * n - 1] -= self.tob(x, wob_n) / self.Ib
        sp = self.cfg.stochastic
        if sp is not None:
            out[2 * n] = -sp.nu1 * x[2 * n - 1] ** 2 * x[2 * n]
        return out

    def heun(self, x: np.ndarray, wob_n: float, dW: np.ndarray, torque: float | None) -> np.ndarray:
        x = np.array(x, dtype=float)
        dt = self.cfg.dt_s
        nu2 = self.cfg.stochastic.nu2 if self.cfg.stochastic is not None else 0.0
        ib, ih = 2 * self.n - 1, 2 * self.n
        for dw in dW:
            k1 = self.f(x, wob_n, torque)
            g1 = nu2 * x[ib]
            xp = x + dt * k1
            xp[ih] += g1 * dw
            k2 = self.f(xp, wob_n, torque)
            x = x + 0.5 * dt * (k1 + k2)
            x[ih] += 0.5 * (g1 + nu2 * xp[ib]) * dw
        return x


def oracle_simulate(cfg: TwinConfig, duration_s: float, x0: np.ndarray | None = None, seed=None,
                    record_period_s: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, w_bit, x_final) of a run from ``x0`` (rest), the plain way; same draws as the step."""
    pl = OraclePlant(cfg)
    x = np.zeros(pl.size) if x0 is None else np.array(x0, dtype=float)
    c = cfg.controller
    rng = stream_for(cfg.seed if seed is None else seed)  # the twin's counter-based stream: the same draws
    sp = cfg.stochastic
    if sp is not None and x[2 * pl.n] == 0.0:
        x[2 * pl.n] = burn_in_h(rng, cfg.omega_set, sp)
    period = c.control_period_s if c.sampled else record_period_s
    n_sub = max(1, int(round(period / cfg.dt_s)))
    n_rec = int(round(duration_s / (n_sub * cfg.dt_s)))
    sq = math.sqrt(cfg.dt_s)
    prev_w, prev_t = None, 0.0
    wb = [x[2 * pl.n - 1]]
    for _ in range(n_rec):
        dW = sq * rng.standard_normal(n_sub) if sp is not None else np.zeros(n_sub)
        if c.sampled:
            w_top = x[pl.n]
            t_hat = 0.0
            if c.strategy == "ztorque":
                if prev_w is None:
                    t_hat = prev_t
                    x[2 * pl.n + 2] = t_hat
                else:
                    t_hat = prev_t - pl.Ir * (w_top - prev_w) / (n_sub * cfg.dt_s)
            torque, dz, dlp = pi_law(c, cfg.omega_set, w_top, t_hat, x[2 * pl.n + 1], x[2 * pl.n + 2],
                                     cfg.string.pipe_impedance)
            x[2 * pl.n + 1] += n_sub * cfg.dt_s * dz
            x[2 * pl.n + 2] += n_sub * cfg.dt_s * dlp
            prev_w, prev_t = w_top, torque
            x = pl.heun(x, cfg.wob_n, dW, torque)
        else:
            x = pl.heun(x, cfg.wob_n, dW, None)
        wb.append(x[2 * pl.n - 1])
    t = np.arange(n_rec + 1) * n_sub * cfg.dt_s
    return t, np.array(wb), x


def deterministic(cfg: TwinConfig) -> TwinConfig:
    return replace(cfg, stochastic=None)
