"""The Magic Formula's scalar path, bit for bit, on whole arrays.

``evaluate_mf(path='scalar')`` is what the node computes for its small live batches: a Python
loop (``_evaluate_py``) calling the equations of ``_build_core`` with the ``math`` back end,
one sample at a time, about 11 us a sample. ``evaluate_mf_exact`` gives the same float64
values, statuses and flags for any number of samples at once.

How: the very same equations, ``_build_core(tyre, _EXACT)``, with a third back end whose
values are ``_Exact`` arrays (a float64 ``ndarray`` subclass) or Python floats, so that every
operation gives, element by element, what it gives on Python floats:

- ``+ - * /``, negation, ``abs``, comparisons and ``sqrt`` are IEEE-754, correctly rounded,
  the same in numpy as in Python;
- the libm functions, ``atan``, ``tan``, ``exp``, ``sin``, ``cos`` and ``pow``: numpy's SIMD
  versions differ from libm's in the last bit (SVML under AVX512_SKX), so they run through
  numpy's element-by-element loop instead, which calls libm's very function once an element
  (``_loop``: the output overlaps the input, which sends numpy 1.26's dispatch to that loop;
  in its binary each of these loops has just the two branches, ``__svml_*8`` or ``atan@plt``
  etc.). ``_libm_loops`` checks at first use that this gives ``math``'s values on a probe where
  the SIMD ones differ; where it does not (another numpy), every call goes element by element
  through the ``math`` functions (``map`` over a ``memoryview``), about 7x slower;
- ``**`` on an ``_Exact`` array is Python's float power per element (CPython's
  ``float_pow``: its special cases and errors in Python, the rest libm's ``pow``); numpy's own
  ``**`` is not (``x ** 2`` is ``x * x`` there, which differs from ``pow(x, 2.0)`` in the last
  bit now and then); the errors of ``math`` (``math_1``: a NaN from a non-NaN argument, an
  infinity from a finite one) are raised as there;
- ``sign1``, ``minimum``, ``where``: the scalar back end's definitions (``_py_sign1`` is -1 for
  NaN, ``_py_min`` keeps its first argument unless the second is smaller), on arrays.

The core branches on the types of its inputs: ``type(gamma) is float and gamma == 0.0`` (no
camber) and ``type(rs) is float and rs == 1.0`` (no low-speed reduction). Here the samples are
grouped by what the scalar path sees per sample: camber +0.0, -0.0 (passed as that Python
float), or non-zero (an array); for zero camber, ``rs == 1.0`` (passed as the float 1.0) or not
(an array). Within a group, an input whose values are all the same bits is passed as a Python
float (one scalar operation for the whole group; the same values).

Errors: ``_evaluate_py`` raising (a division by zero, an overflowing ``**`` or ``exp``, a
domain error in ``math``, a negative base to a fractional power giving a complex) makes
``evaluate_mf`` evaluate the *whole batch* with numpy instead. Here every element of every
array is a sample the scalar path evaluates, and each operation raises where Python's would
(``/`` checks its divisor for zeros, ``sqrt`` for negatives, the libm functions their
results as ``math`` does, ``**`` as ``float_pow``; a complex cannot be stored in a float64
array): any error means the scalar path would have raised, and this returns None (the
caller then uses ``evaluate_mf(path='scalar')``). For the shipped files that happens for a
pressure of 5e-324 (``pr ** QSY8`` with ``pr`` underflowed to 0.0, QSY8 < 0) and, for some
files, a load of 1e7 N (``exp`` or ``**`` overflows).

Samples that repeat the previous sample's six inputs bit for bit (inputs held between
updates) are evaluated once a run. Calls of fewer than ``SCALAR_BELOW`` (distinct) samples
run ``_evaluate_py`` itself, faster there. Speed (``bench/bench_mf_exact.py``): ~1.1-1.4 M
samples/s, ~10x the scalar path, a third of numpy's path. ``test/test_mf_exact.py`` holds
the two paths equal bit for bit (every property file, grids, hostile floats) and fails if
the core changes in a way this back end does not follow.
"""

from __future__ import annotations

import functools
import itertools
import math
import sys
import weakref
from collections.abc import Callable
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from .conventions import (ALPHA_LIMIT, CAMBER_LIMIT, FZ_MAX, PRESSURE_MAX, SLIP_LOCKED,
                          SLIP_MAX, VX_MAX, Status)
from .errors import TyreModelError
from .magic_formula import (_FORCE_IDX, _N_OUT, OUTPUT_FIELDS, RANGE_MODES, Core, MFResult,
                            _build_core, _cores, _evaluate_py, _Guard, _Ops, _result)
from .tir import TirTyre

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
Num = Any

#: Samples evaluated together (the temporaries of a chunk stay small).
CHUNK: Final[int] = 8192
#: Calls of fewer samples than this run the scalar path's loop itself (measured here: the
#: array path costs ~0.85 ms a call at 8 samples, ~0.9 ms at 128, 1.2 ms at 512 samples; the
#: scalar loop ~8 us a sample).
SCALAR_BELOW: Final[int] = 128
#: Runs of repeated samples are looked for in calls of at least this many samples.
_RUNS_MIN: Final[int] = 64
_F64: Final = np.float64
_NAN: Final[float] = math.nan
#: The errors ``evaluate_mf`` catches around ``_evaluate_py`` (it then uses numpy).
_RAISES: Final = (ArithmeticError, ValueError, TypeError)


class _Exact(np.ndarray):  # type: ignore[type-arg]
    """A float64 array whose ``**`` and ``/`` behave, per element, as on Python floats."""

    def __pow__(self, other: Any) -> Any:
        return _pow(self, other)

    def __rpow__(self, other: Any) -> Any:
        return _pow(other, self)

    def __truediv__(self, other: Any) -> Any:
        _no_zero(other)
        return np.ndarray.__truediv__(self, other)

    def __rtruediv__(self, other: Any) -> Any:
        _no_zero(self)
        return np.ndarray.__rtruediv__(self, other)


def _no_zero(d: Any) -> None:
    """Python's float division raises for a zero divisor (either sign), NaN numerators too."""
    if isinstance(d, np.ndarray):
        if bool((d == 0.0).any()):
            raise ZeroDivisionError('float division by zero')
    elif d == 0.0:
        raise ZeroDivisionError('float division by zero')


def _ex(x: Any) -> Any:
    return x.view(_Exact)


def _elements(x: Any, n: int) -> Any:
    """The elements of an array as Python floats (``map`` over a ``memoryview``), or a float
    repeated."""
    if isinstance(x, np.ndarray):
        return (x if x.flags.c_contiguous else np.ascontiguousarray(x)).data
    return itertools.repeat(x, n)


def _per_element(fn: Callable[..., float], n: int, *args: Any) -> Any:
    """``fn`` (a ``math`` function, ``pow``) of the elements as Python floats, as the loop
    calls it (its errors raise; a complex result cannot be stored: TypeError, as the scalar
    path's complex raises TypeError further on)."""
    out = np.fromiter(map(fn, *[_elements(a, n) for a in args]), _F64, n)
    return out.view(_Exact)


def _loop(uf: Any, x: FloatArray, *more: Any) -> FloatArray:
    """``uf(x, *more)`` through numpy's element-by-element loop, which calls libm's function
    (``atan``, ``tan``, ``exp``, ``sin``, ``cos``, ``pow``) once an element, not its SIMD
    approximation. numpy 1.26's float64 loops for these take the SIMD branch only where the
    output does not overlap the first input (``is_mem_overlap``); here the output is the
    input's buffer shifted down by one element (numpy does not copy the input for that: each
    element is read before it is overwritten), so the libm branch runs. ``_libm_loops``
    checks at first use that this gives ``math``'s values (the SIMD ones differ on a large
    fraction of arguments); if not, the callers use ``_per_element``."""
    n = x.size
    buf = np.empty(n + 1)
    buf[1:] = x
    out = buf[:-1]
    uf(buf[1:], *more, out=out)        # (floating-point warnings: the caller's errstate)
    return out


_UNARY: Final = ((np.arctan, math.atan), (np.tan, math.tan), (np.exp, math.exp),
                 (np.sin, math.sin), (np.cos, math.cos))


@functools.cache
def _libm_loops() -> bool:
    """True where ``_loop`` gives, for each function, ``math``'s values bit for bit on a probe
    of arguments (random in several ranges, several lengths): numpy's SIMD versions of these
    differ from libm's in the last bit on a large fraction of them, so a match shows the
    element-by-element loop ran (which branch runs depends on the memory layout, not on the
    values)."""
    rng = np.random.default_rng(20261220)
    probe = np.concatenate([rng.uniform(-2.0, 2.0, 3000), rng.uniform(-700.0, 700.0, 1000),
                            rng.standard_normal(1000) * 1e-3])
    bases = np.abs(probe) + 0.5
    with np.errstate(all='ignore'):
        for length in (2, 3, 7, 8, 9, 16, 17, 33, 255, probe.size):
            x = probe[:length]
            for uf, fn in _UNARY:
                ref = np.fromiter(map(fn, x.tolist()), _F64, length)
                if _loop(uf, x).tobytes() != ref.tobytes():
                    return False
            b = bases[:length]
            for y in (2.0, 0.85, -1.3):
                ref = np.fromiter(map(pow, b.tolist(), itertools.repeat(y)), _F64, length)
                if _loop(np.power, b, y).tobytes() != ref.tobytes():
                    return False
    return True


def _unary(uf: Any, fn: Callable[[float], float], overflow: type[Exception]
           ) -> Callable[[Num], Num]:
    """``fn`` (a ``math`` function) of a float, or of every element of an array, with
    ``math``'s errors (``math_1``): a NaN result of a non-NaN argument raises ValueError, an
    infinite one of a finite argument ``overflow``; libm's underflow is no error there."""
    def op(x: Num) -> Num:
        if type(x) is float:
            return fn(x)
        n = x.size
        if n < 2 or not _libm_loops():
            return _per_element(fn, n, x)
        r = _loop(uf, x)
        if not bool(np.isfinite(r).all()):
            if bool((np.isnan(r) & ~np.isnan(x)).any()):
                raise ValueError('math domain error')
            if bool((np.isinf(r) & np.isfinite(x)).any()):
                raise overflow('math range error')
        return r.view(_Exact)
    return op


_SMALLEST_NORMAL: Final[float] = sys.float_info.min


def _pow(a: Any, b: Any) -> Any:
    """Python's ``a ** b`` per element, for floats (CPython's ``float_pow``): the special
    cases (a zero, negative, NaN or infinite base, a base of +-1, a zero, NaN or infinite
    exponent) and the results where libm's ``errno`` decides the error (subnormal) go
    element by element through Python's ``pow``; the others are libm's ``pow(|a|, b)``,
    negated for a negative base and an odd exponent, and raise OverflowError where infinite,
    as ``float_pow`` does."""
    n = a.size if isinstance(a, np.ndarray) else b.size
    if n < 2 or not _libm_loops() or not isinstance(a, np.ndarray):
        return _per_element(pow, n, a, b)
    a = np.asarray(a)
    if isinstance(b, np.ndarray):
        b = np.asarray(b)
        finite_b = np.isfinite(b)
        odd: Any = np.fmod(np.abs(b), 2.0) == 1.0
        integral: Any = finite_b & (b == np.floor(np.where(finite_b, b, 0.0)))
        b_ok: Any = finite_b & (b != 0.0)
    else:
        b = float(b)
        if not (math.isfinite(b) and b != 0.0):
            return _per_element(pow, n, a, b)
        odd = math.fmod(abs(b), 2.0) == 1.0
        integral = b == math.floor(b)
        b_ok = True
    mag = np.abs(a)
    negative = a < 0.0
    regular = np.isfinite(a) & (mag != 0.0) & (mag != 1.0) & b_ok & (~negative | integral)
    r = _loop(np.power, mag, b)
    if bool(np.isinf(r[regular]).any()):
        raise OverflowError(34, 'Numerical result out of range')
    flip = negative & odd
    if bool(np.any(flip)):
        np.negative(r, out=r, where=flip)
    irregular = ~regular | ((np.abs(r) < _SMALLEST_NORMAL) & (r != 0.0)) | np.isnan(r)
    k = np.flatnonzero(irregular)
    if k.size:
        bk = b[k] if isinstance(b, np.ndarray) else b
        r[k] = _per_element(pow, k.size, a[k], bk)
    return r.view(_Exact)


def _sqrt(x: Num) -> Num:
    if type(x) is float:
        return math.sqrt(x)
    if bool((x < 0.0).any()):
        raise ValueError('math domain error')          # math.sqrt(< 0) raises
    return np.sqrt(x)


def _sign1(x: Num) -> Num:
    if type(x) is float:
        return 1.0 if x >= 0.0 else -1.0
    return _ex(np.where(x >= 0.0, 1.0, -1.0))


def _minimum(a: Num, b: Num) -> Num:
    if type(a) is float and type(b) is float:
        return b if b < a else a
    return _ex(np.where(b < a, b, a))


def _where(cond: Num, a: Num, b: Num) -> Num:
    if type(cond) is bool:
        return a if cond else b
    out = np.where(cond, a, b)
    return _ex(out)


_EXACT: Final = _Ops(_unary(np.arctan, math.atan, ValueError),
                     _unary(np.sin, math.sin, ValueError), _unary(np.cos, math.cos, ValueError),
                     _unary(np.tan, math.tan, ValueError), _sqrt,
                     _unary(np.exp, math.exp, OverflowError), _sign1, _minimum, _where)

_EXACT_CORES: weakref.WeakKeyDictionary[TirTyre, Core] = weakref.WeakKeyDictionary()


def _exact_core(tyre: TirTyre) -> Core:
    core = _EXACT_CORES.get(tyre)
    if core is None:
        core = _build_core(tyre, _EXACT)
        _EXACT_CORES[tyre] = core
    return core


def _scalar_or(x: FloatArray) -> Num:
    """A Python float where every element has the same bits, else the ``_Exact`` array."""
    bits = x.view(np.int64)
    if x.size and bool((bits == bits[0]).all()):
        return float(x[0])
    return x.view(_Exact)


def _clip(x: FloatArray, lo: float, hi: float) -> FloatArray:
    """``min(max(x, lo), hi)`` as Python's builtins (first argument unless the other wins)."""
    t = np.where(lo > x, lo, x)
    return np.where(hi < t, hi, t)


def evaluate_mf_exact(tyre: TirTyre, vx: npt.ArrayLike, slip: npt.ArrayLike,
                      alpha: npt.ArrayLike, fz: npt.ArrayLike, camber: npt.ArrayLike = 0.0,
                      pressure: npt.ArrayLike | None = None, *, low_speed: bool = True,
                      range_mode: str = 'flag', scalar_below: int = SCALAR_BELOW
                      ) -> MFResult | None:
    """``evaluate_mf(tyre, ..., path='scalar')`` bit for bit, on inputs that broadcast to one
    dimension (scalars and 1-D arrays of one length); None where that cannot be guaranteed
    (the scalar path would raise and evaluate the batch with numpy; other shapes): use
    ``evaluate_mf(path='scalar')`` then.

    Calls of fewer than ``scalar_below`` samples (after runs of repeated samples are merged)
    run the scalar path's own loop, ``_evaluate_py``, which is faster there (the array path
    costs about 0.8 ms a call however small); None if that raises."""
    if range_mode not in RANGE_MODES:
        raise TyreModelError(f'range_mode {range_mode!r} is not one of {RANGE_MODES}',
                             key='range_mode')
    _core_np, _core_py, lim, guard = _cores(tyre)
    if pressure is None:
        pressure = lim['INFLPRES']
    try:
        arrays = np.broadcast_arrays(*[np.asarray(v, dtype=np.float64) for v in
                                       (vx, slip, alpha, fz, camber, pressure)])
    except (ValueError, TypeError):
        return None                 # evaluate_mf raises its own error for these
    if arrays[0].ndim != 1 or arrays[0].size == 0:
        return None
    cols = [np.ascontiguousarray(a) for a in arrays]
    n = cols[0].size
    starts: npt.NDArray[np.intp] | None = None
    if n >= _RUNS_MIN:
        new = np.empty(n, dtype=np.bool_)          # a run of identical samples starts here
        new[0] = True
        changed = new[1:]
        bits = cols[0].view(np.int64)
        np.not_equal(bits[1:], bits[:-1], out=changed)
        for c in cols[1:]:
            bits = c.view(np.int64)
            changed |= bits[1:] != bits[:-1]
        m = int(np.count_nonzero(new))
        if m <= n - n // 4:                            # worth it from a quarter repeated
            starts = np.flatnonzero(new)
            cols = [c[starts] for c in cols]
    size = cols[0].size
    if size < scalar_below:
        small = _scalar_loop(_core_py, lim, guard, cols, low_speed, range_mode)
        if small is None or starts is None:
            return small
        counts = np.diff(starts, append=n)
        return _result([np.repeat(getattr(small, k), counts) for k in OUTPUT_FIELDS],
                       np.repeat(small.status, counts), np.repeat(small.out_of_range, counts),
                       np.repeat(small.clipped, counts))
    core = _exact_core(tyre)
    table = np.empty((_N_OUT, size))
    status = np.zeros(size, dtype=np.uint8)
    oor = np.zeros(size, dtype=np.bool_)
    clipped = np.zeros(size, dtype=np.bool_)
    with np.errstate(all='ignore'):
        for lo in range(0, size, CHUNK):
            hi = min(size, lo + CHUNK)
            if not _chunk(core, lim, guard.rows, low_speed, range_mode == 'clip',
                          [c[lo:hi] for c in cols], table[:, lo:hi], status[lo:hi],
                          oor[lo:hi], clipped[lo:hi]):
                return None
    if starts is not None:
        counts = np.diff(starts, append=n)
        table = np.repeat(table, counts, axis=1)
        status = np.repeat(status, counts)
        oor = np.repeat(oor, counts)
        clipped = np.repeat(clipped, counts)
    return _result(list(table), status, oor, clipped)


def _scalar_loop(core_py: Core, lim: dict[str, float], guard: _Guard, cols: list[FloatArray],
                 low_speed: bool, range_mode: str) -> MFResult | None:
    """The scalar path itself (``_evaluate_py`` on the samples as Python floats, as
    ``evaluate_mf`` hands them over), or None where it raises."""
    try:
        return _evaluate_py(core_py, lim, guard, [c.tolist() for c in cols], (cols[0].size,),
                            low_speed, range_mode)
    except _RAISES:
        return None


def _classify(vx: FloatArray, slip: FloatArray, alpha: FloatArray, fz: FloatArray,
              camber: FloatArray, press: FloatArray, check_p: bool) -> npt.NDArray[np.uint8]:
    """``_classify_py`` per sample (first reason wins), for samples outside the domain."""
    out = np.full(vx.shape, Status.INPUT_BEYOND_DOMAIN, dtype=np.uint8)
    if check_p:
        out[press <= 0.0] = Status.OUT_OF_RANGE
    out[np.abs(alpha) >= ALPHA_LIMIT] = Status.ALPHA_OUT_OF_RANGE
    out[slip < SLIP_LOCKED] = Status.SLIP_BELOW_LOCKED
    values = (vx, slip, alpha, fz, camber, press)
    out[np.logical_or.reduce([np.isinf(v) for v in values])] = Status.INF_INPUT
    out[np.logical_or.reduce([np.isnan(v) for v in values])] = Status.NAN_INPUT
    return out


def _chunk(core: Core, lim: dict[str, float], rows: list[int], low_speed: bool, clip: bool,
           cols: list[FloatArray], out: FloatArray, status: npt.NDArray[np.uint8],
           oor_out: npt.NDArray[np.bool_], clipped_out: npt.NDArray[np.bool_]) -> bool:
    """``_evaluate_py`` on one chunk into ``out`` (``_N_OUT`` rows) and the flags; False
    where the scalar path would raise."""
    vx, slip, alpha, fz, camber, press = cols
    check_p = lim['NOMPRES'] > 0.0
    # the input domain, as _evaluate_py tests it (NaN fails every comparison)
    p_lo, p_hi = (0.0, PRESSURE_MAX) if check_p else (-math.inf, sys.float_info.max)
    inside = ((-VX_MAX <= vx) & (vx <= VX_MAX) & (-1.0 <= slip) & (slip <= SLIP_MAX)
              & (-ALPHA_LIMIT < alpha) & (alpha < ALPHA_LIMIT) & (-math.inf < fz)
              & (fz <= FZ_MAX) & (-CAMBER_LIMIT < camber) & (camber < CAMBER_LIMIT)
              & (p_lo < press) & (press <= p_hi))
    k: npt.NDArray[np.intp] | None = None
    if not bool(inside.all()):
        rejected = ~inside
        r_vx, r_slip, r_alpha, r_fz, r_camber, r_press = (c[rejected] for c in cols)
        code = _classify(r_vx, r_slip, r_alpha, r_fz, r_camber, r_press, check_p)
        status[rejected] = code
        oor_out[rejected] = code == Status.OUT_OF_RANGE
        out[:, rejected] = _NAN
        k = np.flatnonzero(inside)
        if not k.size:
            return True
        vx, slip, alpha, fz, camber, press = (c[k] for c in cols)
    res = _valid(core, lim, rows, low_speed, clip, vx, slip, alpha, fz, camber,
                 press if check_p else None)
    if res is None:
        return False
    table, st, oor, clipped = res
    if k is None:
        out[:] = table
        status[:] = st
        oor_out[:] = oor
        clipped_out[:] = clipped
    else:
        out[:, k] = table
        status[k] = st
        oor_out[k] = oor
        clipped_out[k] = clipped
    return True


def _valid(core: Core, lim: dict[str, float], rows: list[int], low_speed: bool, clip: bool,
           vx: FloatArray, slip: FloatArray, alpha: FloatArray, fz: FloatArray,
           camber: FloatArray, press: FloatArray | None
           ) -> tuple[FloatArray, npt.NDArray[np.uint8], BoolArray, BoolArray] | None:
    """The loop body of ``_evaluate_py`` past the domain test, for samples all inside it
    (``press`` None: the file has no NOMPRES, the scalar path uses 1.0)."""
    n = vx.size
    kmin, kmax, amin, amax = lim['KPUMIN'], lim['KPUMAX'], lim['ALPMIN'], lim['ALPMAX']
    cmin, cmax, fzmin, fzmax = lim['CAMMIN'], lim['CAMMAX'], lim['FZMIN'], lim['FZMAX']
    airborne = fz <= 0.0
    inr = ((kmin <= slip) & (slip <= kmax) & (amin <= alpha) & (alpha <= amax)
           & (cmin <= camber) & (camber <= cmax) & (fzmin <= fz) & (fz <= fzmax))
    if press is not None:
        pmin, pmax = lim['PRESMIN'], lim['PRESMAX']
        inr &= (pmin <= press) & (press <= pmax)
    oor = ~airborne & ~inr
    clipped = np.zeros(n, dtype=np.bool_)
    if clip and bool(oor.any()):
        slip = np.where(oor, _clip(slip, kmin, kmax), slip)
        alpha = np.where(oor, _clip(alpha, amin, amax), alpha)
        camber = np.where(oor, _clip(camber, cmin, cmax), camber)
        fz = np.where(oor, np.where(fzmax < fz, fzmax, fz), fz)
        if press is not None:
            press = np.where(oor, _clip(press, lim['PRESMIN'], lim['PRESMAX']), press)
        clipped = oor
    vxlow = lim['VXLOW']
    avx = np.abs(vx)
    kappa, alph = slip, alpha
    rs = np.ones(n)
    if low_speed and vxlow > 0.0:
        li = np.flatnonzero(avx <= vxlow)
        if li.size:
            vl, al, avl = vx[li], alpha[li], avx[li]
            # rs = 0.5 * (1.0 - cos(pi * vx / vxlow)); kappa = slip * avx / vxlow
            arg = np.multiply(vl, math.pi)
            arg /= vxlow
            rs_l = _EXACT.cos(_ex(arg))
            rs[li] = 0.5 * (1.0 - rs_l)
            kappa = slip.copy()
            kl = slip[li] * avl
            kl /= vxlow
            kappa[li] = kl
            # ssum = avx + abs(tan(alpha) * vx); alpha * ssum / vxlow where ssum < vxlow
            ssum = _EXACT.tan(_ex(al)) * vl
            ssum = avl + np.abs(ssum)
            sm = np.asarray(ssum < vxlow)
            if bool(sm.any()):
                alph = alpha.copy()
                ar = al[sm] * np.asarray(ssum)[sm]
                ar /= vxlow
                alph[li[sm]] = ar
    fzc = np.where(fz > 0.0, fz, 0.0)
    table = np.empty((_N_OUT, n))
    # the groups: camber +0.0 / -0.0 (the scalar path's no_camber; each split by rs == 1.0)
    # and camber non-zero
    zero = camber == 0.0
    key = np.where(zero, np.signbit(camber) * 2 + (rs == 1.0), 4).astype(np.int8)
    present = np.flatnonzero(np.bincount(key, minlength=5))
    inputs = (vx, kappa, alph, fzc, slip)
    for g in present.tolist():
        idx = None if present.size == 1 else np.flatnonzero(key == g)
        sub = [x if idx is None else x[idx] for x in inputs]
        gvx, gkappa, galpha, gfz, gkin = (_scalar_or(x) for x in sub)
        if g == 4:
            gamma: Num = _scalar_or(camber if idx is None else camber[idx])
            grs: Num = _scalar_or(rs if idx is None else rs[idx])
        else:
            gamma = -0.0 if g >= 2 else 0.0
            grs = 1.0 if g % 2 else _scalar_or(rs if idx is None else rs[idx])
        gp: Num = 1.0 if press is None else _scalar_or(press if idx is None else press[idx])
        try:
            res = core(gvx, gkappa, galpha, gamma, gfz, gp, grs, gkin)
        except _RAISES:
            return None
        if idx is None:
            for i, r in enumerate(res):
                table[i] = r
        else:
            for i, r in enumerate(res):
                table[i, idx] = r
    if bool(airborne.any()):
        for i in _FORCE_IDX:
            table[i, airborne] = 0.0
    slow = (avx < (-1.0 if low_speed else vxlow)) & ~airborne
    st = np.where(slow, np.uint8(Status.SPEED_BELOW_MODEL),
                  np.where(oor, np.uint8(Status.OUT_OF_RANGE), np.uint8(Status.OK)))
    flag = oor | slow
    # the last guard: a non-finite output of a defined column makes the sample's outputs NaN
    broken = ~np.isfinite(table[rows]).all(axis=0)
    if bool(broken.any()):
        table[:, broken] = _NAN
        st[broken] = Status.NON_FINITE_RESULT
    return table, st.astype(np.uint8), flag, clipped
