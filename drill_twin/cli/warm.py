"""``drill-twin warm``: compile every compiled kernel into numba's cache (the install step runs it)."""

from __future__ import annotations

import argparse
import time

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("warm", help="compile the twin's kernels into the cache (run once after installing)",
                       description="Compile (or load) every compiled kernel the nodes, simulate and the maps use, "
                                   "so that no run compiles after its clock has started (about a minute with a "
                                   "cold cache on 2 cores, a second or two once cached).")
    p.add_argument("--config", default=None, help="params YAML whose string and law to warm (default config/twin.yaml)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..config import load_twin_config
    from ..runtime.warm import warm_all

    cfg = load_twin_config(args.config)
    t0 = time.perf_counter()
    for part, s in warm_all(cfg).items():
        print(f"  {part:34s} {s:7.2f} s")
    print(f"kernels ready in {time.perf_counter() - t0:.1f} s (numba cache filled; runs start without compiling)")
    return 0
