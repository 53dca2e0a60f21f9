"""
exp, log, pow and sin as straight-line arithmetic that LLVM vectorizes across a loop's lanes.

Why not SVML: numba hands exp and pow to LLVM as ``llvm.exp.v4f64`` in a vectorized loop, but
the llvmlite wheel on PyPI (0.50, LLVM 22) is not the SVML-patched build (``numba -s``:
"SVML Operational: False" with the ``intel-cmplr-lib-rt`` wheel installed), and its pass
pipeline ignores ``--vector-library``, so every lane calls libm's scalar ``exp`` in turn.
These functions have no calls and no branches (selects only), so a lane loop that uses them
compiles to AVX2/AVX-512 code whole.

Accuracy (``tests/test_model_simd.py`` checks it against libm): exp within 2 ulp, log within
2 ulp, sin within 2 ulp for |x| < 1e5; pow(x, b) = exp(b log x) within (2 + 2 |b log x|) ulp,
which for the model's arguments (normalized lengths near 1, small penetrations) stays below
1e-14.  Special values: exp(-inf) = 0, exp(inf) = inf, log(0) = -inf, log(x < 0) = nan,
pow(0, b > 0) = 0, nan in gives nan out.
"""

import math

import numpy as np

from llvmlite import ir
import numba
from numba.core import types
from numba.extending import intrinsic

from ._jit import njit, njit_inline


@intrinsic
def _bits(typingctx, x):
    """Reinterpret a float64 as int64 (no conversion: the same 64 bits)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic
def _float(typingctx, x):
    """Reinterpret an int64 as float64."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


_LOG2E = 1.4426950408889634
_LN2_HI = 0.6931471803691238      # ln 2 in two parts (Cody-Waite): n ln2_hi is exact
_LN2_LO = 1.9082149292705877e-10
# 1/k! for the exp polynomial on |r| <= ln2 / 2 (degree 13: truncation < 2e-17)
_E2, _E3, _E4, _E5 = 1.0 / 2, 1.0 / 6, 1.0 / 24, 1.0 / 120
_E6, _E7, _E8, _E9 = 1.0 / 720, 1.0 / 5040, 1.0 / 40320, 1.0 / 362880
_E10, _E11, _E12, _E13 = 1.0 / 3628800, 1.0 / 39916800, 1.0 / 479001600, 1.0 / 6227020800


@njit
def exp(x):
    """Return e**x [1]; vectorizable."""
    xc = x if x > -746.0 else -746.0      # selects, not min/max (numba's test nan)
    xc = xc if xc < 710.0 else 710.0
    n = np.floor(xc * _LOG2E + 0.5)
    r = (xc - n * _LN2_HI) - n * _LN2_LO
    p = _E13
    p = p * r + _E12
    p = p * r + _E11
    p = p * r + _E10
    p = p * r + _E9
    p = p * r + _E8
    p = p * r + _E7
    p = p * r + _E6
    p = p * r + _E5
    p = p * r + _E4
    p = p * r + _E3
    p = p * r + _E2
    p = p * r + 1.0
    p = p * r + 1.0
    # 2**n as two factors, so that n in [-1076, 1025] needs no special case (subnormal results
    # and overflow to inf come out of the second multiplication)
    k = numba.int64(n)
    k1 = k >> 1
    k2 = k - k1
    y = p * _float((k1 + 1023) << 52) * _float((k2 + 1023) << 52)
    return x if (_bits(x) & _ABS) > _INF_BITS else y    # nan (integer test: see log)


_SQRT2 = 1.4142135623730951
_MANTISSA = (1 << 52) - 1
_ONE_BITS = 1023 << 52
_ABS = (1 << 63) - 1
_INF_BITS = 0x7ff << 52
# 2 / (2k + 1) for log(m) = 2 atanh(s) = sum 2 s^(2k+1) / (2k+1), |s| <= 0.1716
_L1, _L2, _L3, _L4, _L5 = 2.0 / 3, 2.0 / 5, 2.0 / 7, 2.0 / 9, 2.0 / 11
_L6, _L7, _L8, _L9, _L10 = 2.0 / 13, 2.0 / 15, 2.0 / 17, 2.0 / 19, 2.0 / 21


@njit
def log(x):
    """Return the natural logarithm of x [1]; vectorizable (x subnormal: not supported)."""
    b = _bits(x)
    raw = (b >> 52) & 0x7ff
    e = raw - 1023
    m = _float((b & _MANTISSA) | _ONE_BITS)       # x = m 2**e, m in [1, 2)
    big = m > _SQRT2
    m = m * 0.5 if big else m
    e = e + 1 if big else e
    s = (m - 1.0) / (m + 1.0)
    s2 = s * s
    q = _L10
    q = q * s2 + _L9
    q = q * s2 + _L8
    q = q * s2 + _L7
    q = q * s2 + _L6
    q = q * s2 + _L5
    q = q * s2 + _L4
    q = q * s2 + _L3
    q = q * s2 + _L2
    q = q * s2 + _L1
    fe = numba.float64(e)
    y = fe * _LN2_HI + ((fe * _LN2_LO + s * s2 * q) + 2.0 * s)
    # special values by integer tests on the bits: LLVM folds the float comparisons into
    # llvm.is.fpclass, which its loop vectorizer does not take
    y = x if raw == 0x7ff else y                       # inf, nan
    a = b & _ABS
    y = -math.inf if a == 0 else y
    return math.nan if (b < 0 and a != 0) else y


@njit_inline
def pow(x, b):
    """Return x**b for x >= 0 [1]; vectorizable (x < 0 gives nan)."""
    return exp(b * log(x))


_TWO_OVER_PI = 0.6366197723675814
# pi / 2 in three parts (Cody-Waite): n times each of the first two is exact for |n| < 2**20
_PIO2_1 = 1.5707963267341256
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624879595063154e-21
# Taylor coefficients of sin and cos on |r| <= pi / 4
_S3, _S5, _S7, _S9 = -1.0 / 6, 1.0 / 120, -1.0 / 5040, 1.0 / 362880
_S11, _S13, _S15 = -1.0 / 39916800, 1.0 / 6227020800, -1.0 / 1307674368000
_C2, _C4, _C6, _C8 = -1.0 / 2, 1.0 / 24, -1.0 / 720, 1.0 / 40320
_C10, _C12, _C14, _C16 = (-1.0 / 3628800, 1.0 / 479001600, -1.0 / 87178291200,
                          1.0 / 20922789888000)


@njit
def sin(x):
    """Return the sine of x [rad] for |x| < 1e5; vectorizable."""
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    r2 = r * r
    ps = _S15
    ps = ps * r2 + _S13
    ps = ps * r2 + _S11
    ps = ps * r2 + _S9
    ps = ps * r2 + _S7
    ps = ps * r2 + _S5
    ps = ps * r2 + _S3
    sn = r + r * r2 * ps
    pc = _C16
    pc = pc * r2 + _C14
    pc = pc * r2 + _C12
    pc = pc * r2 + _C10
    pc = pc * r2 + _C8
    pc = pc * r2 + _C6
    pc = pc * r2 + _C4
    pc = pc * r2 + _C2
    cs = 1.0 + r2 * pc
    q = numba.int64(n) & 3       # the quadrant: sin, cos, -sin, -cos of r
    v = cs if (q & 1) == 1 else sn
    return -v if q >= 2 else v
