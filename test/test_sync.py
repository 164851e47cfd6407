"""The pure input-alignment policy (``tyre_ros.core.sync``) the node and the replay tool share."""

from __future__ import annotations

import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tyre_ros.core.sync import REQUIRED_INPUTS, InputSync, Sample

MS = 1_000_000


def tick_values(k: int) -> dict[str, float]:
    return {'speed': 10.0 + k, 'slip': 0.01 * k, 'alpha': -0.001 * k, 'fz': 4000.0 + k}


def feed_tick(sync: InputSync, wheel: str, k: int, t_ns: int,
              order: tuple[str, ...] = REQUIRED_INPUTS) -> list[Sample]:
    values = tick_values(k)
    out = [sync.feed(wheel, name, values[name], t_ns) for name in order]
    return [s for s in out if s is not None]


def test_all_inputs_exactly_one_output_per_tick() -> None:
    sync = InputSync(['fl', 'fr'], 'all_inputs', input_timeout=0.5)
    for k in range(50):
        for wheel in ('fl', 'fr'):
            out = feed_tick(sync, wheel, k, k * 2 * MS)
            assert out == [Sample(wheel, k * 2 * MS, *tick_values(k).values())]
    assert sync.wheels['fl'].outputs == sync.wheels['fr'].outputs == 50


@given(st.lists(st.permutations(REQUIRED_INPUTS), min_size=1, max_size=20))
def test_all_inputs_one_output_per_tick_in_any_order(orders: list[tuple[str, ...]]) -> None:
    sync = InputSync(['w'], 'all_inputs')
    for k, order in enumerate(orders):
        out = feed_tick(sync, 'w', k, k * MS, tuple(order))
        assert len(out) == 1 and out[0].speed == 10.0 + k and out[0].fz == 4000.0 + k


def test_all_inputs_waits_for_every_input_and_wheels_are_independent() -> None:
    sync = InputSync(['fl', 'fr'], 'all_inputs')
    assert sync.feed('fl', 'speed', 1.0, 0) is None
    assert sync.feed('fl', 'speed', 2.0, 1) is None  # a repeat does not complete the set
    assert sync.feed('fl', 'slip', 0.1, 2) is None
    assert sync.feed('fl', 'alpha', 0.0, 3) is None
    assert sync.feed('fr', 'fz', 100.0, 4) is None
    s = sync.feed('fl', 'fz', 3000.0, 5)
    assert s == Sample('fl', 5, 2.0, 0.1, 0.0, 3000.0, 0.0)
    assert sync.feed('fl', 'fz', 3100.0, 6) is None  # only fz refreshed since


def test_equal_timestamps_are_ordered_by_arrival() -> None:
    sync = InputSync(['w'], 'all_inputs')
    assert len(feed_tick(sync, 'w', 0, 0)) == 1
    assert len(feed_tick(sync, 'w', 1, 0)) == 1  # same t_ns: still a new tick


def test_camber_joins_the_inputs_once_received() -> None:
    sync = InputSync(['w'], 'all_inputs')
    assert feed_tick(sync, 'w', 0, 0)[0].camber == 0.0
    assert sync.feed('w', 'camber', 0.02, 1) is None
    out = feed_tick(sync, 'w', 1, 2)
    assert len(out) == 1 and out[0].camber == 0.02
    assert feed_tick(sync, 'w', 2, 3) == []  # camber not refreshed yet
    assert sync.feed('w', 'camber', 0.03, 4) is not None


def test_all_inputs_stale_input_withholds_output() -> None:
    sync = InputSync(['w'], 'all_inputs', input_timeout=0.5)
    sync.feed('w', 'speed', 10.0, 0)
    for name in ('slip', 'alpha'):
        assert sync.feed('w', name, 0.0, 600 * MS) is None
    assert sync.feed('w', 'fz', 3000.0, 600 * MS) is None  # speed is 0.6 s old
    assert sync.wheels['w'].withheld_stale == 1
    f = sync.freshness('w', 600 * MS)
    assert f.stale == ('speed',) and not f.missing and not f.fresh
    assert f.age['speed'] == pytest.approx(0.6)
    s = sync.feed('w', 'speed', 11.0, 601 * MS)  # refreshed: now all fresh
    assert s is not None and s.speed == 11.0


def test_staleness_boundary_is_inclusive() -> None:
    sync = InputSync(['w'], 'any_input', input_timeout=0.5)
    feed_tick(sync, 'w', 0, 0)
    assert sync.feed('w', 'fz', 1.0, 500 * MS) is not None  # exactly timeout old: fresh
    assert sync.feed('w', 'fz', 1.0, 500 * MS + 1) is None
    assert sync.freshness('w', 500 * MS + 1).stale == ('speed', 'slip', 'alpha')


def test_any_input_computes_on_every_message_after_first_complete_set() -> None:
    sync = InputSync(['w'], 'any_input')
    out = feed_tick(sync, 'w', 0, 0)
    assert len(out) == 1  # first complete set only at fz
    s = sync.feed('w', 'slip', 0.2, 1)
    assert s is not None and s.slip == 0.2 and s.speed == 10.0
    assert sync.feed('w', 'slip', 0.3, 2) is not None


def test_timer_policy_ticks_fresh_wheels_only() -> None:
    sync = InputSync(['a', 'b', 'c'], 'timer', input_timeout=0.1)
    assert feed_tick(sync, 'a', 0, 0) == []
    assert feed_tick(sync, 'b', 1, 0) == []
    sync.feed('c', 'speed', 1.0, 0)  # c incomplete
    samples = sync.tick(50 * MS)
    assert [s.wheel for s in samples] == ['a', 'b']
    assert all(s.t_ns == 50 * MS for s in samples)
    assert [s.wheel for s in sync.tick(60 * MS)] == ['a', 'b']  # sample and hold
    feed_tick(sync, 'a', 2, 150 * MS)
    samples = sync.tick(160 * MS)
    assert [(s.wheel, s.speed) for s in samples] == [('a', 12.0)]
    assert sync.wheels['b'].withheld_stale == 1
    assert sync.freshness('c', 160 * MS).missing == ('slip', 'alpha', 'fz')


def test_live_timeout_change_and_errors() -> None:
    sync = InputSync(['w'], 'any_input', input_timeout=0.5)
    sync.input_timeout = 2.0
    feed_tick(sync, 'w', 0, 0)
    assert sync.feed('w', 'fz', 1.0, 1900 * MS) is not None
    with pytest.raises(ValueError, match='input_timeout'):
        sync.input_timeout = 0.0
    with pytest.raises(ValueError, match="unknown wheel 'x'"):
        sync.feed('x', 'speed', 1.0, 0)
    with pytest.raises(ValueError, match="unknown input 'load'"):
        sync.feed('w', 'load', 1.0, 0)
    with pytest.raises(ValueError, match='publish_on'):
        InputSync(['w'], 'sometimes')
    with pytest.raises(ValueError, match='duplicates'):
        InputSync(['w', 'w'])


def test_core_sync_imports_no_ros() -> None:
    import ast
    import inspect

    from tyre_ros.core import sync
    tree = ast.parse(inspect.getsource(sync))
    names = {a.name.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
             for a in n.names}
    names |= {n.module.split('.')[0] for n in ast.walk(tree)
              if isinstance(n, ast.ImportFrom) and n.module}
    assert names <= {'__future__', 'collections', 'dataclasses', 'typing', 'numpy'}


def test_constant_inputs_never_need_refreshing() -> None:
    sync = InputSync(['w'], 'all_inputs', input_timeout=0.1)
    sync.set_constant('w', 'fz', 4000.0)
    sync.set_constant('w', 'slip', 0.0)
    assert sync.feed('w', 'speed', 10.0, 1) is None
    sample = sync.feed('w', 'alpha', 0.01, 2)
    assert sample is not None and sample.fz == 4000.0 and sample.slip == 0.0
    assert sync.feed('w', 'speed', 11.0, 10**9) is None      # alpha not refreshed yet
    late = sync.feed('w', 'alpha', 0.02, 10**9 + 1)
    assert late is not None and late.speed == 11.0           # the constants are never stale


def test_all_inputs_a_duplicated_input_pairs_with_the_next_tick_until_it_is_stale() -> None:
    """``all_inputs`` counts refreshes, not ticks: an input received twice counts as
    refreshed for the next tick, whose other three inputs then compute with it. Once it is
    older than ``input_timeout`` that pairing is withheld and the phase is restored."""
    sync = InputSync(['w'], 'all_inputs', input_timeout=0.5)
    assert len(feed_tick(sync, 'w', 0, 0)) == 1
    sync.feed('w', 'fz', tick_values(0)['fz'], 1 * MS)          # the duplicate
    out = feed_tick(sync, 'w', 1, 10 * MS, order=('speed', 'slip', 'alpha'))
    assert len(out) == 1 and out[0].speed == tick_values(1)['speed']
    assert out[0].fz == tick_values(0)['fz']                   # paired with the old load
    # the same duplicate, gone stale before the next tick: that tick computes on its own
    sync = InputSync(['w'], 'all_inputs', input_timeout=0.5)
    feed_tick(sync, 'w', 0, 0)
    sync.feed('w', 'fz', tick_values(0)['fz'], 1 * MS)
    out = feed_tick(sync, 'w', 1, 700 * MS)
    assert [s.fz for s in out] == [tick_values(1)['fz']]
    assert sync.wheels['w'].withheld_stale == 1


# --- TickSlots: publish_on timer, from the timer and from the input path -----------------

def test_tick_slots_timer_with_jitter_ticks_once_a_period() -> None:
    from tyre_ros.core.sync import TickSlots
    rng = random.Random(3)
    period = 10_000_000
    slots = TickSlots(period, 0)
    calls = [k * period + int(rng.uniform(-0.45, 0.45) * period) for k in range(1, 1001)]
    assert sum(slots.from_timer(t) for t in calls) == 1000


def test_tick_slots_inputs_and_timer_together_never_tick_twice_a_period() -> None:
    from tyre_ros.core.sync import TickSlots
    rng = random.Random(4)
    period = 10_000_000
    slots = TickSlots(period, 0)
    events = [(k * period + int(rng.uniform(-0.3, 0.3) * period), 'timer')
              for k in range(1, 501)]
    events += [(int(rng.uniform(0, 500.5 * period)), 'input') for _ in range(20_000)]
    ticks = [t for t, kind in sorted(events)
             if (slots.from_timer(t) if kind == 'timer' else slots.from_input(t))]
    assert 499 <= len(ticks) <= 501
    gaps = [b - a for a, b in zip(ticks, ticks[1:], strict=False)]
    assert min(gaps) > 0.2 * period and max(gaps) < 1.8 * period


def test_tick_slots_from_inputs_alone_keep_the_rate_and_skip_missed_slots() -> None:
    """A flood holds the timer back: the inputs tick once a passed slot; after 5 silent
    periods one tick, not five."""
    from tyre_ros.core.sync import TickSlots
    period = 10_000_000
    slots = TickSlots(period, 0)
    assert sum(slots.from_input(t) for t in range(1, 200 * period, period // 7)) == 199
    assert slots.from_input(206 * period) is True
    assert not any(slots.from_input(206 * period + d) for d in range(1, period, 1000))


def test_tick_slots_time_going_back_starts_a_new_grid() -> None:
    from tyre_ros.core.sync import TickSlots
    period = 10_000_000
    slots = TickSlots(period, 10 * period)
    assert slots.from_timer(11 * period) and not slots.from_timer(11 * period + 1)
    assert slots.from_input(3 * period)                 # back: a tick, and a grid from here
    assert not slots.from_input(3 * period + period - 1)
    assert slots.from_input(4 * period)
    with pytest.raises(ValueError, match='period'):
        TickSlots(0, 0)
