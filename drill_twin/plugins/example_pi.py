"""Example plug-in: the sampled PI (stiff / SoftSpeed gains) written as a vectorised law.

Use it as ``--controller plugin:drill_twin.plugins.example_pi:make_law`` or copy this file
and point at it: ``--controller plugin:my_pi.py:make_law``. It is a copy of the built-in
sampled PI (zero-order hold, forward-Euler integral, torque limit with conditional
integration) in plain numpy, so with the stiff gains it gives the built-in stiff map bit for
bit. The gains come from ``cfg.controller`` (``kp`` [N m s/rad], ``ki`` [N m/rad]), which is
what ``drill-twin tune`` searches.
"""

from __future__ import annotations

import numpy as np


def make_law(cfg):
    """The law for ``cfg`` (a :class:`drill_twin.config.TwinConfig`): called every control period."""
    omega = float(cfg.omega_set)  # set speed [rad/s]
    kp = float(cfg.controller.kp)
    ki = float(cfg.controller.ki)
    lim = float(cfg.controller.torque_limit_nm)  # inf: no limit
    period = float(cfg.controller.control_period_s)

    def law(w_top, torque_top, t_s, state):
        """Torque [N m] per realization from the top speeds w_top [rad/s]; state['z']: the integral [rad]."""
        z = state.get("z")
        if z is None:
            z = state["z"] = np.zeros_like(w_top)
        e = omega - w_top
        u = kp * e + ki * z
        out = np.clip(u, -lim, lim)  # the torque limit
        # conditional integration: the integral stops while saturated (out != u) and the error pushes
        # further (saturated high with e > 0, or low with e < 0: e and u of one sign)
        z += period * np.where((out != u) & (e * u > 0.0), 0.0, e)
        return out

    return law
