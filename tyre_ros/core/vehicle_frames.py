"""Tyre forces in the vehicle's base frame: contact frames and the total wrench.

Wheel ``i``'s contact frame sits at the contact point ``(x_i, y_i, 0)`` of the base frame
(REP-103 axes; the base frame origin is on the ground plane, as the vehicle description's
``cg_height`` assumes), turned about z by the wheel's steer angle ``delta_i``, z up: the ISO-W
frame in which the tyre model gives its forces. A tyre wrench (F, M) in that frame is, in
the base frame,

    F_b = Rz(delta) F,    M_b = Rz(delta) M + r x F_b,    r = (x_i, y_i, 0).

``vehicle_wrench`` sums these over the wheels: the force the road applies to the vehicle
through its tyres and its moment about the base-frame origin (force.z is the total load).
Plain float arithmetic in a fixed order: the node and the replay get the same bits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple


class Wrench(NamedTuple):
    fx: float
    fy: float
    fz: float
    mx: float
    my: float
    mz: float


class ContactPose(NamedTuple):
    """A contact frame in the base frame: translation and a rotation about z
    (quaternion ``(0, 0, qz, qw)``)."""

    x: float
    y: float
    z: float
    qz: float
    qw: float


def contact_poses(wheel_x: Sequence[float], wheel_y: Sequence[float],
                  steer: Sequence[float]) -> list[ContactPose]:
    """The contact frame of each wheel (NaN steer gives a NaN rotation)."""
    return [ContactPose(float(x), float(y), 0.0, math.sin(0.5 * d), math.cos(0.5 * d))
            for x, y, d in zip(wheel_x, wheel_y, steer, strict=True)]


def wheel_wrench_in_base(x: float, y: float, steer: float, w: Wrench) -> Wrench:
    """One tyre's wrench turned into the base frame, moment about the base origin."""
    c, s = math.cos(steer), math.sin(steer)
    fx = c * w.fx - s * w.fy
    fy = s * w.fx + c * w.fy
    fz = w.fz
    mx = c * w.mx - s * w.my + y * fz
    my = s * w.mx + c * w.my - x * fz
    mz = w.mz + x * fy - y * fx
    return Wrench(fx, fy, fz, mx, my, mz)


def vehicle_wrench(wheel_x: Sequence[float], wheel_y: Sequence[float],
                   steer: Sequence[float], wrenches: Sequence[Wrench]) -> Wrench:
    """The sum of the tyre wrenches in the base frame, about the base-frame origin (the
    terms of ``wheel_wrench_in_base``, summed in wheel order)."""
    sfx = sfy = sfz = smx = smy = smz = 0.0
    cos, sin = math.cos, math.sin
    for x, y, d, w in zip(wheel_x, wheel_y, steer, wrenches, strict=True):
        c, s = cos(d), sin(d)
        fx = c * w[0] - s * w[1]
        fy = s * w[0] + c * w[1]
        fz = w[2]
        sfx += fx
        sfy += fy
        sfz += fz
        smx += c * w[3] - s * w[4] + y * fz
        smy += s * w[3] + c * w[4] - x * fz
        smz += w[5] + x * fy - y * fx
    return Wrench(sfx, sfy, sfz, smx, smy, smz)
