"""Plug-in controller laws: the user's own top-drive controller in maps, ``simulate`` and ROS.

A plug-in is named ``plugin:PATH.py:make_law`` (a Python file and a factory in it) or
``plugin:package.module:make_law`` (an importable module). The factory is called once per
run with the run's :class:`~drill_twin.config.TwinConfig` and returns the law::

    def make_law(cfg):                      # cfg: TwinConfig (gains: cfg.controller.kp / .ki)
        def law(w_top, torque_top, t_s, state):
            ...                             # numpy arrays over realizations, shape (R,)
            return torque                   # (R,) torque command [N m]
        return law

called at the control rate (``cfg.controller.control_period_s``) with the top speeds
``w_top`` [rad/s], the torques held over the period that just ended ``torque_top`` [N m]
(0 at the first call), the simulated time ``t_s`` [s] and ``state``: a dict that the law owns
(empty at the first call). Whatever the law keeps between calls goes into ``state`` as numpy
arrays with one row per realization, so that the stochastic realizations of a map point can
start from the deterministic run's end (each array is repeated R times) exactly as the
built-in PI's integral does. The compiled step (:mod:`.step`, mode HELD) advances every
realization one control period between calls; the law never sees the plant's internals.
``controller_node`` calls the same law with arrays of length 1, once per sample.

Gains: the tuner (``drill-twin tune``) searches ``cfg.controller.kp`` and ``cfg.controller.ki``;
a plug-in that reads its gains there is tunable.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..config import TwinConfig
from ..errors import ConfigError

__all__ = ["PREFIX", "is_plugin", "parse_plugin", "load_factory", "PluginLaw", "make_plugin_law",
           "law_for", "base_strategy", "period_ok", "probe", "controller_choice", "PLUGIN_STRATEGY", "plugin_values",
           "SampleLaw", "start_warning"]

PREFIX = "plugin:"

Law = Callable[[NDArray[np.float64], NDArray[np.float64], float, dict], Any]


def is_plugin(controller: str | None) -> bool:
    """True when ``controller`` names a plug-in (``plugin:...``)."""
    return isinstance(controller, str) and controller.startswith(PREFIX)


def parse_plugin(spec: str) -> tuple[str, str]:
    """``plugin:SOURCE:ATTR`` (or ``SOURCE:ATTR``) -> (SOURCE, ATTR); SOURCE a .py path or a module."""
    s = str(spec).strip()
    if s.startswith(PREFIX):
        s = s[len(PREFIX):]
    src, sep, attr = s.rpartition(":")
    if not sep or not src or not attr:
        raise ConfigError(f"plug-in '{spec}': write plugin:PATH.py:make_law or plugin:package.module:make_law")
    if not attr.isidentifier():
        raise ConfigError(f"plug-in '{spec}': '{attr}' is not a Python name (the factory, e.g. make_law)")
    return src, attr


_MODULES: dict[str, Any] = {}


def _load_module(src: str, spec: str) -> Any:
    if src in _MODULES:
        return _MODULES[src]
    if src.endswith(".py") or "/" in src or "\\" in src:
        path = Path(src).expanduser()
        if not path.is_file():
            raise ConfigError(f"plug-in '{spec}': no file {path} (give the path of a .py file)")
        name = f"drill_twin_plugin_{abs(hash(str(path.resolve())))}"
        mspec = importlib.util.spec_from_file_location(name, path)
        if mspec is None or mspec.loader is None:
            raise ConfigError(f"plug-in '{spec}': {path} is not a loadable Python file")
        mod = importlib.util.module_from_spec(mspec)
        sys.modules[name] = mod  # so that pickling/dataclasses inside the plug-in work
        try:
            mspec.loader.exec_module(mod)
        except Exception as err:  # the user's code: any error is a bad plug-in
            sys.modules.pop(name, None)
            raise ConfigError(f"plug-in '{spec}': loading {path} failed: {type(err).__name__}: {err}") from err
    else:
        try:
            mod = importlib.import_module(src)
        except ImportError as err:
            raise ConfigError(f"plug-in '{spec}': cannot import module '{src}' ({err}); give PATH.py or an "
                              f"importable module") from err
        except Exception as err:
            raise ConfigError(f"plug-in '{spec}': importing '{src}' failed: {type(err).__name__}: {err}") from err
    _MODULES[src] = mod
    return mod


def load_factory(spec: str) -> Callable[[TwinConfig], Law]:
    """The factory ``make_law`` a plug-in spec names (ConfigError when missing or not callable)."""
    src, attr = parse_plugin(spec)
    mod = _load_module(src, spec)
    fac = getattr(mod, attr, None)
    if fac is None:
        raise ConfigError(f"plug-in '{spec}': {src} has no attribute '{attr}'")
    if not callable(fac):
        raise ConfigError(f"plug-in '{spec}': '{attr}' in {src} is not callable (it must be make_law(cfg))")
    return fac


@dataclass
class PluginLaw:
    """A loaded plug-in law with its own state, checked at every call.

    ``__call__(w_top, torque_top, t_s)`` -> (R,) finite torques [N m]; raises ConfigError
    (one line) when the law fails, returns the wrong shape or non-finite torques.
    """

    spec: str
    law: Law
    state: dict

    def __call__(self, w_top: NDArray[np.float64], torque_top: NDArray[np.float64], t_s: float) -> NDArray[np.float64]:
        return self.call_valid(w_top, torque_top, t_s, None)

    def call_valid(self, w_top: NDArray[np.float64], torque_top: NDArray[np.float64], t_s: float,
                   valid: NDArray[np.bool_] | None) -> NDArray[np.float64]:
        """The law's torques; only the ``valid`` realizations (not blown up) must be finite (others: 0)."""
        R = w_top.shape[0]
        try:
            out = self.law(w_top, torque_top, float(t_s), self.state)
        except ConfigError:
            raise
        except Exception as err:  # the user's code
            raise ConfigError(f"plug-in '{self.spec}': the law raised {type(err).__name__}: {err} "
                              f"(at t = {t_s:.3f} s)") from err
        if type(out) is np.ndarray and out.dtype == np.float64 and out.shape == (R,):
            if math.isfinite(float(out.sum())) and (valid is None or valid.all()):
                return out  # the common case, checked cheaply: one float64 torque per realization, all finite
        try:
            u = np.asarray(out, dtype=float)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"plug-in '{self.spec}': the law returned {type(out).__name__}, not an array of "
                              f"{R} torques [N m]") from err
        if u.shape != (R,):
            if u.shape == () and R == 1:
                u = u.reshape(1)
            else:
                raise ConfigError(f"plug-in '{self.spec}': the law returned shape {u.shape}, expected ({R},) "
                                  f"(one torque per realization) at t = {t_s:.3f} s")
        fin = np.isfinite(u)
        if valid is not None and not valid.all():
            u = np.where(valid, u, 0.0)
            fin |= ~valid
        if not fin.all():
            bad = int(np.flatnonzero(~fin)[0])
            raise ConfigError(f"plug-in '{self.spec}': the law returned a non-finite torque ({u[bad]}) for "
                              f"realization {bad} at t = {t_s:.3f} s")
        return u

    def check_state(self, R: int) -> None:
        for k, v in self.state.items():
            if not isinstance(v, np.ndarray) or v.ndim < 1 or v.shape[0] != R:
                raise ConfigError(f"plug-in '{self.spec}': state['{k}'] must be a numpy array with one row per "
                                  f"realization ({R}), got {type(v).__name__} {getattr(v, 'shape', '')}")

    def repeated(self, R: int) -> "PluginLaw":
        """A copy for R realizations whose state is this (1-realization) law's state repeated R times."""
        self.check_state(1)
        st = {k: np.repeat(v, R, axis=0) for k, v in self.state.items()}
        return PluginLaw(self.spec, self.law, st)


def make_plugin_law(spec: str, cfg: TwinConfig) -> PluginLaw:
    """Load ``spec`` and build its law for ``cfg`` (a fresh, empty state)."""
    fac = load_factory(spec)
    try:
        law = fac(cfg)
    except ConfigError:
        raise
    except Exception as err:
        raise ConfigError(f"plug-in '{spec}': make_law(cfg) raised {type(err).__name__}: {err}") from err
    if not callable(law):
        raise ConfigError(f"plug-in '{spec}': make_law(cfg) returned {type(law).__name__}, not a callable law "
                          f"law(w_top, torque_top, t_s, state)")
    return PluginLaw(spec, law, {})


def period_ok(cfg: TwinConfig) -> None:
    """ConfigError unless ``cfg``'s controller is sampled (a plug-in runs at the control rate)."""
    if not cfg.controller.sampled or not math.isfinite(cfg.controller.control_period_s):
        raise ConfigError("a plug-in controller runs at a control rate: give a control rate (e.g. 100 Hz)")


def law_for(controller: str, cfg: TwinConfig) -> PluginLaw | None:
    """The plug-in law of a map's/simulation's ``controller`` name for ``cfg``; None for a built-in one."""
    if not is_plugin(controller):
        return None
    period_ok(cfg)
    return make_plugin_law(controller, cfg)


def base_strategy(controller: str) -> str:
    """The built-in strategy whose parameters (gains, limit) a ``controller`` name starts from
    (``stiff`` for a plug-in: the plug-in reads ``cfg.controller.kp``/``ki``)."""
    return "stiff" if is_plugin(controller) else controller


def probe(controller: str, cfg: TwinConfig, realizations: int = 3) -> None:
    """Load ``controller``'s plug-in and call its law once on ``realizations`` realizations at rest and
    at the set speed: a bad spec, a missing attribute, a wrong return shape or non-finite torques
    raise ConfigError now, before any work."""
    if not is_plugin(controller):
        return
    law = law_for(controller, cfg)
    assert law is not None
    w = np.linspace(0.0, cfg.omega_set, realizations)
    law(w, np.zeros(realizations), 0.0)
    law.check_state(realizations)
    law(w, np.zeros(realizations), cfg.controller.control_period_s)


def controller_choice(text: str) -> str:
    """argparse ``type=`` of ``--controller``: a built-in strategy or ``plugin:SOURCE:ATTR``."""
    import argparse

    from ..params import STRATEGIES

    s = str(text).strip()
    if s in STRATEGIES:
        return s
    if is_plugin(s):
        try:
            src, attr = parse_plugin(s)
        except ConfigError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
        if src.endswith(".py"):  # absolute, so that worker processes find the same file
            s = f"{PREFIX}{Path(src).expanduser().resolve()}:{attr}"
        return s
    raise argparse.ArgumentTypeError(f"invalid choice '{s}' (choose from {', '.join(STRATEGIES)} or "
                                     f"plugin:PATH.py:make_law)")


#: ``controller_node``'s ``strategy`` value that selects the plug-in named by its ``plugin`` parameter.
PLUGIN_STRATEGY = "plugin"


def plugin_values(values: dict[str, Any]) -> dict[str, Any]:
    """Flat parameter values with ``strategy: plugin`` read as stiff's (the plug-in's gains and limit)."""
    if values.get("strategy") == PLUGIN_STRATEGY:
        return {**values, "strategy": base_strategy(PREFIX)}
    return values


class SampleLaw:
    """A plug-in law for one drill string, called once per control sample (``controller_node``).

    :meth:`update` passes arrays of length 1 (the same law a map runs over R realizations) and
    the sample's simulated time ``k * period``; ``torque_top`` is the command held over the
    period that ended (as in the offline run). Raises ConfigError on a bad law output.
    """

    def __init__(self, spec: str, cfg: TwinConfig) -> None:
        src = spec if is_plugin(spec) else PREFIX + str(spec)
        law = law_for(src, cfg)
        assert law is not None
        self.law = law
        self.spec = src
        self.period_s = cfg.controller.control_period_s
        self.samples = 0

    def update(self, w_top: float, torque_top: float) -> float:
        u = self.law(np.array([float(w_top)]), np.array([float(torque_top)]), self.samples * self.period_s)
        self.samples += 1
        return float(u[0])


def start_warning(controller: str | None, start: str | None) -> str | None:
    """The warning for an equilibrium start under a plug-in (its own state starts empty, not in equilibrium)."""
    if is_plugin(controller) and start == "equilibrium":
        return ("the equilibrium start pre-twists the string for the built-in PI; a plug-in law's own state "
                "starts empty (e.g. its integral at 0), so the run does not start in the plug-in's equilibrium")
    return None
