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
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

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
        ``alpha_transient``, ``sigma_x`` and ``sigma_y``. Raises whatever the model raises
        (the state is then unchanged).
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



_TRANSIENT: list[Any] = []


def _transient() -> Any:
    """``core.transient``, imported on first use (once; the steady path never needs it)."""
    if not _TRANSIENT:
        from . import transient
        _TRANSIENT.append(transient)
    return _TRANSIENT[0]
