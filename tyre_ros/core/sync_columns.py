"""``InputSync``'s decisions computed on whole input streams at once (numpy arrays).

The offline replay knows the whole recording in advance, so it need not feed events one by
one: ``align`` takes the stream as columns (wheel index, input index, value, receive time per
event, in receive order) and returns the samples ``InputSync`` would have produced, in the
order it would have produced them, for each policy (``all_inputs``, ``any_input``,
``timer``). The rules are ``core/sync.py``'s, restated on arrays:

* an input is *received* at event ``i`` when the wheel has had one of its events up to ``i``;
  its value and time are those of its last event up to ``i`` (camber: 0 rad before);
* an input is *needed* by a wheel unless it is a constant; camber only from its first event;
* *fresh* at time ``t``: every needed input received, and for each one whose timeout
  ``T`` is not 0, its last receive time ``>= t - T``;
* ``any_input``: a sample at every fresh event of the wheel;
* ``all_inputs``: the next sample after one at event ``o`` is at the first fresh event at or
  after ``r(o)``, the first event by which every needed input with a non-zero timeout has had
  an event after ``o`` (camber only when it was received by ``o``); the first sample is the
  first fresh event. ``r`` and "first fresh event from ``i``" are arrays; only the chain of
  samples is walked, one step a sample;
* ``timer``: at tick ``k`` (after the first ``after[k]`` events), one sample per fresh wheel,
  with the tick time as stamp.

Only one parameter set (the timeouts) for the whole stream: the replay engine uses this for
recordings without live parameter changes and keeps ``InputSync`` for the rest. The tests
hold ``align`` to ``InputSync`` on random streams.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final, NamedTuple

import numpy as np
import numpy.typing as npt

from .sync import ALL_INPUTS, POLICIES, REQUIRED_INPUTS

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]

#: index of camber in ``ALL_INPUTS`` (the one optional input)
CAMBER: Final[int] = ALL_INPUTS.index('camber')
_BIG: Final[int] = np.iinfo(np.int64).max


class Aligned(NamedTuple):
    """The samples, in ``InputSync``'s emission order (by position, then wheel order)."""

    position: IntArray   #: the event (feed policies) or tick (timer) that produced it
    wheel: IntArray      #: wheel index
    t_ns: IntArray       #: decision time
    values: FloatArray   #: [n, 5] inputs in ``ALL_INPUTS`` order


def timeouts_ns(input_timeout: float, own: Mapping[str, float | None] | None = None
                ) -> IntArray:
    """Each input's timeout [ns] as ``InputSync`` rounds them (0 = never stale):
    ``input_timeout`` [s] unless ``own[name]`` is given."""
    default = int(round(input_timeout * 1e9))
    out = np.full(len(ALL_INPUTS), default, dtype=np.int64)
    for k, name in enumerate(ALL_INPUTS):
        seconds = (own or {}).get(name)
        if seconds is not None:
            out[k] = int(round(seconds * 1e9))
    return out


def align(policy: str, n_wheels: int, wheel: npt.ArrayLike, name: npt.ArrayLike,
          value: npt.ArrayLike, t_ns: npt.ArrayLike, timeouts: npt.ArrayLike, *,
          constants: Mapping[tuple[int, int], float] | None = None,
          tick_after: npt.ArrayLike = (), tick_t_ns: npt.ArrayLike = ()) -> Aligned:
    """The samples of a stream of events (see the module docstring).

    ``wheel``/``name`` index the wheels and ``ALL_INPUTS``; ``timeouts`` [ns] per input
    (``timeouts_ns``); ``constants`` fixes (wheel, input) to a value (such inputs must have
    no events); ``tick_after[k]`` is the number of events fed before timer tick ``k``.
    """
    if policy not in POLICIES:
        raise ValueError(f'publish_on {policy!r} is not one of {", ".join(POLICIES)}')
    w_ev = np.asarray(wheel, dtype=np.int64)
    n_ev = np.asarray(name, dtype=np.int64)
    v_ev = np.asarray(value, dtype=np.float64)
    t_ev = np.asarray(t_ns, dtype=np.int64)
    tmo = np.asarray(timeouts, dtype=np.int64)
    if not (w_ev.shape == n_ev.shape == v_ev.shape == t_ev.shape) or w_ev.ndim != 1:
        raise ValueError('wheel, name, value and t_ns must be 1-D arrays of one length')
    if tmo.shape != (len(ALL_INPUTS),) or bool((tmo < 0).any()):
        raise ValueError(f'timeouts must be {len(ALL_INPUTS)} values >= 0 [ns]')
    if w_ev.size and (int(w_ev.min()) < 0 or int(w_ev.max()) >= n_wheels
                      or int(n_ev.min()) < 0 or int(n_ev.max()) >= len(ALL_INPUTS)):
        raise ValueError('wheel or input index out of range')
    consts = dict(constants or {})
    after = np.asarray(tick_after, dtype=np.int64)
    tick_t = np.asarray(tick_t_ns, dtype=np.int64)
    if after.shape != tick_t.shape:
        raise ValueError('tick_after and tick_t_ns must have one length')
    parts: list[tuple[IntArray, IntArray, IntArray, FloatArray]] = []
    for w in range(n_wheels):
        mine = np.flatnonzero(w_ev == w)
        for (cw, cn) in consts:
            if cw == w and bool((n_ev[mine] == cn).any()):
                raise ValueError(f'input {ALL_INPUTS[cn]} of wheel {w} is a constant and has '
                                 'events')
        wheel_consts = {cn: v for (cw, cn), v in consts.items() if cw == w}
        if policy == 'timer':
            part = _timer_wheel(mine, n_ev, v_ev, t_ev, tmo, wheel_consts, after, tick_t)
        else:
            part = _feed_wheel(policy, mine, n_ev, v_ev, t_ev, tmo, wheel_consts)
        pos, t, vals = part
        parts.append((pos, np.full(pos.size, w, dtype=np.int64), t, vals))
    if not parts:
        return Aligned(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64),
                       np.zeros((0, len(ALL_INPUTS))))
    pos = np.concatenate([p[0] for p in parts])
    whl = np.concatenate([p[1] for p in parts])
    order = np.lexsort((whl, pos))
    return Aligned(pos[order], whl[order], np.concatenate([p[2] for p in parts])[order],
                   np.concatenate([p[3] for p in parts])[order])


class _Inputs(NamedTuple):
    needed: list[int]          #: inputs the wheel needs once received (camber: from first)
    events: list[IntArray]     #: per input: global event indices of this wheel's events


def _inputs(mine: IntArray, n_ev: IntArray, consts: Mapping[int, float]) -> _Inputs:
    names = n_ev[mine]
    events = [mine[names == k] for k in range(len(ALL_INPUTS))]
    needed = [k for k in range(len(ALL_INPUTS)) if k not in consts
              and (ALL_INPUTS[k] in REQUIRED_INPUTS or events[k].size)]
    return _Inputs(needed, events)


def _state(at: IntArray, events: IntArray, v_ev: FloatArray, t_ev: IntArray, default: float
           ) -> tuple[npt.NDArray[np.bool_], IntArray, FloatArray]:
    """(received, last time, last value) of one input after the first ``at`` events."""
    k = np.searchsorted(events, at, side='left') - 1
    got = k >= 0
    idx = events[np.where(got, k, 0)] if events.size else np.zeros(at.size, np.int64)
    times = np.where(got, t_ev[idx], -1) if events.size else np.full(at.size, -1, np.int64)
    vals = np.where(got, v_ev[idx], default) if events.size else np.full(at.size, default)
    return got, times, vals


def _state_at_own(mine: IntArray, names: IntArray, k: int, v_ev: FloatArray,
                  t_ev: IntArray) -> tuple[npt.NDArray[np.bool_], IntArray, FloatArray]:
    """``_state`` at each of the wheel's own events (``at = mine + 1``), in one pass: the
    last event of input ``k`` up to each event by a running maximum."""
    last = np.maximum.accumulate(np.where(names == k, np.arange(mine.size), -1))
    got = last >= 0
    idx = mine[np.maximum(last, 0)]
    return got, np.where(got, t_ev[idx], -1), np.where(got, v_ev[idx], 0.0)


def _decide(at: IntArray, when: IntArray, inp: _Inputs, v_ev: FloatArray, t_ev: IntArray,
            tmo: IntArray, consts: Mapping[int, float],
            own: tuple[IntArray, IntArray] | None = None
            ) -> tuple[npt.NDArray[np.bool_], FloatArray]:
    """Fresh (every needed input received and fresh at ``when``) after the first ``at``
    events, and the values then [n, 5]. ``own`` = (the wheel's event indices, their input
    indices) when ``at`` is ``mine + 1``."""
    ok = np.ones(at.size, dtype=bool)
    values = np.zeros((at.size, len(ALL_INPUTS)))
    for k in range(len(ALL_INPUTS)):
        if k in consts:
            values[:, k] = float(consts[k])
            continue
        if own is not None:
            got, times, vals = _state_at_own(own[0], own[1], k, v_ev, t_ev)
        else:
            got, times, vals = _state(at, inp.events[k], v_ev, t_ev, 0.0)
        values[:, k] = vals
        if k not in inp.needed:
            continue
        if k == CAMBER:   # needed from its first event on: before, neither missing nor stale
            before = ~got
            check = got if not tmo[k] else got & (times >= when - tmo[k])
            ok &= before | check
        else:
            ok &= got if not tmo[k] else got & (times >= when - tmo[k])
    return ok, values


def _feed_wheel(policy: str, mine: IntArray, n_ev: IntArray, v_ev: FloatArray, t_ev: IntArray,
                tmo: IntArray, consts: Mapping[int, float]
                ) -> tuple[IntArray, IntArray, FloatArray]:
    m = mine.size
    if not m:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, len(ALL_INPUTS)))
    inp = _inputs(mine, n_ev, consts)
    when = t_ev[mine]
    names = n_ev[mine]
    fresh, values = _decide(mine + 1, when, inp, v_ev, t_ev, tmo, consts, own=(mine, names))
    if policy == 'any_input':
        keep = np.flatnonzero(fresh)
        return mine[keep], when[keep], values[keep]
    # all_inputs: chase the chain of samples through next-sample pointers (local indices)
    local = np.arange(m, dtype=np.int64)
    # r(o): the first local index at which every waited-for input has been refreshed since o;
    # at least o + 1 (an event gives one sample at most; without a waited-for input, every
    # input has a timeout of 0 or is a constant, and the next fresh event is the next sample)
    ready = local + 1
    for k in inp.needed:
        if not tmo[k]:
            continue                              # received once is enough (fresh checks it)
        mask = names == k
        if not mask.any():
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, len(ALL_INPUTS)))
        # the first event of this input after each local index (m: none), a running minimum
        at_or_after = np.minimum.accumulate(np.where(mask, local, m)[::-1])[::-1]
        first_after = np.append(at_or_after[1:], m)
        if k == CAMBER:   # only once received by o; else any later event carries it
            first_after = np.where(local >= at_or_after[0], first_after, 0)
        np.maximum(ready, first_after, out=ready)
    # first fresh local index at or after i (m: none)
    cand = np.where(fresh, local, m)
    first_fresh = np.minimum.accumulate(cand[::-1])[::-1]
    nxt_sample = np.append(first_fresh, m)[np.minimum(ready, m)]
    chain: list[int] = []
    o = int(first_fresh[0])
    step = nxt_sample.tolist()
    while o < m:
        chain.append(o)
        o = step[o]
    keep = np.asarray(chain, dtype=np.int64)
    return mine[keep], when[keep], values[keep]


def _timer_wheel(mine: IntArray, n_ev: IntArray, v_ev: FloatArray, t_ev: IntArray,
                 tmo: IntArray, consts: Mapping[int, float], after: IntArray, tick_t: IntArray
                 ) -> tuple[IntArray, IntArray, FloatArray]:
    inp = _inputs(mine, n_ev, consts)
    fresh, values = _decide(after, tick_t, inp, v_ev, t_ev, tmo, consts)
    keep = np.flatnonzero(fresh)
    return keep.astype(np.int64), tick_t[keep], values[keep]


def stream_columns(events: Sequence[tuple[int, int, float, int]]
                   ) -> tuple[IntArray, IntArray, FloatArray, IntArray]:
    """(wheel, name, value, t_ns) columns from (wheel, name, value, t_ns) tuples."""
    if not events:
        return (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0),
                np.zeros(0, np.int64))
    w, n, v, t = zip(*events, strict=True)
    return (np.asarray(w, dtype=np.int64), np.asarray(n, dtype=np.int64),
            np.asarray(v, dtype=np.float64), np.asarray(t, dtype=np.int64))
