"""The replay's columnar path: a recording's inputs aligned on arrays, not event by event.

For a run with one parameter set (no live change after the start-up snapshot) and steady
dynamics, ``InputSync``'s decisions are computed by ``core.sync_columns.align`` on the whole
event stream (the same samples, property-tested), and each wheel's samples go to the model
in one call, as ``engine._evaluate`` does. Runs with live changes or ``dynamics:
relaxation`` keep the sequential path (segments, resets, call by call).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tyre_ros.core.sync import ALL_INPUTS
from tyre_ros.core.sync_columns import align, timeouts_ns
from tyre_ros.replay.inputs import Events


def applies(pending: Sequence[Any], values: Mapping[str, Any]) -> bool:
    """True when the columnar path gives the sequential path's result: no parameter change
    after the start, steady dynamics."""
    return not pending and str(values.get('dynamics', 'steady')) != 'relaxation'


def node_timeouts(values: Mapping[str, Any]) -> np.ndarray:
    """Per-input timeouts [ns] as ``InputSync.set_timeouts`` sets them from the node's
    settings (``timeout.<input>``: -1 = ``input_timeout``, 0 = never stale)."""
    own: dict[str, float | None] = {}
    for name in ALL_INPUTS:
        value = values.get('timeout.' + name, -1.0)
        seconds = float(value) if isinstance(value, (int, float)) else -1.0
        own[name] = seconds if seconds >= 0.0 else None
    return timeouts_ns(float(values['input_timeout']), own)


def align_events(wheels: Sequence[str], events: Events, policy: str,
                 values: Mapping[str, Any], ticks: Sequence[tuple[int, int]]
                 ) -> dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]:
    """Per wheel: (decision times, inputs by name) of the samples the node computes."""
    index = {w: i for i, w in enumerate(wheels)}
    names = {n: i for i, n in enumerate(ALL_INPUTS)}
    key_wheel = np.asarray([index[w] for w, _ in events.keys], dtype=np.int64)
    key_name = np.asarray([names[n] for _, n in events.keys], dtype=np.int64)
    key = events.key.astype(np.int64)
    constants = {(index[w], names[n]): float(v) for w, n, v in events.constants}
    tick_after = tick_t = np.zeros(0, dtype=np.int64)
    if policy == 'timer' and ticks:
        orders = np.asarray([o for o, _ in ticks], dtype=np.int64)
        tick_t = np.asarray([t for _, t in ticks], dtype=np.int64)
        tick_after = np.searchsorted(events.order, orders, side='right').astype(np.int64)
    got = align(policy, len(wheels),
                key_wheel[key] if key.size else np.zeros(0, np.int64),
                key_name[key] if key.size else np.zeros(0, np.int64),
                events.value, events.t_ns, node_timeouts(values), constants=constants,
                tick_after=tick_after, tick_t_ns=tick_t)
    out: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
    for w, wheel in enumerate(wheels):
        mine = np.flatnonzero(got.wheel == w)
        cols = {name: np.ascontiguousarray(got.values[mine, k])
                for k, name in enumerate(ALL_INPUTS)}
        out[wheel] = (got.t_ns[mine], cols)
    return out
