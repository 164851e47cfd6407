"""Units, sign conventions and per-sample status codes, in one place.

Everything in tyre_ros follows ``MODEL.md`` section 1:

* Axes: ISO 8855 / TYDEX "W" contact-point frame (= ROS REP-103): x forward along the wheel
  heading, y to the left, z up.
* SI units everywhere: m, m/s, rad, N, N*m. Degrees appear only at user-facing edges and are
  labelled as such.
* ``slip`` is the longitudinal slip ratio s = (Vr - Vx)/Vx (Pacejka's kappa): positive when
  driving, 0 free rolling, -1 locked wheel.
* ``alpha`` is the slip angle, tan(alpha) = Vy/|Vx|. Positive alpha gives negative Fy and, at
  small slip, positive Mz.
* ``fz`` is the vertical load, >= 0; zero or less means the wheel is off the ground. A
  published wrench carries it as force z (``wrench_fz``: the load, 0 when airborne).
* Outputs: Fx positive = traction, Fy, Mz (aligning moment) in the same frame.

Status codes are shared by every model so that the node, the CLI and the replay tool report
invalid samples the same way. Every model checks its inputs against the numeric domain below
(``VX_MAX``...) and, last, its outputs: a sample whose status is ``OK`` has finite outputs
(``docs/input_domain.md``).
"""

from __future__ import annotations

import enum
import math
from typing import Final, overload

import numpy as np
import numpy.typing as npt

#: Input names, in the order the CLI and the node use them, with their units.
INPUT_UNITS: Final[dict[str, str]] = {
    'vx': 'm/s',
    'slip': '-',
    'alpha': 'rad',
    'fz': 'N',
    'camber': 'rad',
    'pressure': 'Pa',
}

#: Output force and moment names with units.
FORCE_UNITS: Final[dict[str, str]] = {
    'fx': 'N', 'fy': 'N', 'fz': 'N', 'mx': 'N*m', 'my': 'N*m', 'mz': 'N*m',
}

#: The largest magnitude of slip angle a model accepts (exclusive), rad.
ALPHA_LIMIT: Final[float] = 0.5 * math.pi
#: The smallest slip ratio (locked wheel), inclusive.
SLIP_LOCKED: Final[float] = -1.0

# The numeric input domain every model accepts (``docs/input_domain.md``), inclusive. Beyond
# it a sample gets ``Status.INPUT_BEYOND_DOMAIN``: no tyre runs there, and the equations
# would overflow float64 (vx^4, kappa^2 vx^2, ...). Any finite fz <= 0 is a wheel off the
# ground (no lower bound).
#: The largest |vx| a model accepts, m/s.
VX_MAX: Final[float] = 1.0e3
#: The largest slip ratio a model accepts (e.g. 1000 m/s of wheel speed at 1 mm/s).
SLIP_MAX: Final[float] = 1.0e6
#: The largest vertical load a model accepts, N.
FZ_MAX: Final[float] = 1.0e7
#: The largest |camber| a model accepts (exclusive), rad.
CAMBER_LIMIT: Final[float] = 0.5 * math.pi
#: The largest inflation pressure a model accepts, Pa (Magic Formula files with NOMPRES).
PRESSURE_MAX: Final[float] = 1.0e8

#: Plausible ranges of the wheel inputs, inclusive, with their units: (low, high, unit). A
#: model accepts far more (the domain above), but no tyre on a vehicle sees a value outside
#: these; the tools warn about a mapped series that leaves them (``--map`` naming the wrong
#: field, e.g. a wheel spin in rad/s taken as the slip ratio). Non-finite values are not
#: judged here (they are invalid samples with their own status).
PLAUSIBLE_RANGES: Final[dict[str, tuple[float, float, str]]] = {
    'speed': (-150.0, 150.0, 'm/s'),
    'slip': (-5.0, 5.0, '-'),
    'alpha': (-0.5 * math.pi, 0.5 * math.pi, 'rad'),
    'fz': (0.0, 1.0e5, 'N'),
    'camber': (-0.5 * math.pi, 0.5 * math.pi, 'rad'),
}


def implausible(name: str, values: npt.ArrayLike) -> tuple[int, int, float, float] | None:
    """``(outside, finite, min, max)`` of the finite ``values`` of input ``name`` when some
    are outside ``PLAUSIBLE_RANGES[name]``; None when all are inside (or ``name`` has no
    range)."""
    bounds = PLAUSIBLE_RANGES.get(name)
    if bounds is None:
        return None
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    outside = int(np.count_nonzero((v < bounds[0]) | (v > bounds[1])))
    if not outside:
        return None
    return outside, int(v.size), float(v.min()), float(v.max())


SIGN_CONVENTION_TEXT: Final[str] = (
    'Units and signs (ISO 8855 / TYDEX-W contact frame, x forward, y left, z up; SI units):\n'
    '  vx     wheel-centre longitudinal speed [m/s]\n'
    '  slip   longitudinal slip ratio (Vr - Vx)/Vx [-]: >0 driving, 0 free rolling, '
    '-1 locked\n'
    '  alpha  slip angle, tan(alpha) = Vy/|Vx| [rad]: alpha > 0 gives Fy < 0\n'
    '  fz     vertical load [N], >= 0 (<= 0: wheel off the ground, zero forces)\n'
    '  fx, fy [N]: fx > 0 traction; mz [N*m]: aligning moment, > 0 for small alpha > 0'
)


class Status(enum.IntEnum):
    """Why a sample was (or was not) evaluated. 0 is a valid sample."""

    OK = 0
    NAN_INPUT = 1
    INF_INPUT = 2
    SLIP_BELOW_LOCKED = 3
    ALPHA_OUT_OF_RANGE = 4
    LOAD_BEYOND_MODEL = 5
    FRICTION_NOT_POSITIVE = 6
    STIFFNESS_NOT_POSITIVE = 7
    SPEED_BELOW_MODEL = 8
    OUT_OF_RANGE = 9
    INPUT_BEYOND_DOMAIN = 10
    NON_FINITE_RESULT = 11
    STEER_OUT_OF_RANGE = 12


STATUS_TEXT: Final[dict[Status, str]] = {
    Status.OK: 'ok',
    Status.NAN_INPUT: 'input is NaN',
    Status.INF_INPUT: 'input is infinite',
    Status.SLIP_BELOW_LOCKED: 'slip below -1 (faster than a locked wheel)',
    Status.ALPHA_OUT_OF_RANGE: '|alpha| >= 90 deg',
    Status.LOAD_BEYOND_MODEL: 'load beyond the model (deflection fz/Cz >= unloaded radius)',
    Status.FRICTION_NOT_POSITIVE: 'friction coefficient not positive at this load',
    Status.STIFFNESS_NOT_POSITIVE: 'tread stiffness not positive at this load',
    Status.SPEED_BELOW_MODEL: 'speed too low for the model',
    Status.OUT_OF_RANGE: 'input outside the property file ranges',
    Status.INPUT_BEYOND_DOMAIN: (
        f'input beyond the numeric domain (|vx| > {VX_MAX:g} m/s, slip > {SLIP_MAX:g}, '
        f'fz > {FZ_MAX:g} N, |camber| >= 90 deg or pressure > {PRESSURE_MAX:g} Pa)'),
    Status.NON_FINITE_RESULT: 'the model gave a non-finite result at this input',
    Status.STEER_OUT_OF_RANGE: '|steer| >= 90 deg (wheel kinematics)',
}


class Regime(enum.IntEnum):
    """Contact-patch regime of a sample (MODEL.md section 4)."""

    INVALID = -1
    AIRBORNE = 0
    ROLLING = 1
    PARTIAL_SLIDING = 2
    TOTAL_SLIDING = 3


REGIME_TEXT: Final[dict[Regime, str]] = {
    Regime.INVALID: 'invalid',
    Regime.AIRBORNE: 'airborne',
    Regime.ROLLING: 'rolling',
    Regime.PARTIAL_SLIDING: 'partial_sliding',
    Regime.TOTAL_SLIDING: 'total_sliding',
}


def status_text(code: int) -> str:
    """The human-readable reason for a status code."""
    try:
        return STATUS_TEXT[Status(int(code))]
    except ValueError:
        return f'unknown status {code}'


def regime_text(code: int) -> str:
    """The name of a regime code."""
    try:
        return REGIME_TEXT[Regime(int(code))]
    except ValueError:
        return f'unknown regime {code}'


@overload
def wrench_fz(load: float) -> float: ...
@overload
def wrench_fz(load: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...


def wrench_fz(load: float | npt.NDArray[np.float64]) -> float | npt.NDArray[np.float64]:
    """Force z of a published wrench: the vertical load, 0 when the wheel is airborne
    (``load <= 0``). A float stays a float (the node's per-message path)."""
    if isinstance(load, float):
        return load if load > 0.0 else 0.0
    return np.where(load > 0.0, load, 0.0)
