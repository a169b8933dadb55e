"""The project's numerical kernels, compiled by numba in processes that run many trials, and `hypot`.

A kernel is a function written once, on plain floats, tuples and small numpy arrays, and marked `@jit`; it runs as
the Python it is until `enable()` switches every kernel to its numba-compiled form (nopython, no fast-math, cached
on disk). Compiled or not, a kernel gives the same floats: without fast-math numba reorders no operation and fuses
no multiply-add into an FMA, with one exception that this module removes: `math.hypot` compiles to the C library's
hypot, which is not Python's correctly rounded one (they differ in the last bit for about 0.2 % of pairs), so
kernels call `hypot` below, Python's algorithm written out.

Why a switch and not always compiled: importing numba and loading the compiled kernels costs a process about
0.4 CPU-s (compiling them, the first time after a change, about 8 CPU-s), which pays for itself only over a batch
of trials; `episode.run_trial` switches on from a process's `episode.COMPILE_FROM_TRIAL`th trial (eval workers,
learning, benchmarks), and an eval pool worker with at least that many trials ahead switches on as it starts
(`evaluation.LocalBackend`), so one trial or a short script runs as before. numba is optional: without it
`enable` returns False and everything stays Python.

numba's disk cache is kept per kernel and checked against the kernel's own source file only: a kernel that calls
one of another file (`hypot` here) keeps its cached machine code when only that other file changes. After changing
`hypot`, delete the `*.nbi` and `*.nbc` files under the package's `__pycache__` folders.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable

_KERNELS: list[Callable] = []          # every @jit function, in its Python form
_COMPILED: dict[Callable, Callable] = {}  # the Python form -> numba's dispatcher, once enable() made them
_active = False


def jit(fn: Callable) -> Callable:
    """Mark `fn` as a kernel: returned as it is, switched to its compiled form by `enable` (at once if the kernels
    already run compiled, for a module imported after the switch)."""
    _KERNELS.append(fn)
    if _active:
        _compile_new()
        return _COMPILED[fn]
    return fn


def active() -> bool:
    """Whether the kernels run compiled."""
    return _active


def enable() -> bool:
    """Switch every kernel to its compiled form (each compiles, or loads from numba's cache, at its first call).
    Returns whether they run compiled: False without numba."""
    global _active
    if _active:
        return True
    if not _compile_new():
        return False
    _rebind(_COMPILED)
    _active = True
    return True


def _compile_new() -> bool:
    """numba's (lazily compiling) dispatcher for every kernel that has none yet; False without numba."""
    try:
        import numba
    except ImportError:
        return False
    for fn in _KERNELS:
        if fn not in _COMPILED:
            _COMPILED[fn] = numba.njit(cache=True, fastmath=False)(fn)
    return True


def disable() -> None:
    """Back to the Python forms (tests compare the two)."""
    global _active
    _rebind({compiled: fn for fn, compiled in _COMPILED.items()})
    _active = False


def _rebind(forms: dict[Callable, Callable]) -> None:
    """Every module-level name bound to a kernel, in the kernels' own modules and wherever they were imported
    into, bound to its other form: callers look kernels up by name at each call, and a compiled kernel resolves
    the kernels it calls when it compiles, from the names then bound (the compiled ones)."""
    by_id = {id(old): new for old, new in forms.items()}
    for module in list(sys.modules.values()):
        if not getattr(module, "__name__", "").startswith("wam_tt"):
            continue
        names = module.__dict__
        for name, value in list(names.items()):
            if id(value) in by_id:
                names[name] = by_id[id(value)]


_SPLIT = 134217729.0   # 2**27 + 1: Veltkamp's constant, splits a double into two 26-bit halves
_DBL_MIN = 2.2250738585072014e-308


@jit
def _square_error(x):
    """The rounding error of x * x, exactly (Dekker's product, as FMA-free hardware computes it)."""
    t = x * _SPLIT
    hi = t - (t - x)
    lo = x - hi
    return ((hi * hi - x * x) + 2.0 * hi * lo) + lo * lo


@jit
def hypot(a, b):
    """Python's `math.hypot(a, b)` (CPython's vector_norm: lossless scaling and squaring, compensated summation,
    one differential correction of the square root), so that compiled and interpreted kernels agree."""
    a, b = abs(a), abs(b)
    big = max(a, b)
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if big == 0.0:
        return 0.0
    _, e = math.frexp(big)
    if e < -1023:   # subnormal: scale up into the normal range first
        return _DBL_MIN * hypot(a / _DBL_MIN, b / _DBL_MIN)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (a, b):
        v = v * scale
        sq = v * v
        lo = _square_error(v)
        total = csum + sq
        frac2 += (csum - total) + sq
        csum = total
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    sq = -h * h
    lo = _square_error(h)
    total = csum + sq
    frac2 += (csum - total) + sq
    csum = total
    frac1 -= lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


