"""Vehicle description and wheel kinematics (issue 9), against closed forms.

Every expected value here is computed from the geometry in the test, independently of the
implementation's formulation (it solves the loads as centre-of-pressure weights; the tests
use the textbook axle formulas and moment sums).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from tyre_ros.config import load_vehicle
from tyre_ros.core import vehicle as vehicle_module
from tyre_ros.core.conventions import Status
from tyre_ros.core.errors import TyreModelError
from tyre_ros.core.vehicle import (
    PARAM_KINDS,
    VEHICLE_SCHEMA,
    Vehicle,
    vehicle_from_document,
    vehicle_from_mapping,
    vehicle_markdown,
    wheel_states,
)

ROOT = Path(__file__).resolve().parents[1]
CAR = Vehicle()
M, G, H = CAR.mass, CAR.gravity, CAR.cg_height
XF, XR = 2.637, 0.0
L = XF - XR
T = 1.55
RE = 0.31
SHARE = CAR.roll_stiffness_front_share
A_REAR = CAR.cg_x - XR        # CG to rear axle
B_FRONT = XF - CAR.cg_x       # CG to front axle


def _states(vehicle: Vehicle = CAR, **kw: Any) -> Any:
    args: dict[str, Any] = {'vx': 0.0, 'vy': 0.0, 'yaw_rate': 0.0,
                            'wheel_speed': np.zeros(vehicle.n_wheels),
                            'steer': np.zeros(vehicle.n_wheels)}
    args.update(kw)
    return wheel_states(vehicle, **args)


def _closed_form_loads(ax: float, ay: float, vehicle: Vehicle = CAR) -> np.ndarray:
    """fl, fr, rl, rr: axle loads by the lever rule with m ax h / L, each axle's share of
    m ay h over its track onto the right wheel (symmetric car with cg_y = 0)."""
    front = M * G * A_REAR / L - M * ax * H / L
    rear = M * G * B_FRONT / L + M * ax * H / L
    df = vehicle.roll_stiffness_front_share * M * ay * H / T
    dr = (1.0 - vehicle.roll_stiffness_front_share) * M * ay * H / T
    return np.array([front / 2 - df, front / 2 + df, rear / 2 - dr, rear / 2 + dr])


# --- schema, file, validation ----------------------------------------------------------------

def test_schema_is_declared_once_per_field() -> None:
    fields = [f.name for f in dataclasses.fields(Vehicle) if f.init]
    assert [s.name for s in VEHICLE_SCHEMA] == fields
    for spec in VEHICLE_SCHEMA:
        assert spec.kind in PARAM_KINDS and spec.description and spec.unit
        assert spec.ros_name == 'vehicle.' + spec.name
        assert getattr(CAR, spec.name) == spec.default
    table = vehicle_markdown()
    assert all(f'`vehicle.{s.name}`' in table for s in VEHICLE_SCHEMA)
    assert table.count('\n') == len(VEHICLE_SCHEMA) + 1


def test_docs_table_is_the_schema() -> None:
    assert vehicle_markdown() in (ROOT / 'docs' / 'vehicle.md').read_text(encoding='utf-8')


def test_shipped_file_is_the_schema_defaults() -> None:
    assert load_vehicle(ROOT / 'config' / 'vehicle.yaml') == Vehicle()


def test_shipped_file_is_a_ros_params_file_with_typed_values() -> None:
    rclpy_parameter = pytest.importorskip('rclpy.parameter')
    params = rclpy_parameter.parameter_dict_from_yaml_file(
        str(ROOT / 'config' / 'vehicle.yaml'))
    values = {}
    kind_type = {'string': 4, 'double': 3, 'string_array': 9, 'double_array': 8}
    for spec in VEHICLE_SCHEMA:
        value = params[spec.ros_name].value
        assert value.type == kind_type[spec.kind], spec.name
        values[spec.name] = rclpy_parameter.parameter_value_to_python(value)
    assert params['inputs'].value.string_value == 'vehicle'
    assert vehicle_from_mapping(values) == Vehicle()


def test_default_car_numbers() -> None:
    assert CAR.wheelbase == pytest.approx(2.637)
    assert CAR.track(0) == pytest.approx(1.55) and CAR.track(1) == pytest.approx(1.55)
    assert CAR.axles == ((0, 1), (2, 3))
    assert CAR.steered == (True, True, False, False)
    # front axle ~60 % of the weight
    loads = CAR.static_loads()
    assert (loads[0] + loads[1]) / (M * G) == pytest.approx(1.58 / 2.637)


BAD = [
    ({'wheel_x': [2.6, 2.6, 0.0]}, 'wheel_x', '3 values for 4 wheels'),
    ({'wheel_joints': ['a', 'b']}, 'wheel_joints', '2 values for 4 wheels'),
    ({'steer_joints': ['a', 'b', '', '', '']}, 'steer_joints', '5 values for 4 wheels'),
    ({'wheel_radius': [0.3, 0.3, 0.3]}, 'wheel_radius', '3 values for 4 wheels'),
    ({'cg_x': 2.8}, 'cg_x', 'outside the wheelbase'),
    ({'cg_x': 0.0}, 'cg_x', 'outside the wheelbase'),
    ({'cg_y': 0.8}, 'cg_y', 'outside the track'),
    ({'mass': 0.0}, 'mass', 'outside the allowed range (0, 1e+06]'),
    ({'mass': -1500.0}, 'mass', 'outside the allowed range'),
    ({'mass': 'heavy'}, 'mass', 'not a number'),
    ({'mass': float('nan')}, 'mass', 'not finite'),
    ({'wheel_radius': [0.31, 0.31, 0.0, 0.31]}, 'wheel_radius[2]', 'outside the allowed range'),
    ({'wheel_radius': [0.31, 0.31, -0.3, 0.31]}, 'wheel_radius[2]', 'outside'),
    ({'roll_stiffness_front_share': 1.5}, 'roll_stiffness_front_share', '[0, 1]'),
    ({'roll_stiffness_front_share': -0.1}, 'roll_stiffness_front_share', '[0, 1]'),
    ({'wheels': ['fl', 'fr', 'fl', 'rr']}, 'wheels[2]', "duplicate wheel name 'fl'"),
    ({'wheels': ['fl', 'fr', 'r l', 'rr']}, 'wheels[2]', 'not a ROS name token'),
    ({'wheels': []}, 'wheels', 'empty'),
    ({'wheel_x': [1.0, 1.0, 1.0, 1.0], 'wheel_y': [0.9, 0.3, -0.3, -0.9], 'cg_x': 1.0},
     'wheel_x', 'one axle'),
    ({'wheel_x': [2.6, 2.6, 0.0, 2.6]}, 'wheel_y[3]', 'at the same position'),
    ({'wheel_x': [2.637, 2.632, 0.0, 0.0], 'wheel_y': [0.775, 0.775, 0.775, -0.775]},
     'wheel_y', 'share a y position'),
    ({'wheel_joints': ['j', 'j', 'k', 'l']}, 'wheel_joints[1]', 'also the spin joint'),
    ({'wheel_joints': ['a', '', 'c', 'd']}, 'wheel_joints[1]', 'no spin joint'),
    ({'steer_joints': ['front_left_wheel_joint', '', '', '']}, 'steer_joints[0]',
     'spin joint of wheel'),
    ({'min_speed': 0.0}, 'min_speed', 'outside the allowed range (0, 10]'),
    ({'base_frame': ''}, 'base_frame', 'empty'),
    ({'base_frame': 3}, 'base_frame', 'not a string'),
    ({'wheel_x': 2.6}, 'wheel_x', 'not a list'),
    ({'wheels': ['fl', 'fr', 3, 'rr']}, 'wheels[2]', 'not a string'),
    ({'cg_height': -0.1}, 'cg_height', 'outside'),
]


@pytest.mark.parametrize(('change', 'key', 'phrase'), BAD)
def test_validation_names_the_key(change: dict[str, Any], key: str, phrase: str) -> None:
    with pytest.raises(TyreModelError) as info:
        vehicle_from_mapping(change)
    assert info.value.key == key
    assert phrase in str(info.value)
    # the same through the constructor, and from a ROS params file with its prefix and path
    with pytest.raises(TyreModelError) as info:
        vehicle_from_mapping(change, source='car.yaml', prefix='vehicle.')
    assert info.value.key == 'vehicle.' + key and info.value.source == 'car.yaml'
    assert str(info.value).startswith(f'car.yaml: vehicle.{key}: ')


def test_unknown_key_suggests_the_name(tmp_path: Path) -> None:
    path = tmp_path / 'car.yaml'
    path.write_text('tyre_node:\n  ros__parameters:\n    vehicle:\n      mas: 1200.0\n')
    with pytest.raises(TyreModelError) as info:
        load_vehicle(path)
    assert info.value.key == 'vehicle.mas' and info.value.source == str(path)
    assert "did you mean 'mass'?" in str(info.value)


def test_file_errors_name_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / 'car.yaml'
    path.write_text('/**/tyre_node:\n  ros__parameters:\n    vehicle:\n'
                    '      wheel_radius: [0.31, 0.31, 0.31]\n')
    with pytest.raises(TyreModelError, match=r'car\.yaml: vehicle\.wheel_radius: 3 values'):
        load_vehicle(path)
    path.write_text('mass: [1500\n')
    with pytest.raises(TyreModelError) as info:
        load_vehicle(path)
    assert info.value.source == str(path) and info.value.line is not None
    path.write_text('- 1\n- 2\n')
    with pytest.raises(TyreModelError, match='expected a mapping'):
        load_vehicle(path)


def _other_car() -> Vehicle:
    return Vehicle(base_frame='chassis', mass=1234.5, cg_x=1.1, cg_y=0.02, cg_height=0.48,
                   wheels=('a', 'b', 'c', 'd'), wheel_x=(1.25, 1.25, -1.35, -1.35),
                   wheel_y=(0.8, -0.79, 0.78, -0.78), wheel_radius=(0.3, 0.3, 0.32, 0.32),
                   wheel_joints=('ja', 'jb', 'jc', 'jd'), steer_joints=('sa', 'sb', '', ''),
                   roll_stiffness_front_share=0.45, min_speed=0.7, gravity=9.81)


@pytest.mark.parametrize('layout', ['ros', 'ros_dotted', 'section', 'flat'])
def test_yaml_round_trip(tmp_path: Path, layout: str) -> None:
    car = _other_car()
    values = car.as_dict()
    document: dict[str, Any]
    if layout == 'ros':
        document = {'/**/tyre_node': {'ros__parameters': {
            'inputs': 'vehicle', 'brush': {'mu_x0': 1.0}, 'vehicle': values}}}
    elif layout == 'ros_dotted':
        document = {'tyre_node': {'ros__parameters': {
            f'vehicle.{k}': v for k, v in values.items()}}}
    elif layout == 'section':
        document = {'vehicle': values}
    else:
        document = dict(values)
    path = tmp_path / 'car.yaml'
    path.write_text(yaml.safe_dump(document))
    assert load_vehicle(path) == car
    assert vehicle_from_document(yaml.safe_load(path.read_text())) == car
    assert load_vehicle(path) != Vehicle()


def test_integers_are_accepted_for_floats() -> None:
    car = vehicle_from_mapping({'mass': 1500, 'wheel_x': [3, 3, 0, 0], 'cg_x': 1})
    assert car.mass == 1500.0 and isinstance(car.mass, float)
    assert car.wheel_x == (3.0, 3.0, 0.0, 0.0) and all(isinstance(x, float) for x in car.wheel_x)


# --- closed-form cases -------------------------------------------------------------------------

def test_straight_line_constant_speed() -> None:
    vx = 20.0
    s = _states(vx=vx, wheel_speed=np.full(4, vx / RE))
    assert np.all(s.status == 0)
    np.testing.assert_array_equal(s.alpha, 0.0)
    np.testing.assert_array_equal(s.vx, vx)
    np.testing.assert_allclose(s.slip, 0.0, atol=1e-15)
    static_front = M * G * A_REAR / L / 2
    static_rear = M * G * B_FRONT / L / 2
    np.testing.assert_allclose(s.fz, [static_front, static_front, static_rear, static_rear],
                               rtol=1e-13)
    assert not s.tipping.any()


def test_static_loads_with_a_lateral_cg_offset() -> None:
    car = dataclasses.replace(CAR, cg_y=0.1)
    s = _states(car, vx=10.0, wheel_speed=np.full(4, 10.0 / RE))
    front = M * G * A_REAR / L
    rear = M * G * B_FRONT / L
    left, right = (0.1 + T / 2) / T, (T / 2 - 0.1) / T
    np.testing.assert_allclose(s.fz, [front * left, front * right, rear * left, rear * right],
                               rtol=1e-13)


def test_steady_cornering_on_a_known_radius() -> None:
    radius, speed = 60.0, 15.0
    r = speed / radius                    # left turn, zero body slip at the base frame
    ay = speed * r                        # centripetal, to the left
    x = np.array([XF, XF, XR, XR])
    y = np.array([T / 2, -T / 2, T / 2, -T / 2])
    # Ackermann steer of the front wheels about the turn centre (0, R), the rear unsteered
    steer = np.array([math.atan(L / (radius - T / 2)), math.atan(L / (radius + T / 2)), 0, 0])
    heading = np.arctan2(r * x, speed - r * y)        # velocity direction of each wheel centre
    wheel_vx = np.hypot(speed - r * y, r * x) * np.cos(heading - steer)
    s = _states(vx=speed, yaw_rate=r, ay=ay, steer=steer, wheel_speed=wheel_vx / RE)
    assert np.all(s.status == 0)
    np.testing.assert_allclose(s.alpha, np.arctan((0.0 + r * x) / (speed - r * y)) - steer,
                               atol=1e-14)
    np.testing.assert_allclose(s.alpha, 0.0, atol=1e-14)   # Ackermann: rolling without slip
    np.testing.assert_allclose(s.slip, 0.0, atol=1e-14)
    np.testing.assert_allclose(s.vx, wheel_vx, rtol=1e-14)
    np.testing.assert_allclose(s.fz, _closed_form_loads(0.0, ay), rtol=1e-12)
    # the transfer itself: the right (outer) wheels gain share * m ay h / track per axle
    assert s.fz[1] - s.fz[0] == pytest.approx(2 * SHARE * M * ay * H / T, rel=1e-12)
    assert s.fz[3] - s.fz[2] == pytest.approx(2 * (1 - SHARE) * M * ay * H / T, rel=1e-12)


def test_cornering_slip_angles_with_body_slip() -> None:
    """A left turn as a real car takes it: the rear axle slides outwards (vy < 0 at the
    base frame, the rear-axle centre), so both axles have alpha < 0 and Fy > 0 (to the
    left, centripetal)."""
    radius, speed, vy, delta = 40.0, 12.0, -0.2, 0.1
    r = speed / radius
    x = np.array([XF, XF, XR, XR])
    y = np.array([T / 2, -T / 2, T / 2, -T / 2])
    steer = np.array([delta, delta, 0.0, 0.0])
    s = _states(vx=speed, vy=vy, yaw_rate=r, steer=steer, wheel_speed=np.full(4, speed / RE))
    np.testing.assert_allclose(s.alpha, np.arctan((vy + r * x) / (speed - r * y)) - steer,
                               atol=1e-14)
    assert np.all(s.alpha < 0)


def test_braking_with_a_known_deceleration() -> None:
    decel, vx = 7.0, 25.0
    s = _states(vx=vx, ax=-decel, wheel_speed=np.full(4, 0.95 * vx / RE))
    np.testing.assert_allclose(s.fz, _closed_form_loads(-decel, 0.0), rtol=1e-12)
    transfer = M * decel * H / L
    static = _states(vx=vx, wheel_speed=np.full(4, vx / RE)).fz
    np.testing.assert_allclose(s.fz - static, [transfer / 2, transfer / 2, -transfer / 2,
                                               -transfer / 2], rtol=1e-9)
    np.testing.assert_allclose(s.slip, -0.05, rtol=1e-12)


def test_locked_wheel_is_slip_minus_one() -> None:
    vx = 15.0
    speeds = np.full(4, vx / RE)
    speeds[0] = 0.0
    s = _states(vx=vx, wheel_speed=speeds, ax=-5.0)
    assert s.slip[0] == -1.0
    np.testing.assert_allclose(s.slip[1:], 0.0, atol=1e-15)


def test_driving_wheel_slip_is_positive() -> None:
    s = _states(vx=10.0, wheel_speed=np.array([11.0, 11.0, 10.0, 10.0]) / RE, ax=2.0)
    np.testing.assert_allclose(s.slip, [0.1, 0.1, 0.0, 0.0], atol=1e-14)


def test_reversing_signs() -> None:
    """MODEL.md section 8 (|Vx| in the denominators, section 1's force signs): reverse
    free rolling is slip 0, a locked wheel in
    reverse is slip +1 (the force it gives, Fx > 0, pushes forward: it brakes), and
    tan(alpha) = Vy/|Vx| keeps alpha > 0 -> Fy < 0 opposing a slide to the left."""
    vx = -5.0
    s = _states(vx=vx, wheel_speed=np.full(4, vx / RE))
    np.testing.assert_array_equal(s.vx, vx)
    np.testing.assert_allclose(s.slip, 0.0, atol=1e-15)
    locked = _states(vx=vx, wheel_speed=np.zeros(4))
    np.testing.assert_array_equal(locked.slip, 1.0)
    # reversing while sliding to the left: Vy > 0 everywhere -> alpha > 0
    slide = _states(vx=vx, vy=0.5, wheel_speed=np.full(4, vx / RE))
    np.testing.assert_allclose(slide.alpha, math.atan(0.5 / 5.0), rtol=1e-14)
    # reversing in a turn with steer: the geometry with |Vx|
    r, steer = -0.2, np.array([0.1, 0.1, 0.0, 0.0])
    x = np.array([XF, XF, XR, XR])
    y = np.array([T / 2, -T / 2, T / 2, -T / 2])
    turn = _states(vx=vx, yaw_rate=r, steer=steer, wheel_speed=np.full(4, vx / RE))
    vxi, vyi = vx - r * y, r * x
    wvx = np.cos(steer) * vxi + np.sin(steer) * vyi
    wvy = -np.sin(steer) * vxi + np.cos(steer) * vyi
    np.testing.assert_allclose(turn.vx, wvx, rtol=1e-14)
    np.testing.assert_allclose(turn.alpha, np.arctan(wvy / np.abs(wvx)), atol=1e-14)


def test_standstill_is_finite_and_follows_the_low_speed_rule() -> None:
    s = _states()
    assert np.all(s.status == 0)
    np.testing.assert_array_equal(s.slip, 0.0)
    np.testing.assert_array_equal(s.alpha, 0.0)
    np.testing.assert_allclose(s.fz, _closed_form_loads(0.0, 0.0), rtol=1e-13)
    vmin = CAR.min_speed
    # a wheel spinning at standstill: slip = omega R / (v_min / 2), finite
    spin = _states(wheel_speed=np.array([2.0, 0.0, 0.0, 0.0]))
    assert spin.slip[0] == pytest.approx(2.0 * RE / (vmin / 2))
    # sideways at standstill: alpha = atan(Vy / (v_min / 2)) < 90 deg
    side = _states(vy=0.3)
    np.testing.assert_allclose(side.alpha, math.atan(0.3 / (vmin / 2)), rtol=1e-14)
    # below v_min: D = (Vx^2 + v_min^2) / (2 v_min)
    vx = 0.4
    low = _states(vx=vx, vy=0.1, wheel_speed=np.full(4, 0.5 / RE))
    d = (vx * vx + vmin * vmin) / (2 * vmin)
    np.testing.assert_allclose(low.slip, (0.5 - vx) / d, rtol=1e-14)
    np.testing.assert_allclose(low.alpha, math.atan(0.1 / d), rtol=1e-14)
    # a locked wheel below v_min never goes below -1 and tends to 0 at standstill
    for v in (0.0, 0.1, 0.5, 0.99, 1.0):
        locked = _states(vx=v).slip[0]
        assert -1.0 <= locked <= 0.0


@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_low_speed_rule_is_continuous_with_a_continuous_slope(sign: float) -> None:
    vmin = CAR.min_speed
    eps = 1e-7

    def slip(v: float) -> float:
        return float(_states(vx=sign * v, wheel_speed=np.full(4, 0.8 * sign / RE)).slip[0])

    below, at, above = slip(vmin - eps), slip(vmin), slip(vmin + eps)
    assert abs(below - at) < 1e-6 and abs(above - at) < 1e-6
    slope_below = (at - below) / eps
    slope_above = (above - at) / eps
    assert slope_below == pytest.approx(slope_above, rel=1e-4)


def test_airborne_wheel_and_the_three_wheel_solution() -> None:
    """Hard cornering with a stiff front anti-roll bar (front share 0.8): the inner front
    wheel would carry a negative load. It is lifted (0) and the three others carry the car:
    vertical force and both moments still balance exactly."""
    ay = 12.0
    car = dataclasses.replace(CAR, roll_stiffness_front_share=0.8)
    nominal = _closed_form_loads(0.0, ay, car)
    assert nominal[0] < 0 < nominal[2]           # the closed form would pull fl down
    s = _states(car, vx=20.0, ay=ay, yaw_rate=ay / 20.0, wheel_speed=np.full(4, 20.0 / RE))
    assert s.fz[0] == 0.0 and np.all(s.fz[1:] > 0) and not s.tipping.any()
    assert s.fz.sum() == pytest.approx(M * G, rel=1e-12)
    x = np.array([XF, XF, XR, XR])
    y = np.array([T / 2, -T / 2, T / 2, -T / 2])
    assert float(x @ s.fz) == pytest.approx(M * G * CAR.cg_x, rel=1e-12)
    assert float(y @ s.fz) == pytest.approx(-M * ay * H, rel=1e-12)


def test_tipping_over_keeps_the_weight_on_the_outer_wheels() -> None:
    ay = 25.0                                     # beyond g t / (2 h): the car rolls over
    s = _states(vx=20.0, ay=ay)
    assert s.tipping.all()
    assert s.fz[0] == 0.0 and s.fz[2] == 0.0
    assert s.fz.sum() == pytest.approx(M * G, rel=1e-12)
    x = np.array([XF, XF, XR, XR])
    assert float(x @ s.fz) == pytest.approx(M * G * CAR.cg_x, rel=1e-12)   # pitch still holds


def test_tipping_over_a_corner_puts_the_weight_on_one_wheel() -> None:
    """Braking and cornering beyond both limits: the centre of pressure is ahead of the
    front axle and right of the right wheels; the nearest point of the support rectangle
    is the front-right contact point."""
    s = _states(vx=20.0, ax=-40.0, ay=25.0)
    assert s.tipping.all()
    np.testing.assert_array_equal(s.fz, [0.0, M * G, 0.0, 0.0])


def _nearest_on_polygon(polygon: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Brute force: each point itself if inside the convex polygon (counter-clockwise),
    else the nearest point of its edges."""
    best = np.full(len(points), np.inf)
    nearest = np.zeros_like(points)
    inside = np.ones(len(points), dtype=bool)
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        d = b - a
        t = np.clip((points - a) @ d / (d @ d), 0.0, 1.0)
        q = a + t[:, np.newaxis] * d
        dist = np.hypot(*(points - q).T)
        closer = dist < best
        best[closer], nearest[closer] = dist[closer], q[closer]
        inside &= d[0] * (points[:, 1] - a[1]) - d[1] * (points[:, 0] - a[0]) >= 0
    nearest[inside] = points[inside]
    return nearest


@pytest.mark.parametrize('layout', ['car', 'stiff_front', 'trapezoid', 'tricycle'])
def test_loads_put_the_centre_of_pressure_at_the_nearest_support_point(layout: str) -> None:
    """Over random accelerations far beyond the limits (most samples tip): the centroid of
    the loads is the centre of pressure when it is inside the support polygon, else the
    polygon's nearest point; the loads always sum to m g."""
    car, polygon = {
        'car': (CAR, [[XF, T / 2], [XR, T / 2], [XR, -T / 2], [XF, -T / 2]]),
        'stiff_front': (dataclasses.replace(CAR, roll_stiffness_front_share=1.0),
                        [[XF, T / 2], [XR, T / 2], [XR, -T / 2], [XF, -T / 2]]),
        'trapezoid': (Vehicle(wheel_y=(0.8, -0.8, 0.7, -0.7), cg_y=0.03),
                      [[XF, 0.8], [XR, 0.7], [XR, -0.7], [XF, -0.8]]),
        'tricycle': (Vehicle(wheels=('f', 'rl', 'rr'), wheel_x=(2.0, 0.0, 0.0),
                             wheel_y=(0.0, 0.6, -0.6), wheel_radius=(0.25,) * 3,
                             wheel_joints=('jf', 'jl', 'jr'), steer_joints=('sf', '', ''),
                             cg_x=0.7, cg_height=0.3, mass=300.0),
                     [[2.0, 0.0], [0.0, 0.6], [0.0, -0.6]]),
    }[layout]
    rng = np.random.default_rng(7)
    ax, ay = rng.uniform(-60, 60, 20000), rng.uniform(-60, 60, 20000)
    s = _states(car, vx=10.0, ax=ax, ay=ay)
    h_g = car.cg_height / car.gravity
    p = np.c_[car.cg_x - ax * h_g, car.cg_y - ay * h_g]
    expected = _nearest_on_polygon(np.array(polygon, dtype=float), p)
    w = s.fz / (car.mass * car.gravity)
    centroid = np.c_[w @ np.array(car.wheel_x), w @ np.array(car.wheel_y)]
    np.testing.assert_allclose(centroid, expected, atol=1e-12)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-14)
    assert np.all(w >= 0.0)
    moved = np.hypot(*(expected - p).T) > 1e-9
    np.testing.assert_array_equal(s.tipping[:, 0], moved)
    assert 0.5 < moved.mean() < 1.0


# --- properties over random states ----------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(vx=st.floats(-40, 40), vy=st.floats(-5, 5), r=st.floats(-1.5, 1.5),
       ax=st.floats(-15, 15), ay=st.floats(-20, 20),
       speeds=st.lists(st.floats(-150, 150), min_size=4, max_size=4),
       steer=st.lists(st.floats(-1.2, 1.2), min_size=4, max_size=4))
def test_loads_sum_to_weight_and_moments_balance(vx: float, vy: float, r: float, ax: float,
                                                 ay: float, speeds: list[float],
                                                 steer: list[float]) -> None:
    s = _states(vx=vx, vy=vy, yaw_rate=r, ax=ax, ay=ay, wheel_speed=np.array(speeds),
                steer=np.array(steer))
    assert np.all(s.status == 0)
    for name in ('vx', 'slip', 'alpha', 'fz', 'vy', 'vr'):
        assert np.all(np.isfinite(getattr(s, name))), name
    assert np.all(np.abs(s.alpha) < math.pi / 2)
    assert np.all(s.fz >= 0.0)
    assert s.fz.sum() == pytest.approx(M * G, rel=1e-12)
    x = np.array([XF, XF, XR, XR])
    y = np.array([T / 2, -T / 2, T / 2, -T / 2])
    # centre of pressure of gravity plus d'Alembert force, against the support rectangle
    px, py = CAR.cg_x - ax * H / G, -ay * H / G
    outside = not (XR <= px <= XF and -T / 2 <= py <= T / 2)
    assert bool(s.tipping[0]) == outside
    pitch = float(x @ s.fz) - (M * G * CAR.cg_x - M * ax * H)
    roll = float(y @ s.fz) - (0.0 - M * ay * H)
    if not outside:
        assert abs(pitch) <= 1e-9 * M * G * L and abs(roll) <= 1e-9 * M * G * L
        nominal = _closed_form_loads(ax, ay)
        if np.all(nominal >= 0.0):
            np.testing.assert_allclose(s.fz, nominal, rtol=1e-9, atol=1e-9 * M * G)
        else:
            assert np.any(s.fz[nominal < 0] == 0.0)     # the most negative one is lifted
    else:
        assert np.sum(s.fz > 0) <= 2           # on an edge (or a corner) of the polygon


@pytest.mark.parametrize('layout', ['tricycle', 'six_wheels', 'trapezoid'])
@settings(max_examples=100, deadline=None)
@given(ax=st.floats(-8, 8), ay=st.floats(-8, 8))
def test_other_layouts_balance(layout: str, ax: float, ay: float) -> None:
    if layout == 'tricycle':       # one front wheel, two rear: statically determinate
        car = Vehicle(wheels=('f', 'rl', 'rr'), wheel_x=(2.0, 0.0, 0.0),
                      wheel_y=(0.0, 0.6, -0.6), wheel_radius=(0.25,) * 3,
                      wheel_joints=('jf', 'jl', 'jr'), steer_joints=('sf', '', ''),
                      cg_x=0.7, cg_height=0.3, mass=300.0)
    elif layout == 'six_wheels':   # three axles: a rigid body on equal springs
        car = Vehicle(wheels=tuple('abcdef'), wheel_x=(0.5, 0.5, 0.0, 0.0, -0.5, -0.5),
                      wheel_y=(0.4, -0.4) * 3, wheel_radius=(0.1,) * 6,
                      wheel_joints=tuple('ABCDEF'), steer_joints=('',) * 6, cg_x=0.05,
                      cg_height=0.2, mass=50.0)
    else:                          # different tracks front and rear, CG off-centre
        car = Vehicle(wheel_y=(0.8, -0.8, 0.7, -0.7), cg_y=0.03)
    s = _states(car, vx=3.0, ax=ax, ay=ay)
    x, y = np.array(car.wheel_x), np.array(car.wheel_y)
    weight = car.mass * car.gravity
    assert s.fz.sum() == pytest.approx(weight, rel=1e-12)
    assert np.all(s.fz >= 0)
    if not s.tipping.any():
        assert float(x @ s.fz) == pytest.approx(
            weight * car.cg_x - car.mass * ax * car.cg_height, abs=1e-9 * weight)
        assert float(y @ s.fz) == pytest.approx(
            weight * car.cg_y - car.mass * ay * car.cg_height, abs=1e-9 * weight)
    if layout == 'tricycle' and ax == 0 and ay == 0:
        np.testing.assert_allclose(s.fz, [weight * 0.35, weight * 0.325, weight * 0.325])


def test_six_wheel_static_loads_are_equal_springs() -> None:
    """Three axles at rest with the CG at the middle axle: equal loads (rigid body on equal
    springs, the minimum-norm weights)."""
    car = Vehicle(wheels=tuple('abcdef'), wheel_x=(0.5, 0.5, 0.0, 0.0, -0.5, -0.5),
                  wheel_y=(0.4, -0.4) * 3, wheel_radius=(0.1,) * 6,
                  wheel_joints=tuple('ABCDEF'), steer_joints=('',) * 6, cg_x=0.0,
                  cg_height=0.2, mass=60.0)
    np.testing.assert_allclose(car.static_loads(), 60.0 * car.gravity / 6, rtol=1e-12)


def test_single_track_layout_uses_the_lever_rule() -> None:
    bike = Vehicle(wheels=('front', 'rear'), wheel_x=(2.6, 0.0), wheel_y=(0.0, 0.0),
                   wheel_radius=(0.3, 0.3), wheel_joints=('jf', 'jr'),
                   steer_joints=('sf', ''), cg_x=1.04, cg_height=0.5)
    s = _states(bike, vx=10.0, ax=-4.0, ay=3.0)          # lateral transfer not represented
    weight = bike.mass * bike.gravity
    front = weight * 1.04 / 2.6 + bike.mass * 4.0 * 0.5 / 2.6
    np.testing.assert_allclose(s.fz, [front, weight - front], rtol=1e-12)
    assert not s.tipping.any()


# --- shapes, vectorisation, bad samples -----------------------------------------------------

def _random_inputs(n: int, seed: int = 1) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    inputs = {
        'vx': rng.uniform(-30, 30, n), 'vy': rng.uniform(-3, 3, n),
        'yaw_rate': rng.uniform(-1, 1, n), 'ax': rng.uniform(-12, 12, n),
        'ay': rng.uniform(-18, 18, n), 'wheel_speed': rng.uniform(-120, 120, (n, 4)),
        'steer': rng.uniform(-0.7, 0.7, (n, 4))}
    inputs['vx'][:20] = rng.uniform(-1.5, 1.5, 20)           # the low-speed rule
    inputs['vx'][20] = np.nan
    inputs['ay'][21] = np.inf
    inputs['wheel_speed'][22, 1] = np.nan
    inputs['steer'][23, 2] = 1.6
    return inputs


def test_vectorised_equals_per_sample_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """The replay may call once for all samples, the node calls once per sample: same bits,
    also across the chunks of a large call and against one unchunked call."""
    n = 5000                                       # three chunks of CHUNK_ROWS = 2048
    inputs = _random_inputs(n)
    for i in (2047, 2048, 4095, 4096):             # bad samples on the chunk boundaries
        inputs['wheel_speed'][i, i % 4] = np.nan
    batch = wheel_states(CAR, **inputs)
    assert batch.fz.shape == (n, 4) and batch.status.shape == (n, 4)
    assert batch.tipping.any() and (batch.fz == 0).any()      # lifted wheels are covered
    rows = sorted({*range(0, 300), *range(2040, 2056), *range(4090, 4100), n - 1})
    for i in rows:
        one = wheel_states(CAR, vx=float(inputs['vx'][i]), vy=float(inputs['vy'][i]),
                           yaw_rate=float(inputs['yaw_rate'][i]), ax=float(inputs['ax'][i]),
                           ay=float(inputs['ay'][i]),
                           wheel_speed=inputs['wheel_speed'][i].copy(),
                           steer=inputs['steer'][i].copy())
        for name in WHEEL_FIELDS:
            np.testing.assert_array_equal(getattr(one, name), getattr(batch, name)[i],
                                          err_msg=f'{name} sample {i}')
    monkeypatch.setattr(vehicle_module, 'CHUNK_ROWS', 10 * n)
    whole = wheel_states(CAR, **inputs)
    for name in WHEEL_FIELDS:
        np.testing.assert_array_equal(getattr(whole, name), getattr(batch, name), err_msg=name)


WHEEL_FIELDS = ('vx', 'slip', 'alpha', 'fz', 'status', 'vy', 'vr', 'steer', 'tipping')


def test_shapes() -> None:
    s = _states(vx=np.array([1.0, 2.0, 3.0]), wheel_speed=np.zeros(4))
    assert s.vx.shape == (3, 4)
    s = _states(vx=np.array([[1.0], [2.0]]), wheel_speed=np.zeros((2, 4)), steer=0.0)
    assert s.slip.shape == (2, 4)
    s = _states(vx=5.0, wheel_speed=[1.0, 2.0, 3.0, 4.0], steer=[0.0, 0.0, 0.0, 0.0])
    assert s.fz.shape == (4,) and s.status.dtype == np.uint8
    with pytest.raises(TyreModelError) as info:
        _states(wheel_speed=np.zeros(3))
    assert info.value.key == 'wheel_speed' and '3 values per sample for 4 wheels' in str(
        info.value)
    with pytest.raises(TyreModelError) as info:
        _states(steer=np.zeros((2, 5)))
    assert info.value.key == 'steer'
    with pytest.raises(TyreModelError) as info:
        _states(vx=np.zeros((2, 4)))
    assert info.value.key == 'vx'
    with pytest.raises(TyreModelError, match=r'different numbers of samples: vx \(3, 1\)'):
        _states(vx=np.zeros(3), wheel_speed=np.zeros((5, 4)))
    assert '_layout' not in dataclasses.asdict(CAR)
    assert hash(CAR) == hash(Vehicle()) and CAR == Vehicle()


def _clean() -> dict[str, Any]:
    return {'vx': 18.0, 'vy': 0.3, 'yaw_rate': 0.2, 'ax': -2.0, 'ay': 3.5,
            'wheel_speed': np.array([57.0, 58.0, 57.5, 58.5]),
            'steer': np.array([0.05, 0.045, 0.0, 0.0])}


@pytest.mark.parametrize(('key', 'index', 'value', 'code'), [
    ('wheel_speed', 1, np.nan, Status.NAN_INPUT),
    ('wheel_speed', 3, np.inf, Status.INF_INPUT),
    ('steer', 0, np.nan, Status.NAN_INPUT),
    ('steer', 1, -np.inf, Status.INF_INPUT),
    ('steer', 0, math.radians(95.0), Status.STEER_OUT_OF_RANGE),
    ('steer', 1, -math.pi / 2, Status.STEER_OUT_OF_RANGE),
])
def test_bad_wheel_input_is_isolated_to_its_wheel(key: str, index: int, value: float,
                                                  code: Status) -> None:
    clean = wheel_states(CAR, **_clean())
    inputs = _clean()
    inputs[key] = inputs[key].copy()
    inputs[key][index] = value
    bad = wheel_states(CAR, **inputs)
    assert bad.status[index] == code
    for name in ('vx', 'slip', 'alpha', 'fz', 'vy', 'vr'):
        assert math.isnan(getattr(bad, name)[index]), name
    others = [i for i in range(4) if i != index]
    assert np.all(bad.status[others] == 0)
    for name in ('vx', 'slip', 'alpha', 'fz', 'vy', 'vr', 'steer'):
        np.testing.assert_array_equal(getattr(bad, name)[others],
                                      getattr(clean, name)[others], err_msg=name)
    assert bad.reasons()[index] != 'ok'


def test_steer_just_below_ninety_degrees_is_valid() -> None:
    inputs = _clean()
    inputs['steer'] = np.array([math.pi / 2 * (1 - 1e-12), 0.0, 0.0, 0.0])
    s = wheel_states(CAR, **inputs)
    assert s.status[0] == 0 and np.isfinite(s.alpha[0])


@pytest.mark.parametrize('key', ['vx', 'vy', 'yaw_rate', 'ax', 'ay'])
@pytest.mark.parametrize(('value', 'code'), [(np.nan, Status.NAN_INPUT),
                                             (np.inf, Status.INF_INPUT)])
def test_bad_body_input_affects_every_wheel_of_its_sample_only(key: str, value: float,
                                                               code: Status) -> None:
    inputs = _clean()
    n = 3
    batch = {k: np.repeat(np.asarray(v)[np.newaxis, ...], n, axis=0) if k in (
        'wheel_speed', 'steer') else np.full(n, v) for k, v in inputs.items()}
    batch[key][1] = value
    s = wheel_states(CAR, **batch)
    assert np.all(s.status[1] == code)
    assert np.all(np.isnan(s.fz[1])) and np.all(np.isnan(s.slip[1]))
    assert np.all(s.status[[0, 2]] == 0)
    clean = wheel_states(CAR, **inputs)
    np.testing.assert_array_equal(s.fz[0], clean.fz)
    np.testing.assert_array_equal(s.alpha[2], clean.alpha)
