"""A built-in manoeuvre for the demo: braking while cornering, four wheels, load transfer.

Kinematic, not a closed-loop vehicle simulation: the wheel states (speed, slip, slip angle,
load) follow a plausible passenger car braking in a left-hand bend, with the quasi-static
longitudinal and lateral load transfer of a rigid body. Units and signs: MODEL.md §1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

WHEELS = ('fl', 'fr', 'rl', 'rr')
GRAVITY = 9.81


@dataclass(frozen=True)
class Vehicle:
    mass: float = 1500.0          # kg
    cg_to_front: float = 1.2      # m
    cg_to_rear: float = 1.5       # m
    cg_height: float = 0.55       # m
    track: float = 1.55           # m
    front_roll_share: float = 0.55


@dataclass(frozen=True)
class Manoeuvre:
    """Wheel states on a common time base ``t`` [s]: ``states[wheel][input]`` arrays."""

    t: FloatArray
    states: dict[str, dict[str, FloatArray]]
    description: str


def _ramp(t: FloatArray, start: float, length: float) -> FloatArray:
    """0 before ``start``, 1 after ``start + length``, smooth (cosine) in between."""
    x = np.clip((t - start) / length, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def braking_in_a_turn(duration: float = 6.0, rate_hz: float = 100.0,
                      vehicle: Vehicle | None = None) -> Manoeuvre:
    """25 m/s into a 120 m left-hand bend, braking at up to 4.5 m/s² from t = 1 s; the
    front-left wheel over-brakes late in the run (slip -0.2)."""
    v = vehicle or Vehicle()
    t = np.arange(0.0, duration, 1.0 / rate_hz)
    brake = _ramp(t, 1.0, 0.8) * (1.0 - _ramp(t, duration - 0.7, 0.5))
    decel = 4.5 * brake
    speed = np.maximum(25.0 - np.cumsum(decel) / rate_hz, 2.0)
    ay = speed ** 2 / 120.0                          # left turn: acceleration to the left
    ax = -decel
    wheelbase = v.cg_to_front + v.cg_to_rear
    static = {'f': v.mass * GRAVITY * v.cg_to_rear / wheelbase / 2,
              'r': v.mass * GRAVITY * v.cg_to_front / wheelbase / 2}
    long_transfer = -v.mass * ax * v.cg_height / wheelbase / 2   # per front wheel, + braking
    lat_transfer = v.mass * ay * v.cg_height / v.track            # whole axle pair
    share = {'f': v.front_roll_share, 'r': 1.0 - v.front_roll_share}
    states: dict[str, dict[str, FloatArray]] = {}
    for wheel in WHEELS:
        axle, side = wheel[0], wheel[1]
        fz = static[axle] + (long_transfer if axle == 'f' else -long_transfer)
        fz = fz + (1.0 if side == 'r' else -1.0) * share[axle] * lat_transfer
        slip = -(0.06 if axle == 'f' else 0.035) * brake
        if wheel == 'fl':
            slip = slip - 0.14 * _ramp(t, 3.6, 0.6) * (1.0 - _ramp(t, 4.8, 0.4))
        alpha = -(0.045 if axle == 'f' else 0.035) * (ay / ay[0])
        states[wheel] = {'speed': speed.copy(), 'slip': slip, 'alpha': alpha, 'fz': fz}
    return Manoeuvre(t=t, states=states,
                     description='braking at up to 4.5 m/s^2 in a 120 m left-hand bend '
                                 'from 25 m/s; front-left over-brakes at 3.6-5.2 s')


def steering_step(duration: float = 1.0, rate_hz: float = 100.0, speed: float = 4.0,
                  step_at: float = 0.2, alpha: float = 0.03,
                  vehicle: Vehicle | None = None) -> Manoeuvre:
    """A steering step at constant low speed, no braking: every wheel's slip angle jumps
    from 0 to ``alpha`` at ``step_at`` (static loads). At low speed the relaxation length
    is travelled slowly, so the lag of ``dynamics: relaxation`` is many ticks long."""
    v = vehicle or Vehicle()
    t = np.arange(0.0, duration, 1.0 / rate_hz)
    wheelbase = v.cg_to_front + v.cg_to_rear
    static = {'f': v.mass * GRAVITY * v.cg_to_rear / wheelbase / 2,
              'r': v.mass * GRAVITY * v.cg_to_front / wheelbase / 2}
    step = np.where(t >= step_at, alpha, 0.0)
    states = {wheel: {'speed': np.full(t.size, speed), 'slip': np.zeros(t.size),
                      'alpha': step.copy(), 'fz': np.full(t.size, static[wheel[0]])}
              for wheel in WHEELS}
    return Manoeuvre(t=t, states=states,
                     description=f'steering step at {speed:g} m/s: slip angle 0 -> '
                                 f'{alpha:g} rad at t = {step_at:g} s')
