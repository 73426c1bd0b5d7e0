"""Shared timing helper of the benchmarks (run them from the repository root)."""

from __future__ import annotations

import time
from typing import Callable, TypeVar

T = TypeVar("T")


def best_of(fn: Callable[[], T], repeat: int) -> tuple[float, T]:
    """Best wall time [s] of ``repeat`` calls of ``fn`` (at least one), and its last result."""
    best, out = float("inf"), None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out  # type: ignore[return-value]


def cpu_description() -> str:
    """The CPU a figure was measured on: model, vector extensions, and the target numba compiles for.

    These machines differ (AVX-512 or AVX2 only, a 3x speed spread): every benchmark prints this
    line beside its ratios.
    """
    import os
    import platform

    model, flags = platform.processor() or platform.machine(), set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and model in ("", platform.machine(), platform.processor()):
                    model = value.strip()
                elif key.strip() in ("flags", "Features") and not flags:
                    flags = set(value.split())
    except OSError:
        pass
    vec = ("AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else
           "NEON" if "asimd" in flags else "no AVX2")
    try:
        import llvmlite.binding as ll

        target = os.environ.get("NUMBA_CPU_NAME") or ll.get_host_cpu_name()
    except Exception:  # noqa: BLE001 - a description, never a failure
        target = "?"
    return f"{model}, {os.cpu_count()} cores, {vec}, numba target {target}"
