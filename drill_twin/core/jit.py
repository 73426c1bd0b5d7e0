"""The compiled kernels' ``njit``: numba's on-disk cache keyed to every file a kernel inlines.

numba's own cache checks only the source file of the function it compiles. The step inlines
the bit-rock laws, the controllers, the counter-based normals and the SIMD vectors from other
files, so an edit of ``bitrock.py`` (or a package upgraded in place) would leave the cached
step running the old physics without a sign. Every kernel of the package is therefore
decorated with :func:`njit` from here, whose cache entries carry a *source stamp* that hashes

- the kernel's own file and every ``drill_twin`` module it imports, transitively (read from
  the files' import statements, so a module added to the import graph is covered too),
- the numba and llvmlite versions.

numba compares the stamp stored in a cache index with the current one and recompiles on any
difference. The cache files stay where numba would put them (``__pycache__`` beside the
source, or the user-wide cache when that is not writable). ``NUMBA_CPU_NAME`` and the CPU's
features are already part of numba's own cache key, so a cache built on one CPU is never
loaded on another.

Importing this module also checks that the numba and llvmlite versions are ones the SIMD
extension (:mod:`drill_twin.core.simd`, which uses numba internals) is tested with.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import llvmlite
import numba
from numba.core import caching

from ..errors import DrillTwinError

__all__ = ["njit", "source_stamp", "kernel_sources", "SUPPORTED_NUMBA", "SUPPORTED_LLVMLITE"]

# The versions the SIMD extension and the kernels are tested with: (lowest, first excluded).
SUPPORTED_NUMBA = ((0, 68), (0, 69))
SUPPORTED_LLVMLITE = ((0, 50), (0, 51))

_PACKAGE_DIR = Path(__file__).resolve().parent.parent  # .../drill_twin


class UnsupportedToolchainError(DrillTwinError):
    """numba or llvmlite is a version the compiled kernels are not tested with."""


def _version_tuple(text: str) -> tuple[int, int]:
    parts = text.split(".")
    return int(parts[0]), int("".join(ch for ch in parts[1] if ch.isdigit()) or 0)


def _check_version(name: str, text: str, supported: tuple[tuple[int, int], tuple[int, int]]) -> None:
    low, high = supported
    if not (low <= _version_tuple(text) < high):
        raise UnsupportedToolchainError(
            f"{name} {text} is not supported by drill_twin's compiled kernels: they use numba "
            f"internals tested with {name} >={low[0]}.{low[1]},<{high[0]}.{high[1]}; install that "
            f"range (make venv does) or the version pinned in requirements.txt"
        )


_check_version("numba", numba.__version__, SUPPORTED_NUMBA)
_check_version("llvmlite", llvmlite.__version__, SUPPORTED_LLVMLITE)


def _module_file(parts: list[str]) -> Path | None:
    """The file of module ``drill_twin.<parts>`` (a module or a package's ``__init__``)."""
    base = _PACKAGE_DIR.joinpath(*parts)
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


@functools.lru_cache(maxsize=None)
def _imports_of(path: Path, mtime_ns: int, size: int) -> tuple[Path, ...]:
    """The ``drill_twin`` files that ``path`` imports (relative or absolute), not transitively."""
    rel = path.relative_to(_PACKAGE_DIR)
    package = list(rel.parent.parts)  # the package the file sits in, below drill_twin
    tree = ast.parse(path.read_bytes(), filename=str(path))
    found: set[Path] = set()

    def add(parts: list[str]) -> None:
        # the module itself and every package on the way (their __init__ runs first)
        for n in range(len(parts) + 1):
            f = _module_file(parts[:n])
            if f is not None:
                found.add(f)

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                up = package[: len(package) - (node.level - 1)]
                base = up + (node.module.split(".") if node.module else [])
            elif node.module and (node.module == "drill_twin" or node.module.startswith("drill_twin.")):
                base = node.module.split(".")[1:]
            else:
                continue
            add(base)
            for alias in node.names:  # `from . import x` may name a submodule
                if _module_file(base + [alias.name]) is not None:
                    add(base + [alias.name])
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "drill_twin" or alias.name.startswith("drill_twin."):
                    add(alias.name.split(".")[1:])
    found.discard(path)
    return tuple(sorted(found))


def kernel_sources(py_file: str | os.PathLike[str]) -> tuple[Path, ...]:
    """Every ``drill_twin`` source file a kernel defined in ``py_file`` may inline, sorted."""
    start = Path(py_file).resolve()
    seen: set[Path] = set()
    todo = [start]
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        st = path.stat()
        todo.extend(_imports_of(path, st.st_mtime_ns, st.st_size))
    return tuple(sorted(seen))


@functools.lru_cache(maxsize=None)
def _file_digest(path: Path, mtime_ns: int, size: int) -> bytes:
    return hashlib.sha256(path.read_bytes()).digest()


def source_stamp(py_file: str | os.PathLike[str]) -> str:
    """A hash of every file a kernel of ``py_file`` may inline, and of the numba/llvmlite versions."""
    h = hashlib.sha256(f"numba {numba.__version__} llvmlite {llvmlite.__version__}\n".encode())
    for path in kernel_sources(py_file):
        st = path.stat()
        h.update(path.relative_to(_PACKAGE_DIR).as_posix().encode() + b"\0")
        h.update(_file_digest(path, st.st_mtime_ns, st.st_size))
    return h.hexdigest()


class SourceTreeCacheLocator(caching._CacheLocator):
    """numba's usual cache place for a ``drill_twin`` kernel, with :func:`source_stamp` as its stamp."""

    _bases = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator)

    def __init__(self, inner: caching._CacheLocator, py_file: str) -> None:
        self._inner = inner
        self._py_file = py_file

    def ensure_cache_path(self) -> None:
        self._inner.ensure_cache_path()

    def get_cache_path(self) -> str:
        return self._inner.get_cache_path()

    def get_disambiguator(self) -> str:
        return self._inner.get_disambiguator()

    def get_source_stamp(self) -> str:
        return source_stamp(self._py_file)

    @classmethod
    def from_function(cls, py_func: Callable[..., Any], py_file: str) -> SourceTreeCacheLocator | None:
        try:
            Path(py_file).resolve().relative_to(_PACKAGE_DIR)
        except (ValueError, OSError):
            return None  # not ours: numba's own locators handle it
        for base in cls._bases:
            inner = base.from_function(py_func, py_file)
            if inner is not None:
                return cls(inner, py_file)
        return None


if SourceTreeCacheLocator not in caching.CacheImpl._locator_classes:
    caching.CacheImpl._locator_classes.insert(0, SourceTreeCacheLocator)


def njit(*args: Any, **kwargs: Any) -> Any:
    """``numba.njit`` with ``cache=True`` keyed to the kernel's whole source (see the module doc)."""
    kwargs.setdefault("cache", True)
    return numba.njit(*args, **kwargs)
