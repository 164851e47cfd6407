"""``core.sync_columns.align_window``: a stream fed window by window (any cut, empty and
one-event windows, the state threaded) gives exactly the samples of ``align`` on the whole
stream and of ``InputSync`` fed event by event, bit for bit, for every policy; the state
after each window is ``InputSync``'s (received, last time, last value, refreshed since the
last sample). Streams: random events (duplicates, gaps, stale inputs, equal stamps, times
out of order, camber from late on, per-input timeouts incl. 0, a constant, -0.0 and NaN
values) and recorder-like rounds (one event per input per tick with drops, repeats and
gaps: the ``all_inputs`` chain's block path); run with the chain's block sizes and the long
window's part size at their defaults and made small (block boundaries, re-anchoring, the
sample-by-sample walk, parts of a window)."""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Iterator
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tyre_ros.core import sync_columns as sc
from tyre_ros.core.sync import ALL_INPUTS, POLICIES, InputSync
from tyre_ros.core.sync_columns import AlignState, align, align_window, timeouts_ns

WHEELS = ('fl', 'fr', 'rl')
CAMBER = ALL_INPUTS.index('camber')
VALUES = [0.0, -0.0, 1.5, -2.0, 7.25, float('nan')]

#: the chain's tuning, (first block, min block, max block, blocks before the walk, min mean
#: block, long-window part): defaults, tiny blocks, always the walk, tiny parts
MODES = {
    'default': {},
    'tiny-blocks': dict(_BLOCK0=2, _BLOCK_MIN=1, _BLOCK_MAX=3, _BLOCKS_BEFORE_WALK=10 ** 6),
    'walk': dict(_BLOCKS_BEFORE_WALK=0, _MIN_MEAN_BLOCK=10 ** 9),
    'walk-later': dict(_BLOCK0=2, _BLOCK_MIN=1, _BLOCKS_BEFORE_WALK=2, _MIN_MEAN_BLOCK=3),
    'parts': dict(_SUB_WINDOW=5, _BLOCK0=3, _BLOCK_MIN=1),
}


@contextlib.contextmanager
def mode(name: str) -> Iterator[None]:
    with contextlib.ExitStack() as stack:
        for attr, value in MODES[name].items():
            stack.enter_context(mock.patch.object(sc, attr, value))
        yield


# --- streams ---------------------------------------------------------------------------------

@st.composite
def random_events(draw: st.DrawFn, n_wheels: int) -> list[tuple[int, int, float, int]]:
    n = draw(st.integers(0, 50))
    camber_from = draw(st.integers(0, n + 1))         # camber appears late (or never)
    shuffled = draw(st.integers(0, 9)) == 0            # receive times out of order
    events = []
    t = 0
    for i in range(n):
        t += draw(st.sampled_from([0, 0, 1, 10, 100, 400, 1000, 5000]))  # equal stamps, gaps
        w = draw(st.integers(0, n_wheels - 1))
        k = draw(st.integers(0, len(ALL_INPUTS) - 1))
        if k == CAMBER and i < camber_from:
            k = draw(st.integers(0, CAMBER - 1))
        stamp = t if not shuffled else draw(st.integers(0, 20000))
        events.append((w, k, draw(st.sampled_from(VALUES)), stamp))
    return events


@st.composite
def round_events(draw: st.DrawFn, n_wheels: int) -> list[tuple[int, int, float, int]]:
    """A recorder's ticks: each wheel's inputs once a tick (order drawn once or per tick,
    wheel-major or interleaved), with a few drops, repeats and gaps."""
    ticks = draw(st.integers(1, 40))
    inputs = list(range(CAMBER + (1 if draw(st.booleans()) else 0)))
    camber_from = draw(st.integers(0, ticks))
    interleaved = draw(st.booleans())
    order = draw(st.permutations(inputs))
    vary = draw(st.booleans())
    p_odd = draw(st.sampled_from([0.0, 0.02, 0.1]))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    events = []
    t = 0
    for tick in range(ticks):
        t += int(rng.choice([200, 200, 200, 3000])) if p_odd else 200
        names = list(rng.permutation(inputs)) if vary else list(order)
        names = [k for k in names if k != CAMBER or tick >= camber_from]
        pairs = ([(w, k) for k in names for w in range(n_wheels)] if interleaved
                 else [(w, k) for w in range(n_wheels) for k in names])
        for w, k in pairs:
            copies = 1
            if p_odd and rng.random() < p_odd:
                copies = int(rng.choice([0, 2]))
            for _ in range(copies):
                events.append((w, int(k), float(rng.choice(VALUES[:5])),
                               t + int(rng.integers(0, 3))))
    return events


@st.composite
def streams(draw: st.DrawFn) -> dict:
    n_wheels = draw(st.integers(1, len(WHEELS)))
    events = draw(st.one_of(random_events(n_wheels), round_events(n_wheels)))
    default = draw(st.sampled_from([0.0005, 0.002, 1.0]))    # s; stale at 0.5 / 2 us
    own = {}
    for name in ALL_INPUTS:
        choice = draw(st.sampled_from([None, None, None, 0.0, 0.001]))
        if choice is not None:
            own[name] = choice
    constants = {}
    if draw(st.integers(0, 3)) == 0:
        w = draw(st.integers(0, n_wheels - 1))
        k = draw(st.integers(0, len(ALL_INPUTS) - 1))
        constants[(w, k)] = draw(st.sampled_from([4000.0, -0.0]))
        events = [e for e in events if (e[0], e[1]) != (w, k)]
    n_ticks = draw(st.integers(0, 12))
    ticks = sorted(draw(st.lists(st.integers(0, len(events)), min_size=n_ticks,
                                 max_size=n_ticks)))
    tick_t = [(events[a - 1][3] if a else 0) + draw(st.sampled_from([0, 1, 300, 2000]))
              for a in ticks]
    return dict(n_wheels=n_wheels, events=events, default=default, own=own,
                constants=constants, ticks=ticks, tick_t=tick_t)


@st.composite
def windows(draw: st.DrawFn, s: dict) -> list[tuple[int, int, list[int]]]:
    """Random cuts of the stream: (lo, hi, the ticks fed in it); empty windows, one-event
    windows; a tick on a cut goes to either window."""
    n = len(s['events'])
    style = draw(st.sampled_from(['random', 'random', 'single', 'whole']))
    if style == 'single':
        cuts = list(range(n + 1)) if n else [0, 0]
    elif style == 'whole':
        cuts = [0, n]
    else:
        inner = draw(st.lists(st.integers(0, n), max_size=8))
        cuts = [0] + sorted(inner) + [n]
    spans = list(zip(cuts[:-1], cuts[1:], strict=True))
    tick_of: list[list[int]] = [[] for _ in spans]
    j = 0
    for ti, a in enumerate(s['ticks']):
        while spans[j][1] < a:
            j += 1
        if spans[j][1] == a and j + 1 < len(spans) and draw(st.booleans()):
            j += 1   # at a cut: the next window (its local after is 0)
        tick_of[j].append(ti)
    return [(lo, hi, tick_of[j]) for j, (lo, hi) in enumerate(spans)]


# --- the two sides -----------------------------------------------------------------------------

def _row(pos: int, w: int, t: int, values: tuple[float, ...]) -> tuple[int, int, int, bytes]:
    return (pos, w, t, struct.pack('<5d', *values))


def input_sync(policy: str, s: dict, wins: list[tuple[int, int, list[int]]]
               ) -> tuple[list[tuple], list[dict[str, np.ndarray]]]:
    """InputSync fed the stream one event at a time (ticks before their ``after``-th
    event); its samples and its state at the end of each window."""
    wheels = WHEELS[:s['n_wheels']]
    sync = InputSync(wheels, policy=policy, input_timeout=s['default'])
    for name, seconds in s['own'].items():
        sync.set_timeout(name, seconds)
    for (w, k), v in s['constants'].items():
        sync.set_constant(wheels[w], ALL_INPUTS[k], v)
    out: list[tuple] = []
    states = []

    def tick(ti: int) -> None:
        for x in sync.tick(s['tick_t'][ti]):
            out.append(_row(ti, wheels.index(x.wheel), x.t_ns,
                            (x.speed, x.slip, x.alpha, x.fz, x.camber)))

    for lo, hi, ticks in wins:
        ticks = ticks if policy == 'timer' else []
        q = 0
        for i in range(lo, hi):
            while q < len(ticks) and s['ticks'][ticks[q]] <= i:
                tick(ticks[q])
                q += 1
            w, k, v, t = s['events'][i]
            x = sync.feed(wheels[w], ALL_INPUTS[k], v, t)
            if x is not None:
                out.append(_row(i, w, x.t_ns, (x.speed, x.slip, x.alpha, x.fz, x.camber)))
        for ti in ticks[q:]:
            tick(ti)
        shape = (len(wheels), len(ALL_INPUTS))
        snap = {f: np.zeros(shape, dtype=d) for f, d in
                (('received', bool), ('t_ns', np.int64), ('value', float),
                 ('refreshed', bool))}
        for w, name in enumerate(wheels):
            wi = sync.wheels[name]
            for k, inp in enumerate(ALL_INPUTS):
                snap['received'][w, k] = wi.seq[inp] != -1
                snap['t_ns'][w, k] = wi.t_ns[inp]
                snap['value'][w, k] = wi.value[inp]
                snap['refreshed'][w, k] = wi.seq[inp] > wi.last_output_seq
        states.append(snap)
    return out, states


def columns(events: list[tuple[int, int, float, int]]) -> tuple[np.ndarray, ...]:
    a = np.asarray([e[0] for e in events], dtype=np.int64)
    b = np.asarray([e[1] for e in events], dtype=np.int64)
    c = np.asarray([e[2] for e in events], dtype=np.float64)
    d = np.asarray([e[3] for e in events], dtype=np.int64)
    return a, b, c, d


def rows(got: sc.Aligned) -> list[tuple]:
    assert got.values.shape == (got.position.size, len(ALL_INPUTS))
    return [(int(p), int(w), int(t), np.ascontiguousarray(v, dtype='<f8').tobytes())
            for p, w, t, v in zip(got.position, got.wheel, got.t_ns, got.values,
                                  strict=True)]


def windowed(policy: str, s: dict, wins: list[tuple[int, int, list[int]]]
             ) -> tuple[list[tuple], list[AlignState]]:
    w, k, v, t = columns(s['events'])
    tmo = timeouts_ns(s['default'], s['own'])
    state = AlignState.initial(s['n_wheels'])
    out: list[tuple] = []
    states = []
    for lo, hi, ticks in wins:
        ticks = ticks if policy == 'timer' else []
        got, state = align_window(
            policy, s['n_wheels'], w[lo:hi], k[lo:hi], v[lo:hi], t[lo:hi], tmo, state,
            constants=s['constants'], tick_after=[s['ticks'][i] - lo for i in ticks],
            tick_t_ns=[s['tick_t'][i] for i in ticks], base=lo,
            tick_base=ticks[0] if ticks else 0)
        out += rows(got)
        states.append(state)
    return out, states


def whole(policy: str, s: dict) -> list[tuple]:
    w, k, v, t = columns(s['events'])
    timer = policy == 'timer'
    return rows(align(policy, s['n_wheels'], w, k, v, t, timeouts_ns(s['default'], s['own']),
                      constants=s['constants'], tick_after=s['ticks'] if timer else [],
                      tick_t_ns=s['tick_t'] if timer else []))


def same_state(got: AlignState, ref: dict[str, np.ndarray], constants: dict) -> None:
    mask = np.ones(ref['received'].shape, dtype=bool)
    for (w, k) in constants:      # constants: not InputSync's business (state untouched)
        mask[w, k] = False
    assert np.array_equal(got.received[mask], ref['received'][mask])
    assert np.array_equal(got.t_ns[mask], ref['t_ns'][mask])
    assert got.value[mask].tobytes() == ref['value'][mask].tobytes()
    assert np.array_equal(got.refreshed[mask], ref['refreshed'][mask])


# --- the properties ----------------------------------------------------------------------------

@pytest.mark.parametrize('chain', list(MODES))
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), policy=st.sampled_from(POLICIES))
def test_windows_equal_whole_and_input_sync(chain: str, data: st.DataObject,
                                            policy: str) -> None:
    s = data.draw(streams())
    wins = data.draw(windows(s))
    with mode(chain):
        got, states = windowed(policy, s, wins)
        full = whole(policy, s)
    ref, ref_states = input_sync(policy, s, wins)
    assert got == ref
    assert full == ref
    for a, b in zip(states, ref_states, strict=True):
        same_state(a, b, s['constants'])


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_one_event_windows_all_inputs(data: st.DataObject) -> None:
    """Every cut: the carried state alone decides each sample (all_inputs' refreshed)."""
    s = data.draw(streams())
    wins = [(i, i + 1, []) for i in range(len(s['events']))]
    got, states = windowed('all_inputs', s, wins)
    ref, ref_states = input_sync('all_inputs', s, wins)
    assert got == ref
    for a, b in zip(states, ref_states, strict=True):
        same_state(a, b, s['constants'])


def test_carrying_events_is_wrong_carrying_the_state_is_right() -> None:
    """docs/replay_performance.md's counterexample (all_inputs, 0.5 s timeouts, one wheel):
    the four inputs at 0 s (a sample), camber at 0.1 s (its first), the four at 1 s
    (withheld: camber is needed from its first event and is stale), camber at 3 s
    (withheld: the others are stale), a cut, then the four at 3.1 s (a sample). Carrying
    only camber's last event across the cut hid the 0.1 s one and gave a sample at the 1 s
    fz; the state gives the samples at events 3 and 13 only, for every cut."""
    s_ = 1_000_000_000
    events = ([(0, k, float(k + 1), 0) for k in range(4)] + [(0, CAMBER, 0.01, s_ // 10)]
              + [(0, k, float(k + 11), s_) for k in range(4)] + [(0, CAMBER, 0.02, 3 * s_)]
              + [(0, k, float(k + 21), 3 * s_ + s_ // 10) for k in range(4)])
    s = dict(n_wheels=1, events=events, default=0.5, own={}, constants={}, ticks=[],
             tick_t=[])
    ref, _ = input_sync('all_inputs', s, [(0, len(events), [])])
    assert [r[0] for r in ref] == [3, 13]
    assert whole('all_inputs', s) == ref
    for cut in range(len(events) + 1):
        for chain in MODES:
            with mode(chain):
                got, _ = windowed('all_inputs', s, [(0, cut, []), (cut, len(events), [])])
            assert got == ref, (cut, chain)
    # the carry-over by events: the window after the cut at 10 fed the last event of each
    # input after the sample (events 5-9) and the next window: an extra sample at the fz
    w, k, v, t = columns(events[5:])
    carried = align('all_inputs', 1, w, k, v, t, timeouts_ns(0.5))
    assert carried.position.tolist() == [3, 8]    # = events 8 (the 1 s fz) and 13


def test_long_recorder_stream_in_parts() -> None:
    """More than one part of a long window (2^18 events): a recorder's stream with a few
    drops, repeats and a stale gap, one call and windows of 2^16, = InputSync."""
    rng = np.random.default_rng(3)
    n_wheels, ticks = 2, 2 ** 18 // 8 + 3000
    w = np.tile(np.repeat(np.arange(n_wheels), 4), ticks)
    k = np.tile(np.arange(4), n_wheels * ticks)
    t = np.repeat(np.arange(ticks, dtype=np.int64) * 2_000_000, n_wheels * 4)
    t[t.size // 2:] += 2_000_000_000                     # a 2 s gap: stale inputs
    copies = rng.choice([0, 1, 2], size=w.size, p=[0.001, 0.998, 0.001])
    w, k, t = np.repeat(w, copies), np.repeat(k, copies), np.repeat(t, copies)
    v = rng.uniform(-1, 1, w.size)
    events = list(zip(w.tolist(), k.tolist(), v.tolist(), t.tolist(), strict=True))
    s = dict(n_wheels=n_wheels, events=events, default=0.5, own={}, constants={}, ticks=[],
             tick_t=[])
    for policy in ('all_inputs', 'any_input'):
        ref, _ = input_sync(policy, s, [(0, len(events), [])])
        assert len(ref) > (ticks * n_wheels if policy == 'all_inputs' else w.size) * 0.9
        assert whole(policy, s) == ref
        cuts = list(range(0, len(events), 1 << 16)) + [len(events)]
        got, _ = windowed(policy, s, [(a, b, []) for a, b in zip(cuts[:-1], cuts[1:],
                                                                 strict=True)])
        assert got == ref


def test_values_keep_their_bits() -> None:
    """-0.0 and NaN carried across windows and from constants come out bit for bit."""
    nan = struct.unpack('<d', struct.pack('<Q', 0x7FF8_0000_0000_1234))[0]
    events = [(0, 0, -0.0, 0), (0, 1, nan, 0), (0, 2, 1.0, 0), (0, 3, 2.0, 0),
              (0, CAMBER, -0.0, 0), (0, 0, 3.0, 5), (0, 1, 4.0, 5), (0, 2, 5.0, 5),
              (0, 3, 6.0, 5), (0, 0, 7.0, 9)]
    s = dict(n_wheels=2, events=events, default=1.0, own={}, constants={(1, 3): -0.0},
             ticks=[], tick_t=[])
    for policy in ('all_inputs', 'any_input'):
        ref, _ = input_sync(policy, s, [(0, len(events), [])])
        assert ref and whole(policy, s) == ref
        got, _ = windowed(policy, s, [(0, 4, []), (4, 5, []), (5, 5, []), (5, 10, [])])
        assert got == ref


def test_errors_name_the_thing() -> None:
    w, k, v, t = columns([(0, 0, 1.0, 0)])
    tmo = timeouts_ns(0.5)
    with pytest.raises(ValueError, match='state.received has shape'):
        align_window('all_inputs', 2, w, k, v, t, tmo, AlignState.initial(1))
    with pytest.raises(ValueError, match='speed of wheel 0 is a constant'):
        align_window('any_input', 1, w, k, v, t, tmo, AlignState.initial(1),
                     constants={(0, 0): 1.0})
    with pytest.raises(ValueError, match=r'tick_after must lie in \[0, 1\]'):
        align_window('timer', 1, w, k, v, t, tmo, AlignState.initial(1), tick_after=[2],
                     tick_t_ns=[0])
    with pytest.raises(ValueError, match='out of range'):
        align_window('timer', 1, w - 1, k, v, t, tmo, AlignState.initial(1))
    with pytest.raises(ValueError, match='publish_on'):
        align_window('sometimes', 1, w, k, v, t, tmo, AlignState.initial(1))
