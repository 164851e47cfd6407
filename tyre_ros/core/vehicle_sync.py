"""When the vehicle front end computes, and from which inputs: the pure aligner.

In ``inputs: vehicle`` mode the node receives whole-vehicle messages: odometry (body
velocity and yaw rate), joint states (wheel spin speeds, steer angles; any order, any subset
per message) and optionally an IMU (accelerations). ``VehicleSync`` keeps the latest of each
and decides, like ``InputSync`` does for the per-wheel topics, when a computation is due and
with which values and stamp. It holds no ROS types, so the node (live) and the replay tool
(recorded stream, receive times as ``t_ns``) run the very same decisions.

Policies (``publish_on``):

* ``all_inputs`` -- compute once the odometry and every *tracked* joint (a configured joint
  that has been received and is not stale) have been refreshed since the last output; a
  stack that publishes odometry and joint states each tick gets one output per tick.
* ``any_input`` -- compute on every odometry or joint-state message once both have been
  received.
* ``timer`` -- ``tick(t_ns)`` computes from the latest values.

Stamp: the header stamp of the message that triggered the computation (odometry or joint
state), so a consumer can align forces with its own data; on ``timer`` the tick time.

Staleness, per input (seconds; ``0`` = never stale, for values published once or latched):
odometry or an IMU older than its timeout withholds the whole computation; a stale joint
withholds only its wheel (all of them stale: nothing is computed and the odometry stays
refreshed for the next joint-state message). A configured joint never received is waited
for during the joint-state timeout after the first joint-state message (so that a stack
publishing its steer and spin joints in separate messages starts cleanly); after that its
wheel's value is NaN (the kinematics report that wheel invalid), ``missing_joints`` names
it, and the other wheels are unaffected. Without any IMU message the accelerations are 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final, NamedTuple

import numpy as np

from .sync import Sample
from .vehicle import Vehicle, wheel_states

#: ``publish_on`` values (the same as ``InputSync``'s).
POLICIES: Final[tuple[str, ...]] = ('all_inputs', 'any_input', 'timer')
#: The whole-vehicle inputs.
VEHICLE_INPUTS: Final[tuple[str, ...]] = ('odom', 'joint_states', 'imu')
#: The inputs with a timeout each: those, and the optional per-wheel camber.
TIMED_INPUTS: Final[tuple[str, ...]] = VEHICLE_INPUTS + ('camber',)
#: Largest steer angle magnitude accepted (exclusive), rad.
STEER_LIMIT: Final[float] = 0.5 * math.pi

#: the patch keys of the derived wheel state (node and replay put them in front of the
#: model's patch columns)
STATE_KEYS: Final[tuple[str, ...]] = ('wheel_state.vx', 'wheel_state.slip',
                                      'wheel_state.alpha', 'wheel_state.fz',
                                      'wheel_state.steer', 'wheel_state.wheel_speed')

_NEVER: Final[int] = -1
_NAN: Final[float] = float('nan')


def effective_timeout(values: Mapping[str, Any], name: str) -> float:
    """The timeout of input ``name`` [s] from node settings: ``timeout.<name>`` when it is
    >= 0 (0 = never stale), else ``input_timeout``."""
    own = float(values.get('timeout.' + name, -1.0))
    return own if own >= 0.0 else float(values['input_timeout'])


class VehicleInput(NamedTuple):
    """The inputs of one computation for the whole vehicle."""

    stamp_ns: int                     #: header stamp of the trigger (timer: tick time)
    t_ns: int                         #: decision (receive) time
    vx: float                         #: body velocity, base frame [m/s]
    vy: float
    yaw_rate: float                   #: [rad/s]
    wheel_speed: tuple[float, ...]    #: spin speed per wheel [rad/s]; NaN if unknown
    steer: tuple[float, ...]          #: road-wheel steer per wheel [rad]; NaN if unknown
    ax: float                         #: body acceleration [m/s^2] (0 without an IMU)
    ay: float
    active: tuple[bool, ...]          #: per wheel: False = a stale input withholds it
    camber: tuple[float, ...] = ()    #: per wheel [rad] (0 until one is received)


@dataclass
class _Joint:
    value: float = _NAN
    t_ns: int = _NEVER
    seq: int = _NEVER
    received: int = 0


@dataclass
class VehicleSync:
    """The vehicle-input alignment state machine (see the module docstring).

    ``wheel_joints[i]`` is the JointState name of wheel ``i``'s spin joint (its velocity is
    used), ``steer_joints[i]`` that of its steer joint (position), '' for an unsteered
    wheel. ``timeouts`` maps ``odom``, ``joint_states``, ``imu`` to seconds (0 = never
    stale).
    """

    wheels: Sequence[str]
    wheel_joints: Sequence[str]
    steer_joints: Sequence[str]
    policy: str = 'all_inputs'
    timeouts: dict[str, float] = field(default_factory=lambda: dict.fromkeys(TIMED_INPUTS,
                                                                              0.5))
    #: last problem per subject ('odom', 'imu', a joint name, 'joint_states'), for diagnostics
    problems: dict[str, str] = field(default_factory=dict)
    #: how many messages were received, per input
    received: dict[str, int] = field(default_factory=lambda: dict.fromkeys(TIMED_INPUTS, 0))
    #: decisions withheld because odometry or the IMU was stale
    withheld_stale: int = 0
    outputs: int = 0

    def __post_init__(self) -> None:
        self.wheels = tuple(self.wheels)
        self.wheel_joints = tuple(self.wheel_joints)
        self.steer_joints = tuple(self.steer_joints)
        n = len(self.wheels)
        if not n:
            raise ValueError('wheels is empty: need at least one wheel')
        if len(self.wheel_joints) != n or len(self.steer_joints) != n:
            raise ValueError(f'{n} wheels but {len(self.wheel_joints)} wheel_joints and '
                             f'{len(self.steer_joints)} steer_joints')
        if self.policy not in POLICIES:
            raise ValueError(f'publish_on {self.policy!r} is not one of {", ".join(POLICIES)}')
        if any(not j for j in self.wheel_joints):
            raise ValueError(f'wheel_joints {list(self.wheel_joints)!r}: every wheel needs a '
                             'spin joint name')
        #: spin joints (velocity) and steer joints (position) by name
        self._spin: dict[str, _Joint] = {j: _Joint() for j in self.wheel_joints}
        self._steer: dict[str, _Joint] = {j: _Joint() for j in self.steer_joints if j}
        self._timeout_ns: dict[str, int] = {}
        for name in TIMED_INPUTS:
            self.set_timeout(name, float(self.timeouts.get(name, 0.5)))
        #: per wheel: the latest camber (optional ``<wheel>/camber`` topics)
        self._camber: list[_Joint] = [_Joint(value=0.0) for _ in self.wheels]
        self._seq = 0
        self._last_output_seq = _NEVER
        self._odom = (0, 0.0, 0.0, 0.0)      # stamp, vx, vy, yaw rate
        self._odom_t = _NEVER
        self._odom_seq = _NEVER
        self._imu = (0.0, 0.0)
        self._imu_t = _NEVER
        self._joint_messages = 0
        self._first_joint_t = _NEVER

    # --- configuration --------------------------------------------------------------------

    def set_timeout(self, name: str, seconds: float) -> None:
        """Timeout of one input [s]; 0 = never stale."""
        if name not in TIMED_INPUTS:
            raise ValueError(f'unknown input {name!r}; known: {", ".join(TIMED_INPUTS)}')
        if not (seconds >= 0.0 and math.isfinite(seconds)):
            raise ValueError(f'{name} timeout {seconds!r} s must be >= 0 (0 = never stale)')
        self.timeouts[name] = seconds
        self._timeout_ns[name] = int(round(seconds * 1e9))

    # --- events -----------------------------------------------------------------------------

    def feed_odom(self, stamp_ns: int, vx: float, vy: float, yaw_rate: float,
                  t_ns: int) -> VehicleInput | None:
        """Record an odometry message; return the computation due now, if any."""
        self.received['odom'] += 1
        if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(yaw_rate)):
            self.problems['odom'] = (f'twist not finite: linear.x={vx!r}, linear.y={vy!r}, '
                                     f'angular.z={yaw_rate!r}')
        else:
            self.problems.pop('odom', None)
        self._seq += 1
        self._odom = (stamp_ns, vx, vy, yaw_rate)
        self._odom_t = t_ns
        self._odom_seq = self._seq
        return self._decide(stamp_ns, t_ns)

    def feed_joints(self, stamp_ns: int, names: Sequence[str], position: Sequence[float],
                    velocity: Sequence[float], t_ns: int) -> VehicleInput | None:
        """Record a joint-state message (joints by name, any order, any subset)."""
        self.received['joint_states'] += 1
        self._seq += 1
        seq = self._seq
        n = len(names)
        velocity_ok = len(velocity) == n
        position_ok = len(position) == n
        if n and not velocity_ok and len(velocity):
            self.problems['joint_states'] = (f'velocity has {len(velocity)} entries for {n} '
                                             'names: velocities ignored')
        elif n and not position_ok and len(position):
            self.problems['joint_states'] = (f'position has {len(position)} entries for {n} '
                                             'names: positions ignored')
        else:
            self.problems.pop('joint_states', None)
        used = False
        spin, steer = self._spin, self._steer
        for i, name in enumerate(names):
            joint = spin.get(name)
            if joint is not None and velocity_ok:
                joint.value = float(velocity[i])
                joint.t_ns, joint.seq = t_ns, seq
                joint.received += 1
                used = True
            joint = steer.get(name)
            if joint is not None and position_ok:
                value = float(position[i])
                if not abs(value) < STEER_LIMIT:   # the kinematics reject it (status)
                    self.problems[name] = (f'steer joint {name} at {value!r} rad '
                                           f'({math.degrees(value):.1f} deg) is beyond +-90 deg')
                elif name in self.problems:
                    del self.problems[name]
                joint.value = value
                joint.t_ns, joint.seq = t_ns, seq
                joint.received += 1
                used = True
        if not used:
            return None
        if not self._joint_messages:
            self._first_joint_t = t_ns
        self._joint_messages += 1
        return self._decide(stamp_ns, t_ns)

    def feed_imu(self, stamp_ns: int, ax: float, ay: float, t_ns: int) -> None:
        """Record an IMU message (never triggers a computation)."""
        self.received['imu'] += 1
        if not (math.isfinite(ax) and math.isfinite(ay)):
            self.problems['imu'] = f'linear_acceleration not finite: x={ax!r}, y={ay!r}'
        else:
            self.problems.pop('imu', None)
        self._imu = (ax, ay)
        self._imu_t = t_ns

    def feed_camber(self, wheel: int, value: float, t_ns: int) -> None:
        """Record the camber [rad] of wheel ``wheel`` (index; never triggers). From the
        first camber message on, a stale camber (``timeout.camber``) withholds its wheel, as
        with the wheel topics."""
        self.received['camber'] += 1
        c = self._camber[wheel]
        c.value = value
        c.t_ns = t_ns
        c.seq = 0
        c.received += 1

    def tick(self, t_ns: int) -> VehicleInput | None:
        """Timer decision: a computation from the latest values, stamped ``t_ns``."""
        if self._odom_seq == _NEVER or not self._joint_messages:
            return None
        return self._build(t_ns, t_ns)

    # --- state ------------------------------------------------------------------------------

    def missing_joints(self) -> list[str]:
        """Configured joints never received."""
        return [j for j, s in [*self._spin.items(), *self._steer.items()] if s.seq == _NEVER]

    def stale(self, t_ns: int) -> list[str]:
        """Inputs (``odom``, ``imu``) and joints that are stale at ``t_ns``."""
        out = []
        if self._odom_t != _NEVER and self._is_stale('odom', self._odom_t, t_ns):
            out.append('odom')
        if self._imu_t != _NEVER and self._is_stale('imu', self._imu_t, t_ns):
            out.append('imu')
        out += [j for j, s in [*self._spin.items(), *self._steer.items()]
                if s.seq != _NEVER and self._is_stale('joint_states', s.t_ns, t_ns)]
        out += [f'{w}/camber' for w, c in zip(self.wheels, self._camber, strict=True)
                if c.seq != _NEVER and self._is_stale('camber', c.t_ns, t_ns)]
        return out

    def ages(self, t_ns: int) -> dict[str, float]:
        """Age [s] of the latest odometry, IMU and joint-state message received."""
        out = {}
        if self._odom_t != _NEVER:
            out['odom'] = (t_ns - self._odom_t) * 1e-9
        joint_t = max([s.t_ns for s in [*self._spin.values(), *self._steer.values()]],
                      default=_NEVER)
        if joint_t != _NEVER:
            out['joint_states'] = (t_ns - joint_t) * 1e-9
        if self._imu_t != _NEVER:
            out['imu'] = (t_ns - self._imu_t) * 1e-9
        return out

    # --- decisions --------------------------------------------------------------------------

    def _is_stale(self, name: str, received_ns: int, t_ns: int) -> bool:
        timeout = self._timeout_ns[name]
        return bool(timeout) and t_ns - received_ns > timeout

    def _decide(self, stamp_ns: int, t_ns: int) -> VehicleInput | None:
        policy = self.policy
        if policy == 'timer' or self._odom_seq == _NEVER or not self._joint_messages:
            return None
        if t_ns - self._first_joint_t <= self._timeout_ns['joint_states'] and any(
                j.seq == _NEVER for j in [*self._spin.values(), *self._steer.values()]):
            return None   # a joint not yet received: waited for (module docstring)
        if policy == 'all_inputs':
            last = self._last_output_seq
            if self._odom_seq <= last:
                return None
            for joint in [*self._spin.values(), *self._steer.values()]:
                if joint.seq == _NEVER or self._is_stale('joint_states', joint.t_ns, t_ns):
                    continue   # not tracked: never received, or stale (withheld below)
                if joint.seq <= last:
                    return None
        return self._build(stamp_ns, t_ns)

    def _build(self, stamp_ns: int, t_ns: int) -> VehicleInput | None:
        if self._is_stale('odom', self._odom_t, t_ns) or (
                self._imu_t != _NEVER and self._is_stale('imu', self._imu_t, t_ns)):
            self.withheld_stale += 1
            return None
        spin, steer = self._spin, self._steer
        speeds = []
        steers = []
        active = []
        usable = False     # a wheel whose joints are all received and fresh
        cambers = []
        for wheel_joint, steer_joint, camber in zip(self.wheel_joints, self.steer_joints,
                                                    self._camber, strict=True):
            cambers.append(camber.value)
            s = spin[wheel_joint]
            stale = s.seq != _NEVER and self._is_stale('joint_states', s.t_ns, t_ns)
            seen = s.seq != _NEVER
            speeds.append(s.value)
            if steer_joint:
                d = steer[steer_joint]
                steers.append(d.value)
                stale = stale or (d.seq != _NEVER
                                  and self._is_stale('joint_states', d.t_ns, t_ns))
                seen = seen and d.seq != _NEVER
            else:
                steers.append(0.0)
            if camber.seq != _NEVER and self._is_stale('camber', camber.t_ns, t_ns):
                stale = True
            active.append(not stale)
            usable = usable or (seen and not stale)
        if not usable:   # every wheel's joints stale or missing: wait for joint states
            self.withheld_stale += 1
            return None
        self._last_output_seq = self._seq
        self.outputs += 1
        _, vx, vy, yaw_rate = self._odom
        ax, ay = self._imu
        return VehicleInput(stamp_ns, t_ns, vx, vy, yaw_rate, tuple(speeds), tuple(steers),
                            ax, ay, tuple(active), tuple(cambers))


def derive_samples(vehicle: Vehicle, trigger: VehicleInput
                   ) -> tuple[list[Sample], dict[str, list[float]], list[tuple[int, int]]]:
    """One computation: ``wheel_states`` for ``trigger``, then (the ``Sample`` of every
    active wheel the kinematics accept, stamped with the trigger stamp; their derived-state
    columns ``STATE_KEYS``; ``[(wheel index, status code)]`` of the active wheels the
    kinematics reject). The node and the replay both call this."""
    states = wheel_states(vehicle, vx=trigger.vx, vy=trigger.vy, yaw_rate=trigger.yaw_rate,
                          wheel_speed=np.asarray(trigger.wheel_speed, dtype=np.float64),
                          steer=np.asarray(trigger.steer, dtype=np.float64),
                          ax=trigger.ax, ay=trigger.ay)
    vx: list[float] = states.vx.tolist()
    slip: list[float] = states.slip.tolist()
    alpha: list[float] = states.alpha.tolist()
    fz: list[float] = states.fz.tolist()
    status: list[int] = states.status.tolist()
    samples = []
    columns: dict[str, list[float]] = {k: [] for k in STATE_KEYS}
    rejected = []
    for i, wheel in enumerate(vehicle.wheels):
        if not trigger.active[i]:
            continue
        if status[i]:
            rejected.append((i, int(status[i])))
            continue
        samples.append(Sample(wheel, trigger.stamp_ns, float(vx[i]), float(slip[i]),
                              float(alpha[i]), float(fz[i]),
                              trigger.camber[i] if trigger.camber else 0.0))
        for key, value in zip(STATE_KEYS, (vx[i], slip[i], alpha[i], fz[i], trigger.steer[i],
                                           trigger.wheel_speed[i]), strict=True):
            columns[key].append(float(value))
    return samples, columns, rejected
