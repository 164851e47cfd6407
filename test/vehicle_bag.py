"""A synthetic vehicle bag written with the rosbags library (no tests here).

The default ``Vehicle`` (the mid-size car of ``config/vehicle.yaml``) drives a known path at
100 Hz: a constant-radius left turn at constant speed (yaw rate V/R, zero body slip,
ay = V^2/R, front wheels steered along the path plus a small toe-in, wheels driving), then
straight braking at a constant deceleration (wheels braking). Per tick the IMU, the odometry
and the joint states are written in that order, 0.1 ms apart; the header stamps are the
tick times. The joint-state message lists the joints in an order of its own, with an
extra joint that the vehicle does not use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from tyre_ros.core.vehicle import Vehicle

T0 = 1_700_000_000_000_000_000
DT_NS = 10_000_000
SPEED = 12.0          #: m/s, during the turn
RADIUS = 40.0         #: m
TURN_TICKS = 120
BRAKE_TICKS = 80
DECEL = 5.0           #: m/s^2 while braking
TOE = 0.01            #: rad added to the path steer angles
DRIVE_SLIP = 0.02
BRAKE_SLIP = -0.08
EXTRA_JOINT = 'steering_wheel_joint'


@dataclass(frozen=True)
class Tick:
    stamp_ns: int
    vx: float
    yaw_rate: float
    ax: float
    ay: float
    wheel_speed: tuple[float, ...]
    steer: tuple[float, ...]


def path(vehicle: Vehicle) -> list[Tick]:
    """The ticks of the run for ``vehicle`` (a ``tyre_ros.core.vehicle.Vehicle``)."""
    wx, wy, radius = vehicle.wheel_x, vehicle.wheel_y, vehicle.wheel_radius
    steered = [bool(j) for j in vehicle.steer_joints]
    ticks = []
    for k in range(TURN_TICKS + BRAKE_TICKS):
        if k < TURN_TICKS:
            v, r, ax, ay, slip = SPEED, SPEED / RADIUS, 0.0, SPEED * SPEED / RADIUS, DRIVE_SLIP
        else:
            v = SPEED - DECEL * (k - TURN_TICKS + 1) * DT_NS * 1e-9
            r, ax, ay, slip = 0.0, -DECEL, 0.0, BRAKE_SLIP
        steer = []
        speeds = []
        for x, y, rr, s in zip(wx, wy, radius, steered, strict=True):
            d = math.atan2(r * x, v - r * y) + TOE if s else 0.0
            vxi, vyi = v - r * y, r * x
            along = math.cos(d) * vxi + math.sin(d) * vyi
            steer.append(d)
            speeds.append(along * (1.0 + slip) / rr)
        ticks.append(Tick(T0 + k * DT_NS, v, r, ax, ay, tuple(speeds), tuple(steer)))
    return ticks


def write_bag(out: Path, vehicle: Vehicle, ns: str = '') -> list[Tick]:
    """Write the run to ``out`` (rosbag2, MCAP) under topics ``<ns>/odom``,
    ``<ns>/joint_states``, ``<ns>/imu``; return its ticks."""
    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    Time = t['builtin_interfaces/msg/Time']
    Header = t['std_msgs/msg/Header']
    Vector3 = t['geometry_msgs/msg/Vector3']
    Point = t['geometry_msgs/msg/Point']
    Quaternion = t['geometry_msgs/msg/Quaternion']
    Pose = t['geometry_msgs/msg/Pose']
    Twist = t['geometry_msgs/msg/Twist']
    Odometry = t['nav_msgs/msg/Odometry']
    PoseCov = t['geometry_msgs/msg/PoseWithCovariance']
    TwistCov = t['geometry_msgs/msg/TwistWithCovariance']
    JointState = t['sensor_msgs/msg/JointState']
    Imu = t['sensor_msgs/msg/Imu']
    import numpy as np
    cov36 = np.zeros(36)
    cov9 = np.zeros(9)
    base = str(vehicle.base_frame)
    wheel_joints = list(vehicle.wheel_joints)
    steer_joints = list(vehicle.steer_joints)
    ticks = path(vehicle)
    with Writer(out, version=9) as writer:
        c_imu = writer.add_connection(f'{ns}/imu', 'sensor_msgs/msg/Imu', typestore=store)
        c_odom = writer.add_connection(f'{ns}/odom', 'nav_msgs/msg/Odometry', typestore=store)
        c_js = writer.add_connection(f'{ns}/joint_states', 'sensor_msgs/msg/JointState',
                                     typestore=store)
        x = y = yaw = 0.0
        for tick in ticks:
            sec, nsec = divmod(tick.stamp_ns, 1_000_000_000)
            stamp = Time(sec=sec, nanosec=nsec)
            imu = Imu(header=Header(stamp=stamp, frame_id=base),
                      orientation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2),
                                             w=math.cos(yaw / 2)),
                      orientation_covariance=cov9,
                      angular_velocity=Vector3(x=0.0, y=0.0, z=tick.yaw_rate),
                      angular_velocity_covariance=cov9,
                      linear_acceleration=Vector3(x=tick.ax, y=tick.ay, z=9.80665),
                      linear_acceleration_covariance=cov9)
            odom = Odometry(
                header=Header(stamp=stamp, frame_id='odom'), child_frame_id=base,
                pose=PoseCov(pose=Pose(position=Point(x=x, y=y, z=0.0),
                                       orientation=Quaternion(x=0.0, y=0.0,
                                                              z=math.sin(yaw / 2),
                                                              w=math.cos(yaw / 2))),
                             covariance=cov36),
                twist=TwistCov(twist=Twist(linear=Vector3(x=tick.vx, y=0.0, z=0.0),
                                           angular=Vector3(x=0.0, y=0.0, z=tick.yaw_rate)),
                               covariance=cov36))
            # joints in an order of their own: steer joints first, an unused joint between
            names = [j for j in steer_joints if j] + [EXTRA_JOINT] + wheel_joints[::-1]
            position = [d for d, j in zip(tick.steer, steer_joints, strict=True) if j] + \
                [0.3] + [0.0] * len(wheel_joints)
            velocity = [0.0] * (len(names) - len(wheel_joints)) + list(tick.wheel_speed[::-1])
            js = JointState(header=Header(stamp=stamp, frame_id=''), name=names,
                            position=np.asarray(position), velocity=np.asarray(velocity),
                            effort=np.zeros(0))
            for offset, (conn, msg, kind) in enumerate(
                    ((c_imu, imu, 'sensor_msgs/msg/Imu'),
                     (c_odom, odom, 'nav_msgs/msg/Odometry'),
                     (c_js, js, 'sensor_msgs/msg/JointState'))):
                writer.write(conn, tick.stamp_ns + offset * 100_000,
                             store.serialize_cdr(msg, kind))
            x += tick.vx * math.cos(yaw) * DT_NS * 1e-9
            y += tick.vx * math.sin(yaw) * DT_NS * 1e-9
            yaw += tick.yaw_rate * DT_NS * 1e-9
    return ticks
