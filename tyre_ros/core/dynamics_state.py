"""Per-wheel bookkeeping of the tyre dynamics (MODEL.md section 7) for the node and the replay.

``WheelDynamics`` holds, for every wheel, the transient state of ``core.transient`` (the
transient slips kappa' and tan alpha'), the time of the wheel's last computation and a few
counters. ``evaluate`` is the one call both ``tyre_node`` and the offline replay make for a
batch of ``Sample`` objects (one computation of the node), so a replay that feeds the same
batches in the same order reproduces the node bit for bit.

Rules (``dynamics == 'relaxation'``):

* ``dt`` of a wheel is the time between its computations (``Sample.t_ns``, the node's time
  source: the system clock, or the ROS clock under ``use_sim_time``).
* A wheel *starts from steady*: its state is the steady state of the sample's inputs and
  ``dt`` is 0, so the force equals the steady force (no start-up jump). That happens at its
  first computation, at the first after a gap longer than ``input_timeout``, when time goes
  backwards (also counted in ``time_backwards``), after ``reset`` (the ``~/reset_dynamics``
  service) and after a switch from ``steady`` to ``relaxation``.
* A sample the model rejects (status != 0) or a failed call leaves the wheel's state and its
  last time as they were: the next valid computation covers the whole interval.

With ``dynamics == 'steady'`` ``evaluate`` is ``TyreModel.evaluate`` on the batch, as before.

``evaluate_series`` is ``evaluate`` called once per sample for a run of one wheel's
single-sample computations in time order (the node's ``all_inputs`` and ``any_input``
policies), in one call: the same values bit for bit (result, state, counters), without a
``Sample`` or a model call per sample. Wheels are independent: a call with several wheels
(the ``timer`` policy: the fresh wheels of a tick) gives each wheel what single-wheel calls
give, so a replay may evaluate each wheel's computations as one series, as long as the call
takes the model's scalar path: at most ``brush.SMALL_BATCH`` = ``magic_formula.
SCALAR_PATH_MAX`` = 8 samples, each wheel once (more wheels: the numpy path, other last
bits). One exception: a Magic Formula file whose scalar back end raises for one sample (a
degenerate file; ``evaluate_mf`` then falls back to numpy for the whole call) changes the
other wheels of that call in their last bits.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from .models import ModelResult, TyreModel
from .sync import Sample, input_timeout_ns

#: ``dynamics`` values: steady-state forces, or first-order relaxation over distance.
DYNAMICS_MODES: Final[tuple[str, ...]] = ('steady', 'relaxation')

_NAN: Final[float] = float('nan')


@dataclass(slots=True)
class WheelState:
    """One wheel: transient state, last computation time and counters (since start)."""

    name: str
    started: bool = False
    last_t_ns: int = 0
    slip: float = 0.0           #: kappa' [-]
    tan_alpha: float = 0.0      #: tan alpha' [-]
    steady_starts: int = 0      #: computations that started from the steady state
    time_backwards: int = 0     #: computations whose time was before the previous one
    gaps: int = 0               #: starts after a gap longer than input_timeout
    #: of the last valid relaxation computation (NaN before the first)
    sigma_x: float = _NAN
    sigma_y: float = _NAN
    alpha_transient: float = _NAN
    last_step: int = -1         #: ``TransientStatus`` of the last valid step (-1: none)


class WheelDynamics:
    """Transient state of every wheel and the evaluation of one batch (module docstring)."""

    def __init__(self, wheels: Iterable[str], mode: str = 'steady',
                 input_timeout: float = 0.5) -> None:
        self.wheels: dict[str, WheelState] = {w: WheelState(w) for w in wheels}
        self._mode = 'steady'
        self.set_mode(mode)
        self._timeout_ns = 0
        self.input_timeout = input_timeout
        self.resets = 0  #: ``reset`` calls
        #: samples ``evaluate_series`` evaluated again one by one because the Magic Formula's
        #: scalar back end raised for a run of them (a call of several wheels with such a
        #: sample takes numpy's path: the replay then evaluates its calls one by one)
        self.series_fallbacks = 0

    @property
    def mode(self) -> str:
        """``'steady'`` or ``'relaxation'``."""
        return self._mode

    def set_mode(self, mode: str) -> None:
        """Switch the dynamics; a switch to ``relaxation`` starts every wheel from steady."""
        if mode not in DYNAMICS_MODES:
            raise ValueError(f'dynamics {mode!r} is not one of {", ".join(DYNAMICS_MODES)}')
        if mode != self._mode and mode == 'relaxation':
            self._unstart()
        self._mode = mode

    @property
    def input_timeout(self) -> float:
        """A wheel whose last computation is older than this (s) starts from steady."""
        return self._timeout_ns * 1e-9

    @input_timeout.setter
    def input_timeout(self, seconds: float) -> None:
        self._timeout_ns = input_timeout_ns(seconds)  # as InputSync holds it

    def reset(self) -> int:
        """Start every wheel from the steady state at its next computation; returns the
        number of wheels."""
        self.resets += 1
        self._unstart()
        return len(self.wheels)

    def _unstart(self) -> None:
        for w in self.wheels.values():
            w.started = False

    def evaluate(self, model: TyreModel, samples: Sequence[Sample],
                 path: str = 'auto') -> ModelResult:
        """The model's result for one batch of samples (one node computation).

        Steady: ``model.evaluate`` on the batch. Relaxation: ``step_transient`` from each
        wheel's state over its own ``dt``; the result then also has ``slip_transient``,
        ``alpha_transient``, ``sigma_x`` and ``sigma_y``. Raises whatever the model raises;
        the relaxation state (deflections, last time) is then unchanged, but a wheel whose
        gap or backward clock was seen for this batch has already counted it (``gaps``,
        ``time_backwards``) and stays not started, so the next batch starts it from steady.
        """
        vx = [s.speed for s in samples]
        slip = [s.slip for s in samples]
        alpha = [s.alpha for s in samples]
        fz = [s.fz for s in samples]
        camber = [s.camber for s in samples]
        if self._mode == 'steady':
            return model.evaluate(vx=vx, slip=slip, alpha=alpha, fz=fz, camber=camber,
                                  path=path)
        transient = _transient()
        wheels = self.wheels
        timeout_ns = self._timeout_ns
        n = len(samples)
        dt = [0.0] * n
        slip0 = [0.0] * n
        tan0 = [0.0] * n
        starts: list[int] = []
        for i, s in enumerate(samples):
            w = wheels[s.wheel]
            if w.started:
                elapsed = s.t_ns - w.last_t_ns
                if elapsed < 0:
                    w.time_backwards += 1
                    w.started = False
                elif elapsed > timeout_ns:
                    w.gaps += 1
                    w.started = False
                else:
                    dt[i] = elapsed * 1e-9
                    slip0[i] = w.slip
                    tan0[i] = w.tan_alpha
            if not w.started:
                starts.append(i)
        if starts:
            steady = transient.TransientState.steady([slip[i] for i in starts],
                                                     [alpha[i] for i in starts])
            for i, k, t in zip(starts, steady.slip.tolist(), steady.tan_alpha.tolist(),
                               strict=True):
                slip0[i] = k
                tan0[i] = t
        state_in = transient.TransientState(slip=np.array(slip0), tan_alpha=np.array(tan0))
        result, state = transient.step_transient(model, state_in, dt=dt, vx=vx, slip=slip,
                                                 alpha=alpha, fz=fz, camber=camber, path=path)
        status = result.status.tolist()
        new_slip = state.slip.tolist()
        new_tan = state.tan_alpha.tolist()
        sigma_x = result.sigma_x.tolist()
        sigma_y = result.sigma_y.tolist()
        alpha_t = result.alpha_transient.tolist()
        codes = result.transient_status.tolist()
        for i, s in enumerate(samples):
            if status[i]:
                continue
            w = wheels[s.wheel]
            if not w.started:
                w.steady_starts += 1
                w.started = True
            w.last_t_ns = s.t_ns
            w.slip = new_slip[i]
            w.tan_alpha = new_tan[i]
            w.sigma_x = sigma_x[i]
            w.sigma_y = sigma_y[i]
            w.alpha_transient = alpha_t[i]
            w.last_step = codes[i]
        out: ModelResult = result
        return out

    def evaluate_series(self, model: TyreModel, wheel: str, t_ns: npt.ArrayLike,
                        speed: npt.ArrayLike, slip: npt.ArrayLike, alpha: npt.ArrayLike,
                        fz: npt.ArrayLike, camber: npt.ArrayLike = 0.0
                        ) -> tuple[dict[str, npt.NDArray[Any]], tuple[str, ...]]:
        """``evaluate(model, [Sample(wheel, t_ns[i], speed[i], ...)])`` for i = 0, 1, ...
        in one call (``dynamics == 'relaxation'`` only), as columns.

        Returns ``(columns, patch_keys)``: ``columns`` the n samples' values of
        ``{**r.columns(), **r.patch_columns(), 'mx': r.mx, 'my': r.my, 'status': r.status}``
        (the replay's columns of a result ``r``: the same keys in the same order, dtypes and
        bits as the single calls' concatenated) and ``patch_keys`` the keys of
        ``r.patch_columns()``. See ``evaluate_series_result``, which this calls.
        """
        r = self.evaluate_series_result(model, wheel, t_ns, speed, slip, alpha, fz, camber)
        patch = r.patch_columns()
        cols = {**r.columns(), **patch, 'mx': np.asarray(r.mx), 'my': np.asarray(r.my),
                'status': np.asarray(r.status)}
        return cols, tuple(patch)

    def evaluate_series_result(self, model: TyreModel, wheel: str, t_ns: npt.ArrayLike,
                               speed: npt.ArrayLike, slip: npt.ArrayLike,
                               alpha: npt.ArrayLike, fz: npt.ArrayLike,
                               camber: npt.ArrayLike = 0.0) -> Any:
        """``evaluate(model, [Sample(wheel, t_ns[i], speed[i], ...)])`` for i = 0, 1, ...
        in one call (``dynamics == 'relaxation'`` only).

        The inputs are the samples' values, 1-D of one length n (``camber`` may be a
        number); ``t_ns`` integers. Returns one ``TransientResult`` of the n samples: its
        ``columns()``, ``patch_columns()``, ``fx fy mz mx my status`` and
        ``transient_status`` are bit for bit the concatenation of the n single-sample
        results, and the wheel's state and counters after the call (``wheels[wheel]``,
        ``summary``) are those of the n calls, so a stream may call it window after window.
        Raises ``ValueError`` for a steady mode, an unknown wheel or inputs of other shapes;
        the state is then unchanged (and also if anything else raises, where single calls
        would have kept the samples before the failing one; the models do not raise for
        sample values).

        The Magic Formula's steady values are computed for many samples per back-end call,
        speculatively: its status decides whether a sample's state is kept, so a run of
        samples is evaluated assuming the status of the sample before it, and re-evaluated
        from the first sample where that was wrong. A back end that raises for a sample (a
        degenerate file, where ``evaluate_mf`` falls back to numpy for the whole call)
        re-evaluates its run sample by sample, as single calls do.
        """
        if self._mode != 'relaxation':
            raise ValueError(f'evaluate_series needs dynamics {"relaxation"!r}; it is '
                             f'{self._mode!r} (use TyreModel.evaluate)')
        w = self.wheels.get(wheel)
        if w is None:
            raise ValueError(f'wheel {wheel!r} is not one of {", ".join(self.wheels)}')
        t_arr = np.asarray(t_ns)
        if t_arr.ndim != 1 or not (t_arr.dtype.kind in 'iu' or t_arr.size == 0):
            raise ValueError(f't_ns must be a 1-D sequence of integers (ns); got '
                             f'shape {t_arr.shape} of {t_arr.dtype}')
        t_l: list[int] = t_arr.astype(np.int64).tolist()
        n = len(t_l)
        cols = [_float_list(name, value, n) for name, value in (
            ('speed', speed), ('slip', slip), ('alpha', alpha), ('fz', fz),
            ('camber', camber))]
        transient = _transient()
        entry = transient._model_sigma(model)
        carry = (w.started, w.last_t_ns, w.slip, w.tan_alpha, w.sigma_x, w.sigma_y,
                 w.alpha_transient, w.last_step, w.steady_starts, w.time_backwards, w.gaps)
        if entry.wheel is not None:
            result, carry = _series_brush(transient, entry, carry, self._timeout_ns, t_l,
                                          *cols[:4])
        else:
            result, carry, raised = _series_mf(transient, entry, carry, self._timeout_ns, t_l,
                                               *cols)
            self.series_fallbacks += raised
        (w.started, w.last_t_ns, w.slip, w.tan_alpha, w.sigma_x, w.sigma_y,
         w.alpha_transient, w.last_step, w.steady_starts, w.time_backwards, w.gaps) = carry
        return result

    def summary(self, wheel: str) -> list[tuple[str, str]]:
        """Diagnostic key/values of one wheel (floats as ``repr``)."""
        w = self.wheels[wheel]
        return [
            ('dynamics', self._mode),
            ('slip transient', repr(w.slip) if w.started else 'nan'),
            ('alpha transient [rad]', repr(w.alpha_transient) if w.started else 'nan'),
            ('sigma_x [m]', repr(w.sigma_x)),
            ('sigma_y [m]', repr(w.sigma_y)),
            ('dynamics last step', (_transient().transient_status_text(w.last_step)
                                    if w.last_step >= 0 else '')),
            ('dynamics starts from steady', str(w.steady_starts)),
            ('dynamics gaps > input_timeout', str(w.gaps)),
            ('dynamics time backwards', str(w.time_backwards)),
            ('dynamics resets (service)', str(self.resets)),
        ]


#: A wheel's state as ``evaluate_series`` carries it: started, last_t_ns, slip, tan_alpha,
#: sigma_x, sigma_y, alpha_transient, last_step, steady_starts, time_backwards, gaps
_Carry = tuple[bool, int, float, float, float, float, float, int, int, int, int]
#: Magic Formula samples per speculative back-end call: the first, and the most
_FIRST_RUN: Final[int] = 32
_LONGEST_RUN: Final[int] = 256
#: brush samples packed into the result at a time
_BLOCK: Final[int] = 512


def _float_list(name: str, value: npt.ArrayLike, n: int) -> list[float]:
    """An input of ``evaluate_series`` as n Python floats (a number is repeated)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        return [float(arr)] * n
    if arr.shape != (n,):
        raise ValueError(f'{name} must be a number or 1-D of the length of t_ns ({n}); got '
                         f'shape {arr.shape}')
    values: list[float] = arr.tolist()
    return values


def _series_brush(transient: Any, entry: Any, carry: _Carry, timeout: int, t_l: list[int],
                  v_l: list[float], s_l: list[float], a_l: list[float],
                  f_l: list[float]) -> tuple[Any, _Carry]:
    """``evaluate_series`` for the brush: ``step_transient``'s own per-wheel step
    (``entry.wheel``) sample after sample, packed once as its small path packs."""
    wheel_fn = entry.wheel
    state_value = transient._state_value
    started, last, y, ta, sxw, syw, apw, step, starts, back, gaps = carry
    n = len(t_l)
    width = transient.BRUSH_WIDTH
    table = np.empty((n, width))
    out: list[float] = []   # one block of rows (the floats of a long series, all alive at
    flags: dict[int, int] = {}   # once, would cost more than the arithmetic)
    i = -1
    for lo in range(0, n, _BLOCK):
        hi = min(n, lo + _BLOCK)
        for tn, v, s, al, f in zip(t_l[lo:hi], v_l[lo:hi], s_l[lo:hi], a_l[lo:hi],
                                   f_l[lo:hi], strict=True):
            i += 1
            # evaluate's rules: dt from the last computation, or a start from steady
            if started:
                d = tn - last
                if d < 0:
                    back += 1
                    started = False
                elif d > timeout:
                    gaps += 1
                    started = False
                else:
                    row, y1, t1, ap, sx, sy, flag = wheel_fn(y, ta, d * 1e-9, v, s, al, f)
            if not started:
                y0, t0 = state_value(s, al)
                row, y1, t1, ap, sx, sy, flag = wheel_fn(y0, t0, 0.0, v, s, al, f)
            out += row
            out += (y1, t1, ap, sx, sy)
            if flag:
                flags[i] = flag
            if not row[-1]:  # status 0: the wheel takes the new state
                if not started:
                    starts += 1
                    started = True
                last, y, ta, sxw, syw, apw, step = tn, y1, t1, sx, sy, ap, flag
        table[lo:hi] = np.fromiter(out, np.float64, (hi - lo) * width).reshape(hi - lo, width)
        out.clear()
    result = transient.brush_table_result(table, flags)[0]
    return result, (started, last, y, ta, sxw, syw, apw, int(step), starts, back, gaps)


def _series_mf(transient: Any, entry: Any, carry: _Carry, timeout: int, t_l: list[int],
               v_l: list[float], s_l: list[float], a_l: list[float], f_l: list[float],
               c_l: list[float]) -> tuple[Any, _Carry, int]:
    """``evaluate_series`` for the Magic Formula: ``step_transient``'s per-wheel step
    (``entry.pre``) sample after sample, the steady values of a run of samples in one call
    of the scalar back end (``entry.mf_rows``: row by row the values of single calls),
    assuming each sample's status is that of the sample before (it decides whether the
    wheel takes the new state); from the first sample where it was not, the run is
    evaluated again. Also returns the number of samples re-evaluated one by one because the
    back end raised for their run."""
    pre, rows, single = entry.pre, entry.mf_rows, entry.mf_eval
    join, errors = transient.mf_join, transient.MF_FALLBACK_ERRORS
    state_value = transient._state_value
    held_invalid = int(transient.TransientStatus.HELD_INVALID_INPUT)
    isfinite, atan, nan = math.isfinite, math.atan, _NAN
    pr = entry.inflpres
    started, last, y, ta, sxw, syw, apw, step, starts, back, gaps = carry
    n = len(t_l)
    values = np.empty((n, 5))  # per sample: kappa', tan alpha', alpha', sigma_x, sigma_y
    flags: dict[int, int] = {}
    parts: list[tuple[Any, int]] = []
    expect_ok = True   # the status assumed for the next samples: 0 (the wheel takes the state)
    size = _FIRST_RUN
    raised = 0
    j = 0
    while j < n or not parts:
        k = min(n, j + size)
        count = k - j
        snaps: list[tuple[Any, ...]] = []   # per sample: the wheel after the rules, (y0, t0)
        run: list[float] = []
        run_flags: list[int] = []
        eval_s: list[float] = []
        eval_a: list[float] = []
        for i in range(j, k):
            tn, s, al = t_l[i], s_l[i], a_l[i]
            d = 0.0
            if started:   # evaluate's rules: dt from the last computation, or a steady start
                elapsed = tn - last
                if elapsed < 0:
                    back += 1
                    started = False
                elif elapsed > timeout:
                    gaps += 1
                    started = False
                else:
                    d = elapsed * 1e-9
                    y0, t0 = y, ta
            if not started:
                y0, t0 = state_value(s, al)
            snaps.append((started, last, y, ta, sxw, syw, apw, step, starts, back, gaps,
                          y0, t0))
            y1, t1, ap, sx, sy, flag, es, ea = pre(y0, t0, d, v_l[i], s, al, f_l[i], c_l[i],
                                                   pr)
            run += (y1, t1, ap, sx, sy)
            run_flags.append(flag)
            eval_s.append(es)
            eval_a.append(ea)
            if expect_ok and flag != held_invalid:
                if not started:
                    starts += 1
                    started = True
                last, y, ta, sxw, syw, apw, step = tn, y1, t1, sx, sy, ap, flag
        lists = [v_l[j:k], eval_s, eval_a, f_l[j:k], c_l[j:k], [pr] * count]
        try:
            res = rows(lists)
        except errors:  # single calls fall back to numpy one by one: so here
            raised += count
            res = join([(single([[col[q]] for col in lists]), 1) for q in range(count)])
        status = res.status.tolist()
        used = count
        for q in range(count):
            if (status[q] == 0) != (expect_ok and run_flags[q] != held_invalid):
                used = q + 1  # the first wrong guess: the samples after it are redone
                (started, last, y, ta, sxw, syw, apw, step, starts, back, gaps) = snaps[q][:11]
                if not status[q]:
                    if not started:
                        starts += 1
                        started = True
                    last, step = t_l[j + q], run_flags[q]
                    y, ta, apw, sxw, syw = run[5 * q:5 * q + 5]
                expect_ok = not status[q]
                del run[5 * used:]
                break
        # a wrong guess costs the samples after it: after one, the runs start again from 1
        size = min(2 * size, _LONGEST_RUN) if used == count else 1
        fx: list[float] | None = None
        for q in range(used):
            if status[q] and run_flags[q] != held_invalid:
                # the model is the judge of its inputs (as step_transient): NaN forces for a
                # sample that passed the dynamics' checks: the state it started from is kept
                if fx is None:
                    fx = res.fx.tolist()
                if not isfinite(fx[q]):
                    run_flags[q] = held_invalid
                    y0, t0 = snaps[q][11:]
                    run[5 * q:5 * q + 5] = (y0, t0, atan(t0), nan, nan)
        for q in range(used):
            if run_flags[q]:
                flags[j + q] = run_flags[q]
        values[j:j + used] = np.fromiter(run, np.float64, 5 * used).reshape(used, 5)
        parts.append((res, used))
        j += used
    table = values.T
    codes = np.zeros(n, dtype=np.uint8)
    for i, code in flags.items():
        codes[i] = code
    result = transient.TransientResult(join(parts), table[0], table[2], table[3], table[4],
                                       codes)
    return result, (started, last, y, ta, sxw, syw, apw, int(step), starts, back, gaps), raised


_TRANSIENT: list[Any] = []


def _transient() -> Any:
    """``core.transient``, imported on first use (once; the steady path never needs it)."""
    if not _TRANSIENT:
        from . import transient
        _TRANSIENT.append(transient)
    return _TRANSIENT[0]
