"""Comparing a replay with the wrenches the node recorded in the same bag."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from tyre_ros.bag import Bag, FieldExtractor
from tyre_ros.replay.engine import Replay

WRENCH_FIELDS = ('wrench.force.x', 'wrench.force.y', 'wrench.force.z', 'wrench.torque.x',
                 'wrench.torque.y', 'wrench.torque.z')


@dataclass(frozen=True)
class WheelComparison:
    wheel: str
    recorded: int
    replayed: int
    matched: int          #: recorded messages with a replayed one of the same stamp
    identical: int        #: of those, all six values equal bit for bit
    max_abs_diff: float   #: N or N*m, over matched messages


@dataclass(frozen=True)
class Comparison:
    wheels: tuple[WheelComparison, ...]

    @property
    def identical(self) -> bool:
        return all(w.recorded == w.replayed == w.matched == w.identical for w in self.wheels)

    def text(self) -> str:
        lines = [f'{"wheel":6s} {"recorded":>9s} {"replayed":>9s} {"matched":>8s} '
                 f'{"identical":>9s} {"max |diff|":>11s}']
        for w in self.wheels:
            lines.append(f'{w.wheel:6s} {w.recorded:9d} {w.replayed:9d} {w.matched:8d} '
                         f'{w.identical:9d} {w.max_abs_diff:11.3g}')
        lines.append('replay reproduces the recorded wrenches exactly' if self.identical
                     else 'replay differs from the recording')
        return '\n'.join(lines)


def recorded_wrenches(bag: Bag, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [ns], values [n, 6]) of a recorded WrenchStamped topic."""
    info = bag.topics.get(topic)
    if info is None:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 6))
    raw = [bytes(m.data) for m in bag.messages([topic])]
    sec = FieldExtractor(info.msg_type, info.schema_text, 'header.stamp.sec')
    nsec = FieldExtractor(info.msg_type, info.schema_text, 'header.stamp.nanosec')
    stamps = (sec.extract_many(raw).astype(np.int64) * 1_000_000_000
              + nsec.extract_many(raw).astype(np.int64))
    values = np.column_stack([FieldExtractor(info.msg_type, info.schema_text, f)
                              .extract_many(raw) for f in WRENCH_FIELDS]) if raw else \
        np.zeros((0, 6))
    return stamps, values


def pair_in_order(first: list[int], second: list[int]) -> list[tuple[int, int]]:
    """Index pairs (i, j) with ``first[i] == second[j]``, equal stamps paired in order (a
    coarse or simulated clock gives several samples the same stamp)."""
    queues: dict[int, deque[int]] = {}
    for i, t in enumerate(first):
        queues.setdefault(int(t), deque()).append(i)
    pairs = []
    for j, t in enumerate(second):
        queue = queues.get(int(t))
        if queue:
            pairs.append((queue.popleft(), j))
    return pairs


def compare_with_recorded(bag: Bag, replay: Replay) -> Comparison:
    out = []
    ns = replay.layout.namespace
    for wheel, data in replay.wheels.items():
        stamps, recorded = recorded_wrenches(bag, f'{ns}/{wheel}/wrench')
        mine_t, mine = data.wrenches()
        pairs = pair_in_order(mine_t.tolist(), stamps.tolist())
        identical = sum(int(np.array_equal(mine[i], recorded[j])) for i, j in pairs)
        worst = max((float(np.max(np.abs(mine[i] - recorded[j]))) for i, j in pairs),
                    default=0.0)
        out.append(WheelComparison(wheel, int(stamps.size), int(mine_t.size), len(pairs),
                                   identical, worst))
    return Comparison(tuple(out))
