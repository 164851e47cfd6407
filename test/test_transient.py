"""Tyre dynamics (core.transient): closed-form step and frequency responses, exactness of the
discretisation, limits, invalid input, and the relaxation lengths of both models against
MFeval, closed forms and finite differences."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tyre_ros.core import Status, TyreModelError, evaluate_brush, evaluate_mf
from tyre_ros.core.models import TyreModel
from tyre_ros.core.params import BrushParams
from tyre_ros.core.tir import TirTyre, load_tir, parse_tir
from tyre_ros.core.transient import (
    TRANSIENT_FIELDS,
    TransientState,
    TransientStatus,
    brush_slip_stiffness,
    relaxation_lengths,
    step_transient,
)

REPO = Path(__file__).resolve().parents[1]
REFDATA = REPO.parent / 'shared' / 'refdata'
MFEVAL_DIR = REFDATA / 'mfeval'
CONFIG_TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
P = BrushParams()
FZ = 4000.0


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f'reference data not available: {path}')
    return path


def _a(p: BrushParams, fz: float) -> float:
    """Contact half-length, MODEL.md eq. (5), written independently of the core."""
    dz = fz / p.vertical_stiffness
    return math.sqrt(p.unloaded_radius ** 2 - (p.unloaded_radius - dz) ** 2)


@pytest.fixture(scope='module')
def book() -> TirTyre:
    return load_tir(CONFIG_TIR)


@pytest.fixture(scope='module')
def mf(book: TirTyre) -> TyreModel:
    return TyreModel('magic_formula', BrushParams(), book)


@pytest.fixture(scope='module')
def brush() -> TyreModel:
    return TyreModel('brush', P)


def _run(model: TyreModel, state: TransientState, steps: int, **inputs: object
         ) -> list[tuple[object, TransientState]]:
    out = []
    for _ in range(steps):
        result, state = step_transient(model, state, **inputs)  # type: ignore[arg-type]
        out.append((result, state))
    return out


# -- exact discretisation at constant sigma --------------------------------------------------

def test_step_response_at_constant_sigma(mf: TyreModel) -> None:
    """Magic Formula (sigma depends on load, not on slip: constant here)."""
    kappa, alpha, vx, dt = 0.05, 0.03, 15.0, 1e-3
    sig = evaluate_mf(mf.tyre, vx=vx, slip=kappa, alpha=alpha, fz=FZ)
    sx, sy = float(sig.sigma_x), float(sig.sigma_y)
    assert 0.1 < sx < 1.0 and 0.1 < sy < 1.0
    state = TransientState.rest(1)
    for n in range(1, 301):
        result, state = step_transient(mf, state, dt=[dt], vx=[vx], slip=[kappa],
                                       alpha=[alpha], fz=[FZ])
        x = vx * dt * n
        assert abs(state.slip[0] - kappa * (1.0 - math.exp(-x / sx))) <= 1e-12
        assert abs(state.tan_alpha[0] - math.tan(alpha) * (1.0 - math.exp(-x / sy))) <= 1e-12
        assert result.sigma_x[0] == sx and result.sigma_y[0] == sy
        # the forces are the steady model at the transient slips, bit for bit
        steady = mf.evaluate(vx=[vx], slip=[float(state.slip[0])],
                             alpha=[math.atan(float(state.tan_alpha[0]))], fz=[FZ])
        for name in ('fx', 'fy', 'mz', 'mx', 'my'):
            assert getattr(result, name)[0] == getattr(steady, name)[0], name
        assert result.slip_transient[0] == state.slip[0]
        assert result.alpha_transient[0] == math.atan(state.tan_alpha[0])
    assert 0.9 < state.slip[0] / kappa < 1.0  # 4.5 m of travel: not yet steady


def test_step_response_brush_in_total_sliding(brush: TyreModel) -> None:
    """In total sliding the brush slope is negative (friction falls with sliding speed), so
    sigma is the floor a, constant: the closed form holds from one sliding slip to another."""
    k0, k1, vx, dt = 0.5, 0.8, 10.0, 2e-3
    a = _a(P, FZ)
    state = TransientState.steady([k0], [0.0])
    for n in range(1, 201):
        result, state = step_transient(brush, state, dt=dt, vx=vx, slip=[k1], alpha=[0.0],
                                       fz=[FZ])
        assert result.sigma_x[0] == pytest.approx(a, rel=1e-12)
        assert result.regime[0] == 3  # total sliding
        x = vx * dt * n
        assert abs(state.slip[0] - (k1 + (k0 - k1) * math.exp(-x / a))) <= 1e-12
        steady = evaluate_brush(P, vx=[vx], slip=[float(state.slip[0])], alpha=[0.0],
                                fz=[FZ])
        assert result.fx[0] == steady.fx[0]


@pytest.mark.parametrize('kind', ['magic_formula', 'brush_sliding'])
def test_step_size_independence(kind: str, mf: TyreModel, brush: TyreModel) -> None:
    """The same held inputs at 1 kHz and at 50 Hz give the same state at common times (the
    update is exact for held inputs). At constant sigma: the MF (sigma independent of slip)
    and the brush in total sliding (sigma = a)."""
    if kind == 'magic_formula':
        model, start, inputs = mf, TransientState.rest(2), {
            'vx': [20.0, -12.0], 'slip': [0.08, -0.2], 'alpha': [0.05, -0.1],
            'fz': [4000.0, 6000.0]}
    else:
        model, start, inputs = brush, TransientState.steady([0.4, -0.5], [0.3, -0.4]), {
            'vx': [20.0, 12.0], 'slip': [0.7, -0.8], 'alpha': [0.5, -0.6],
            'fz': [4000.0, 3000.0]}
    fine, coarse = start, start
    for step in range(1, 1001):
        fr, fine = step_transient(model, fine, dt=1e-3, **inputs)  # type: ignore[arg-type]
        if step % 20 == 0:
            cr, coarse = step_transient(model, coarse, dt=0.02,
                                        **inputs)  # type: ignore[arg-type]
            np.testing.assert_allclose(fine.slip, coarse.slip, rtol=0, atol=1e-12)
            np.testing.assert_allclose(fine.tan_alpha, coarse.tan_alpha, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(fr.sigma_x, cr.sigma_x)
    assert np.all(np.abs(fine.slip - np.array(inputs['slip'])) < 1e-6)


@pytest.mark.parametrize('kind', ['brush', 'magic_formula'])
@pytest.mark.parametrize('slips', [(0.01, 0.01), (-0.008, -0.012), (0.3, 0.2), (-0.6, 0.4)])
def test_long_time_limit(kind: str, slips: tuple[float, float], mf: TyreModel,
                         brush: TyreModel) -> None:
    """After 20 sigma of travel the forces equal the steady model to 1e-9 Fz."""
    model = brush if kind == 'brush' else mf
    kappa, alpha = slips
    vx, dt = 15.0, 2e-3
    state = TransientState.rest(1)
    travelled, longest = 0.0, 0.0
    while True:
        result, state = step_transient(model, state, dt=[dt], vx=[vx], slip=[kappa],
                                       alpha=[alpha], fz=[FZ])
        longest = max(longest, float(result.sigma_x[0]), float(result.sigma_y[0]))
        travelled += vx * dt
        if travelled >= 20.0 * longest:
            break
    steady = model.evaluate(vx=[vx], slip=[kappa], alpha=[alpha], fz=[FZ])
    for name in ('fx', 'fy', 'mz'):
        assert abs(getattr(result, name)[0] - getattr(steady, name)[0]) <= 1e-9 * FZ, name
    assert abs(steady.fx[0]) > 0.1 * FZ or abs(steady.fy[0]) > 0.1 * FZ  # not trivial


def _sine_response(model: TyreModel, sigma: float, amplitude: float) -> tuple[float, float]:
    """Amplitude ratio and phase (deg) of tan(alpha') for tan(alpha) = A sin(w t) at
    w = Vx/sigma; the input of each step is held at its mid-step value."""
    vx, periods, per_period = 20.0, 12, 2000
    omega = vx / sigma
    dt = 2.0 * math.pi / omega / per_period
    state = TransientState.rest(1)
    times, values = [], []
    for n in range(1, periods * per_period + 1):
        target = amplitude * math.sin(omega * (n - 0.5) * dt)
        result, state = step_transient(model, state, dt=[dt], vx=[vx], slip=[0.0],
                                       alpha=[math.atan(target)], fz=[FZ])
        if n > 6 * per_period:   # after 6 periods (38 sigma) the start has died out
            times.append(n * dt)
            values.append(float(state.tan_alpha[0]))
    t = np.array(times)
    basis = np.column_stack([np.sin(omega * t), np.cos(omega * t)])
    (a, b), *_ = np.linalg.lstsq(basis, np.array(values), rcond=None)
    return math.hypot(a, b) / amplitude, math.degrees(math.atan2(b, a))


def test_frequency_response_magic_formula(mf: TyreModel) -> None:
    sigma = float(evaluate_mf(mf.tyre, vx=20.0, fz=FZ).sigma_y)
    ratio, phase = _sine_response(mf, sigma, 0.02)
    assert ratio == pytest.approx(1.0 / math.sqrt(2.0), rel=0.01)
    assert phase == pytest.approx(-45.0, rel=0.01)


def test_frequency_response_brush_small_amplitude(brush: TyreModel) -> None:
    """At 1e-4 rad the brush sigma stays within 0.2 % of its zero-slip value."""
    cpy = P.cpy0 + P.cpy_load_gradient * (FZ - P.cpy_reference_load)
    sigma = 2.0 * cpy * _a(P, FZ) ** 2 / P.carcass_stiffness_y
    ratio, phase = _sine_response(brush, sigma, 1e-4)
    assert ratio == pytest.approx(1.0 / math.sqrt(2.0), rel=0.01)
    assert phase == pytest.approx(-45.0, rel=0.01)


# -- held states and invalid input -------------------------------------------------------------

MOVING = {'vx': [20.0, 20.0, 20.0], 'slip': [0.05, -0.03, 0.1],
          'alpha': [0.02, -0.05, 0.0], 'fz': [4000.0, 3500.0, 4500.0]}


def _moving_state(model: TyreModel) -> TransientState:
    _, state = step_transient(model, TransientState.rest(3), dt=0.01, **MOVING)
    assert np.all(state.slip != 0.0)
    return state


@pytest.mark.parametrize('kind', ['brush', 'magic_formula'])
@pytest.mark.parametrize('dt, vx, flag', [
    (0.0, 20.0, TransientStatus.HELD_DT_ZERO),
    (0.01, 0.0, TransientStatus.HELD_STANDSTILL),
    (-0.01, 20.0, TransientStatus.HELD_NEGATIVE_DT),
    (math.nan, 20.0, TransientStatus.HELD_DT_NOT_FINITE),
    (math.inf, 20.0, TransientStatus.HELD_DT_NOT_FINITE),
    (-math.inf, 20.0, TransientStatus.HELD_DT_NOT_FINITE),
])
def test_state_kept(kind: str, dt: float, vx: float, flag: TransientStatus, mf: TyreModel,
                    brush: TyreModel) -> None:
    """Standstill, dt = 0 and a bad dt keep the state; the forces are the steady model at the
    kept state (finite, status from the model), the flag says why; other wheels move on."""
    model = brush if kind == 'brush' else mf
    state = _moving_state(model)
    inputs = {k: list(v) for k, v in MOVING.items()}
    inputs['vx'][1] = vx
    result, new = step_transient(model, state, dt=[0.01, dt, 0.01], **inputs)
    assert new.slip[1] == state.slip[1] and new.tan_alpha[1] == state.tan_alpha[1]
    assert new.slip[0] != state.slip[0] and new.slip[2] != state.slip[2]
    assert result.transient_status.tolist() == [0, flag, 0]
    assert result.status[1] == Status.OK
    steady = model.evaluate(vx=[vx], slip=[float(state.slip[1])],
                            alpha=[math.atan(float(state.tan_alpha[1]))], fz=[3500.0])
    assert result.fx[1] == steady.fx[0] and result.fy[1] == steady.fy[0]
    assert np.all(np.isfinite([result.fx, result.fy, result.mz, result.sigma_x,
                               result.sigma_y]))
    assert 'state kept' in result.transient_reasons()[1]


BAD = [('vx', math.nan, Status.NAN_INPUT), ('slip', math.nan, Status.NAN_INPUT),
       ('alpha', math.inf, Status.INF_INPUT), ('fz', -math.inf, Status.INF_INPUT),
       ('slip', -1.5, Status.SLIP_BELOW_LOCKED), ('alpha', 1.6, Status.ALPHA_OUT_OF_RANGE)]


@pytest.mark.parametrize('kind', ['brush', 'magic_formula'])
@pytest.mark.parametrize('key, value, code', BAD)
def test_invalid_input_keeps_state(kind: str, key: str, value: float, code: Status,
                                   mf: TyreModel, brush: TyreModel) -> None:
    model = brush if kind == 'brush' else mf
    state = _moving_state(model)
    inputs = {k: list(v) for k, v in MOVING.items()}
    inputs[key][1] = value
    result, new = step_transient(model, state, dt=0.01, **inputs)
    good, _ = step_transient(model, state, dt=0.01, **MOVING)
    assert new.slip[1] == state.slip[1] and new.tan_alpha[1] == state.tan_alpha[1]
    assert result.status[1] == code
    assert result.transient_status[1] == TransientStatus.HELD_INVALID_INPUT
    assert math.isnan(result.fx[1]) and math.isnan(result.sigma_x[1])
    # the other wheels are not affected, bit for bit
    for i in (0, 2):
        assert result.fx[i] == good.fx[i] and new.slip[i] == good.slip_transient[i]
    assert np.all(np.isfinite(new.slip)) and np.all(np.isfinite(new.tan_alpha))


def test_invalid_camber_and_pressure_magic_formula(mf: TyreModel) -> None:
    state = _moving_state(mf)
    for camber, pressure, code in ((math.nan, 2.2e5, Status.NAN_INPUT),
                                   (0.0, math.inf, Status.INF_INPUT),
                                   (0.0, -1.0, Status.OUT_OF_RANGE)):
        result, new = step_transient(mf, state, dt=0.01, **MOVING, camber=[0.0, camber, 0.0],
                                     pressure=[2.2e5, pressure, 2.2e5])
        assert result.status[1] == code
        assert result.transient_status[1] == TransientStatus.HELD_INVALID_INPUT
        assert new.slip[1] == state.slip[1]
        assert result.transient_status[0] == TransientStatus.UPDATED


def test_brush_load_beyond_model_keeps_state(brush: TyreModel) -> None:
    state = _moving_state(brush)
    inputs = {k: list(v) for k, v in MOVING.items()}
    inputs['fz'][1] = 1.01 * P.vertical_stiffness * P.unloaded_radius
    result, new = step_transient(brush, state, dt=0.01, **inputs)
    assert result.status[1] == Status.LOAD_BEYOND_MODEL
    assert result.transient_status[1] == TransientStatus.HELD_INVALID_INPUT
    assert new.slip[1] == state.slip[1]


def test_the_model_judges_its_own_domain(brush: TyreModel) -> None:
    """A wheel the model rejects beyond the checks of the dynamics (here a speed beyond the
    brush's numeric domain) keeps its state and reports the model's status."""
    state = _moving_state(brush)
    inputs = {k: list(v) for k, v in MOVING.items()}
    inputs['vx'][1] = 1e6
    steady = brush.evaluate(vx=[1e6], slip=[0.05], alpha=[0.0], fz=[FZ])
    if steady.status[0] == Status.OK:
        pytest.skip('this brush model accepts vx = 1e6 m/s')
    result, new = step_transient(brush, state, dt=0.01, **inputs)
    assert result.status[1] == steady.status[0]
    assert result.transient_status[1] == TransientStatus.HELD_INVALID_INPUT
    assert new.slip[1] == state.slip[1] and new.tan_alpha[1] == state.tan_alpha[1]
    assert math.isnan(result.sigma_x[1])
    sx, _ = relaxation_lengths(brush, vx=1e6, slip=0.05, alpha=0.0, fz=FZ)
    assert math.isnan(sx)


def test_airborne_relaxes_at_once(brush: TyreModel, mf: TyreModel) -> None:
    """Fz <= 0: no contact, sigma = 0, the state follows the inputs; zero forces."""
    for model in (brush, mf):
        result, new = step_transient(model, TransientState.rest(1), dt=[0.01], vx=[20.0],
                                     slip=[0.1], alpha=[0.1], fz=[0.0])
        assert result.sigma_x[0] == 0.0 and result.sigma_y[0] == 0.0
        assert new.slip[0] == 0.1 and new.tan_alpha[0] == math.tan(0.1)
        assert result.fx[0] == 0.0 and result.status[0] == Status.OK


def test_steady_state_constructor() -> None:
    state = TransientState.steady([0.1, math.nan, -2.0, 0.0, -1.0],
                                  [0.2, 0.1, math.inf, 1.6, -0.3])
    assert state.slip.tolist() == [0.1, 0.0, 0.0, 0.0, -1.0]
    assert state.tan_alpha.tolist() == [math.tan(0.2), math.tan(0.1), 0.0, 0.0,
                                        math.tan(-0.3)]
    rest = TransientState.rest(3)
    assert rest.slip.tolist() == [0.0] * 3 and rest.tan_alpha.tolist() == [0.0] * 3
    scalar = TransientState.steady(0.1, 0.2)
    assert scalar.slip.shape == ()


values = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(-2.0, 2.0), st.sampled_from([0.0, -1.0, 1e300, -0.0]))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(values, values, values, values, values), min_size=1, max_size=6),
       st.sampled_from(['brush', 'magic_formula']))
def test_never_nan_in_the_state(steps: list[tuple[float, ...]], kind: str) -> None:
    model = (TyreModel('brush', P) if kind == 'brush'
             else TyreModel('magic_formula', P, load_tir(CONFIG_TIR)))
    state = TransientState.rest(1)
    for dt, vx, slip, alpha, fz in steps:
        result, state = step_transient(model, state, dt=[dt], vx=[vx], slip=[slip],
                                       alpha=[alpha], fz=[abs(fz) * 5000.0])
        assert math.isfinite(state.slip[0]) and state.slip[0] >= -1.0
        assert math.isfinite(state.tan_alpha[0])
        if result.transient_status[0] != TransientStatus.HELD_INVALID_INPUT:
            assert math.isfinite(result.sigma_x[0]) and math.isfinite(result.sigma_y[0])
            if result.status[0] == Status.OK:
                assert math.isfinite(result.fx[0]) and math.isfinite(result.fy[0])


# -- relaxation lengths -------------------------------------------------------------------------

def _mfeval_reference() -> dict[str, np.ndarray]:
    with _need(MFEVAL_DIR / 'mf61_mfeval_reference.csv').open(newline='') as handle:
        rows = [row for row in csv.reader(handle) if row and not row[0].startswith('#')]
    header, body = rows[0], rows[1:]
    return {name: np.array([float(row[i]) for row in body])
            for i, name in enumerate(header) if i > 0}


def test_mf_sigma_is_mfeval(mf: TyreModel) -> None:
    """step_transient reports MFeval's sigmax/sigmay (to 1e-9) and exactly the model's own
    sigma columns, at the 118 MFeval points."""
    tyre = load_tir(_need(MFEVAL_DIR / 'MagicFormula61_Parameters.tir'))
    model = TyreModel('magic_formula', BrushParams(), tyre)
    ref = _mfeval_reference()
    n = len(ref['fz'])
    assert n == 118
    inputs = {'vx': ref['vx'], 'slip': ref['kappa'], 'alpha': ref['alpha'], 'fz': ref['fz'],
              'camber': ref['gamma'], 'pressure': ref['pressure']}
    result, _ = step_transient(model, TransientState.steady(ref['kappa'], ref['alpha']),
                               dt=0.0, **inputs)
    np.testing.assert_allclose(result.sigma_x, ref['sigmax'], rtol=1e-9)
    np.testing.assert_allclose(result.sigma_y, ref['sigmay'], rtol=1e-9)
    own = evaluate_mf(tyre, **inputs, path='scalar')
    np.testing.assert_array_equal(result.sigma_x, own.sigma_x)
    np.testing.assert_array_equal(result.sigma_y, own.sigma_y)
    assert np.all(result.transient_status == TransientStatus.HELD_DT_ZERO)
    sx, sy = relaxation_lengths(model, **inputs)
    np.testing.assert_array_equal(sx, own.sigma_x)
    np.testing.assert_array_equal(sy, own.sigma_y)


def _tir_files() -> list[Path]:
    files = [CONFIG_TIR, MFEVAL_DIR / 'MagicFormula61_Parameters.tir']
    files += sorted((REFDATA / 'tir').glob('*.tir'))
    return [f for f in files if f.exists()]


@pytest.mark.parametrize('path', _tir_files(), ids=lambda p: p.name)
def test_mf_sigma_equals_model_columns_over_a_grid(path: Path) -> None:
    """The sigma of the dynamics is bit for bit evaluate_mf's over load, camber, pressure
    (MF 5.2 PTX/PTY, MF 6.1/6.2 Kxk/Cx, Kya/Cy files)."""
    tyre = load_tir(path)
    model = TyreModel('magic_formula', BrushParams(), tyre)
    fz, camber, press = np.meshgrid(tyre['FNOMIN'] * np.array([0.0, 0.1, 0.5, 1.0, 1.7, 2.5]),
                                    [-0.1, 0.0, 0.05], [1.5e5, 2.2e5, 3.0e5], indexing='ij')
    kw = {'vx': 15.0, 'slip': 0.03, 'alpha': -0.05, 'fz': fz.ravel(),
          'camber': camber.ravel(), 'pressure': press.ravel()}
    own = evaluate_mf(tyre, **kw, path='scalar')  # type: ignore[arg-type]
    assert np.all(np.isfinite(own.sigma_x)) and np.all(np.isfinite(own.sigma_y))
    sx, sy = relaxation_lengths(model, **kw)  # type: ignore[arg-type]
    np.testing.assert_array_equal(sx, own.sigma_x)
    np.testing.assert_array_equal(sy, own.sigma_y)
    sx0, _ = relaxation_lengths(model, vx=15.0, slip=0.0, alpha=0.0, fz=fz.ravel(),
                                camber=camber.ravel(), pressure=press.ravel())
    np.testing.assert_array_equal(sx0, sx)  # no slip dependence


def test_mf_file_without_relaxation_data_falls_back_to_steady(book: TirTyre) -> None:
    text = CONFIG_TIR.read_text()
    text = '\n'.join(line for line in text.splitlines()
                     if not line.startswith(('LONGITUDINAL_STIFFNESS', 'LATERAL_STIFFNESS')))
    tyre = parse_tir(text)
    model = TyreModel('magic_formula', BrushParams(), tyre)
    inputs = {'vx': [20.0], 'slip': [0.05], 'alpha': [0.03], 'fz': [FZ]}
    assert math.isnan(float(evaluate_mf(tyre, vx=20.0, fz=FZ).sigma_x))
    result, state = step_transient(model, TransientState.rest(1), dt=[0.01], **inputs)
    assert result.sigma_x[0] == 0.0 and result.sigma_y[0] == 0.0
    assert result.transient_status[0] == TransientStatus.STEADY_NO_RELAXATION
    assert 'no relaxation data' in result.transient_reasons()[0]
    assert state.slip[0] == 0.05 and state.tan_alpha[0] == math.tan(0.03)
    steady = model.evaluate(vx=[20.0], slip=[0.05], alpha=[math.atan(math.tan(0.03))],
                            fz=[FZ])
    assert result.fx[0] == steady.fx[0] and math.isfinite(result.fx[0])
    assert result.columns()['sigma_x'][0] == 0.0


@pytest.mark.parametrize('fz', [300.0, 2000.0, 4000.0, 7000.0, 12000.0])
@pytest.mark.parametrize('cx, cy', [(4.0e5, 1.0e5), (2.0e4, 1.5e4), (1.0e7, 5.0e6)])
def test_brush_sigma_at_zero_slip_closed_form(fz: float, cx: float, cy: float) -> None:
    """sigma = max(2 Cp a^2 / C, a) at zero slip (MODEL.md section 7); the last stiffnesses
    are so high that the floor a applies."""
    p = BrushParams(carcass_stiffness_x=cx, carcass_stiffness_y=cy)
    model = TyreModel('brush', p)
    a = _a(p, fz)
    cpy = p.cpy0 + p.cpy_load_gradient * (fz - p.cpy_reference_load)
    result, _ = step_transient(model, TransientState.rest(1), dt=[0.01], vx=[20.0],
                               slip=[0.1], alpha=[0.1], fz=[fz])
    assert result.sigma_x[0] == pytest.approx(max(2.0 * p.cpx * a * a / cx, a), rel=1e-12)
    assert result.sigma_y[0] == pytest.approx(max(2.0 * cpy * a * a / cy, a), rel=1e-12)
    assert result.contact_half_length[0] == pytest.approx(a, rel=1e-12)
    kx, ky, a_core = brush_slip_stiffness(p, 20.0, 0.0, 0.0, fz) or (0.0, 0.0, 0.0)
    assert kx == pytest.approx(2.0 * p.cpx * a * a, rel=1e-12)
    assert ky == pytest.approx(2.0 * cpy * a * a, rel=1e-12)


@pytest.mark.parametrize('s, ta', [(0.0, 7.7e-309), (1e-307, 1e-307), (-3e-320, 0.0),
                                   (1e-200, -1e-200)])
def test_brush_sigma_at_subnormal_slips_is_the_zero_slip_limit(s: float, ta: float) -> None:
    """A state decaying to 0 passes through subnormal slips, where 1/|slip| overflows: the
    slopes are the zero-slip closed form there, not NaN (which would hold the state)."""
    a = _a(P, FZ)
    cpy = P.cpy0 + P.cpy_load_gradient * (FZ - P.cpy_reference_load)
    kx, ky, _ = brush_slip_stiffness(P, 20.0, s, ta, FZ) or (math.nan, math.nan, 0.0)
    assert kx == pytest.approx(2.0 * P.cpx * a * a, rel=1e-12)
    assert ky == pytest.approx(2.0 * cpy * a * a, rel=1e-12)


def test_brush_state_decaying_to_zero_never_sticks(brush: TyreModel) -> None:
    """After a steering step back to exactly 0, tan alpha' decays through the subnormals to 0
    (about 25 s at 20 m/s): every step updates, and a new step of alpha is followed."""
    state = TransientState.steady([0.0], [0.05])
    for _ in range(15000):
        result, state = step_transient(brush, state, dt=[2e-3], vx=[20.0], slip=[0.0],
                                       alpha=[0.0], fz=[FZ])
        assert result.transient_status[0] == TransientStatus.UPDATED
    assert abs(state.tan_alpha[0]) < 1e-300
    result, state = step_transient(brush, state, dt=[2e-3], vx=[20.0], slip=[0.0],
                                   alpha=[0.1], fz=[FZ])
    assert result.transient_status[0] == TransientStatus.UPDATED and state.tan_alpha[0] > 1e-3


def test_brush_sigma_falls_with_saturation_and_grows_with_load() -> None:
    model = TyreModel('brush', P)
    a = _a(P, FZ)
    slips = np.array([0.0, 0.01, 0.02, 0.03, 0.04])
    sx, _ = relaxation_lengths(model, vx=20.0, slip=slips, alpha=0.0, fz=FZ)
    assert np.all(np.diff(sx) < 0.0) and sx[-1] > a
    _, sy = relaxation_lengths(model, vx=20.0, slip=0.0, alpha=slips, fz=FZ)
    assert np.all(np.diff(sy) < 0.0) and sy[-1] > a
    # saturated (total sliding): the floor, the half contact length
    sx_sat, sy_sat = relaxation_lengths(model, vx=20.0, slip=0.5, alpha=0.5, fz=FZ)
    assert sx_sat == pytest.approx(_a(P, FZ), rel=1e-12)
    assert sy_sat == pytest.approx(_a(P, FZ), rel=1e-12)
    loads = np.array([500.0, 1000.0, 2000.0, 4000.0, 6000.0, 8000.0])
    for slip, alpha in ((0.0, 0.0), (0.03, 0.0), (0.0, 0.03)):
        sx, sy = relaxation_lengths(model, vx=20.0, slip=slip, alpha=alpha, fz=loads)
        assert np.all(np.diff(sx) > 0.0) and np.all(np.diff(sy) > 0.0), (slip, alpha)


def test_brush_slip_stiffness_is_the_slope_of_the_steady_force() -> None:
    """Closed-form derivatives against central differences of evaluate_brush, over random
    parameters and points away from the start of total sliding (a kink)."""
    rng = np.random.default_rng(8)
    checked = 0
    for _ in range(400):
        p = BrushParams(cpx=10 ** rng.uniform(5.5, 7.0), cpy0=10 ** rng.uniform(5.5, 7.0),
                        mu_x0=rng.uniform(0.5, 1.5), mu_y0=rng.uniform(0.5, 1.5),
                        mu_speed_decay=rng.uniform(0.0, 0.05))
        vx, fz = rng.uniform(-30.0, 30.0), rng.uniform(500.0, 8000.0)
        s, ta = rng.uniform(-0.4, 0.6), math.tan(rng.uniform(-0.4, 0.4))
        k = brush_slip_stiffness(p, vx, s, ta, fz)
        if k is None:  # the model cannot take this load either
            res = evaluate_brush(p, vx=vx, slip=s, alpha=math.atan(ta), fz=fz)
            assert int(res.status) != Status.OK
            continue
        h = 1e-6
        pts = evaluate_brush(p, vx=vx, slip=[s + h, s - h, s, s],
                             alpha=[math.atan(ta)] * 2 + [math.atan(ta + h),
                                                          math.atan(ta - h)],
                             fz=fz, path='scalar')
        if len(set(pts.regime.tolist())) > 1:
            continue  # straddles the kink
        kx = (pts.fx[0] - pts.fx[1]) / (2.0 * h)
        ky = -(pts.fy[2] - pts.fy[3]) / (2.0 * h)
        scale = 2.0 * max(p.cpx, p.cpy0) * _a(p, fz) ** 2
        assert abs(kx - k[0]) <= 1e-6 * scale and abs(ky - k[1]) <= 1e-6 * scale
        checked += 1
    assert checked > 300


# -- result interface and determinism ----------------------------------------------------------

@pytest.mark.parametrize('kind', ['brush', 'magic_formula'])
def test_result_forwards_the_steady_result(kind: str, mf: TyreModel,
                                           brush: TyreModel) -> None:
    model = brush if kind == 'brush' else mf
    result, _ = step_transient(model, _moving_state(model), dt=0.01, **MOVING)
    steady = result.steady
    cols, steady_cols = result.columns(), steady.columns()
    assert list(cols) == list(steady_cols) + [
        f for f in TRANSIENT_FIELDS if f not in steady_cols]
    patch = result.patch_columns()
    assert set(patch) == set(steady.patch_columns()) | set(TRANSIENT_FIELDS)
    for name in TRANSIENT_FIELDS:
        assert cols[name] is getattr(result, name) and patch[name] is getattr(result, name)
        assert cols[name].shape == (3,)
    for name in steady_cols:
        if name not in TRANSIENT_FIELDS:
            assert getattr(result, name) is getattr(steady, name)
    for name in ('fx', 'fy', 'mz', 'status'):
        assert getattr(result, name) is getattr(steady, name)
    for name in ('mx', 'my'):  # the brush computes these on access
        np.testing.assert_array_equal(getattr(result, name), getattr(steady, name))
    if kind == 'brush':
        assert result.reasons() == ['ok'] * 3
    with pytest.raises(AttributeError):
        result.no_such_field  # noqa: B018
    assert 'fx' in dir(result) and 'sigma_x' in dir(result)
    assert 'slip_transient=' in repr(result)


@pytest.mark.parametrize('kind', ['brush', 'magic_formula'])
def test_bits_do_not_depend_on_the_batch(kind: str, mf: TyreModel, brush: TyreModel) -> None:
    """path='scalar': a wheel gives the same bits alone, in a 4-wheel call and in a batch of
    20 (the replay relies on it)."""
    model = brush if kind == 'brush' else mf
    rng = np.random.default_rng(3)
    n = 20
    state = TransientState.steady(rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n))
    inputs = {'dt': rng.uniform(0.0, 0.02, n), 'vx': rng.uniform(-30, 30, n),
              'slip': rng.uniform(-0.3, 0.3, n), 'alpha': rng.uniform(-0.3, 0.3, n),
              'fz': rng.uniform(500, 8000, n)}
    big, big_state = step_transient(model, state, **inputs, path='scalar')
    for lo, hi in ((0, 1), (4, 8), (7, 8), (8, 20)):
        sub = TransientState(state.slip[lo:hi].tolist(), state.tan_alpha[lo:hi].tolist())
        part, part_state = step_transient(
            model, sub, **{k: v[lo:hi].tolist() for k, v in inputs.items()}, path='scalar')
        for name in ('fx', 'fy', 'mz', 'sigma_x', 'sigma_y', 'slip_transient'):
            assert getattr(part, name).tobytes() == getattr(big, name)[lo:hi].tobytes(), name
        assert part_state.tan_alpha.tobytes() == big_state.tan_alpha[lo:hi].tobytes()


def test_shapes_and_broadcasting(brush: TyreModel) -> None:
    result, state = step_transient(brush, TransientState.rest(3), dt=0.01, vx=20.0,
                                   slip=[0.01, 0.02, 0.03], alpha=0.0, fz=FZ)
    assert result.fx.shape == state.slip.shape == (3,)
    result0, state0 = step_transient(brush, TransientState.steady(0.0, 0.0), dt=0.01,
                                     vx=20.0, slip=0.02, alpha=0.01, fz=FZ)
    assert result0.fx.shape == state0.slip.shape == result0.sigma_x.shape == ()
    assert float(state0.slip) == float(result.slip_transient[1])
    grid, _ = step_transient(brush, TransientState.rest(4).__class__(
        np.zeros((2, 2)), np.zeros((2, 2))), dt=0.01, vx=20.0,
        slip=np.full((2, 2), 0.02), alpha=0.01, fz=FZ)
    assert grid.fx.shape == (2, 2) and grid.fx[0, 0] == result0.fx
    with pytest.raises(TyreModelError, match='broadcast'):
        step_transient(brush, TransientState.rest(3), dt=0.01, vx=[20.0, 20.0], slip=0.0,
                       alpha=0.0, fz=FZ)
    with pytest.raises(ValueError, match='path'):
        step_transient(brush, TransientState.rest(1), dt=0.01, vx=20.0, slip=0.0, alpha=0.0,
                       fz=FZ, path='fast')
