"""numba where it is installed: the `jit` decorator of the project's numerical kernels, and `hypot`.

A kernel is written once, on plain floats, tuples and small arrays, and `jit` compiles it (nopython, no
fast-math, cached on disk); without numba, or with NUMBA_DISABLE_JIT=1, it runs as the Python it is. Without
fast-math numba reorders no operation and fuses no multiply-add into an FMA, so a compiled kernel gives the
interpreted one's floats bit for bit, with one exception that this module removes: `math.hypot` compiles to the
C library's hypot, which is not Python's correctly rounded one (they differ in the last bit for about 0.2 % of
pairs), so kernels call `hypot` below, Python's algorithm written out.
"""

from __future__ import annotations

import math

try:  # an accelerator, not a requirement: without numba the kernels run as the Python they are
    import numba
except ImportError:  # pragma: no cover - exercised where numba is not installed
    numba = None


#: whether kernels are compiled (numba installed, and not switched off by NUMBA_DISABLE_JIT)
COMPILED = numba is not None and not numba.config.DISABLE_JIT


def jit(fn):
    """`fn` compiled (nopython, no fast-math, cached on disk so later processes load it), or `fn` itself."""
    if not COMPILED:
        return fn
    return numba.njit(cache=True, fastmath=False)(fn)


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


