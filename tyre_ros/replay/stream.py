"""The streaming replay: a bag to an output bag, window by window, in bounded memory.

For the common run (one parameter set after the start-up snapshot, ``publish_on``
``all_inputs`` or ``any_input``, an MCAP bag whose inputs lie at fixed offsets), the input
events are read a window of chunks at a time (``columnar_read.iter_event_windows``),
aligned with ``InputSync``'s decisions carried from window to window
(``core.sync_columns.align_window``: the state, not events, crosses the boundary), each
wheel's samples of the window evaluated in one model call (steady: ``brush_exact`` for the
brush, the node's scalar path otherwise; ``dynamics: relaxation``: the node's
``WheelDynamics``, sample after sample, its state carried), and the window's wrenches and
patches written at once (``stream_output.WindowWriter``). Nothing grows with the bag but
the counters.

Everything else (live parameter changes, ``timer``, ``~/reset_dynamics`` calls, vehicle
bags, ``.db3``, ``--csv``/``--compare``, which need the whole run) goes through
``engine.run_replay`` and ``fast_output.write_bag``; ``stream_replay`` says so by returning
None *before* it writes anything. The results are the same either way (tested message by
message in ``test/test_replay_stream.py``).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tyre_ros.bag import Bag
from tyre_ros.core.conventions import PLAUSIBLE_RANGES, Status
from tyre_ros.core.sync import ALL_INPUTS
from tyre_ros.replay.inputs import Layout

#: input events per window (the reader's ``min_events``): 2^18 events = 64k samples of a
#: 4-wheel, 4-input recording, a few MiB of arrays
WINDOW_EVENTS = 1 << 18
#: the publish_on policies this path handles (timer ticks need the whole bag: the last input
#: time ends the grid, recorded outputs give the ticks)
STREAM_POLICIES = ('all_inputs', 'any_input')


@dataclass
class _Range:
    """Running (outside, finite, min, max) of one input series (plausibility warnings)."""

    outside: int = 0
    finite: int = 0
    lo: float = np.inf
    hi: float = -np.inf

    def add(self, name: str, values: npt.NDArray[np.float64]) -> None:
        bounds = PLAUSIBLE_RANGES.get(name)
        if bounds is None or not values.size:
            return
        v = values[np.isfinite(values)]
        if not v.size:
            return
        self.outside += int(np.count_nonzero((v < bounds[0]) | (v > bounds[1])))
        self.finite += int(v.size)
        self.lo = min(self.lo, float(v.min()))
        self.hi = max(self.hi, float(v.max()))


@dataclass
class StreamReport:
    """What a streamed replay did (the tool's report lines)."""

    samples: int
    per_wheel: dict[str, int]
    invalid: int
    counts: dict[str, int]          #: output messages per topic
    policy: str
    notes: list[str]
    windows: int
    warnings: list[str] = field(default_factory=list)   #: plausibility of mapped inputs


class NotStreamable(Exception):
    """This run needs the whole-bag path (said before anything is written)."""


def stream_replay(bag: Bag, layout: Layout, out: str | Path, *,
                  overrides: Mapping[str, Any] | None = None, use_recorded: bool = True,
                  exact: bool = True, node: str | None = None, patches: int | None = None,
                  progress: Callable[[int], None] | None = None,
                  window_events: int = WINDOW_EVENTS, compression: str = 'zstd'
                  ) -> StreamReport | None:
    """Replay ``bag`` into the bag ``out`` window by window; None (nothing written) when the
    run needs ``engine.run_replay`` (see the module docstring)."""
    from tyre_ros.replay.columnar_read import NotColumnar
    try:
        return _stream(bag, layout, out, overrides=dict(overrides or {}),
                       use_recorded=use_recorded, exact=exact, node=node, patches=patches,
                       progress=progress, window_events=window_events,
                       compression=compression)
    except (NotStreamable, NotColumnar):
        if Path(out).exists():   # a chunk read late said no: start again on the other path
            shutil.rmtree(out)
        return None


def _stream(bag: Bag, layout: Layout, out: str | Path, *, overrides: dict[str, Any],
            use_recorded: bool, exact: bool, node: str | None, patches: int | None,
            progress: Callable[[int], None] | None, window_events: int,
            compression: str) -> StreamReport:
    from tyre_ros.core.dynamics_state import WheelDynamics
    from tyre_ros.core.sync_columns import AlignState, align_window
    from tyre_ros.node.ros_params import ModelBuilder
    from tyre_ros.replay import columnar
    from tyre_ros.replay.columnar_read import iter_event_windows
    from tyre_ros.replay.engine import (PARAMETER_EVENTS, RESET_TOPIC_SUFFIX, node_defaults,
                                        recorded_parameter_changes)
    from tyre_ros.replay.stream_output import WindowWriter

    notes: list[str] = []
    if any(t.endswith(RESET_TOPIC_SUFFIX) and info.message_count
           for t, info in bag.topics.items()):
        raise NotStreamable('recorded reset_dynamics calls')
    recorded: list[tuple[int, int, bytes]] = []
    if use_recorded and PARAMETER_EVENTS in bag.topics:
        recorded = [(n, m.log_time_ns, bytes(m.data))
                    for n, m in enumerate(bag.messages([PARAMETER_EVENTS]))]
    node_name, changes = recorded_parameter_changes(recorded, node)
    if len(changes) > 1:
        raise NotStreamable('live parameter changes')
    values = node_defaults()
    snapshot_t: int | None = None
    if changes:
        snapshot_t = changes[0][1]
        values.update(changes[0][2])
        notes.append(f'parameters recorded by {node_name}: 1 event(s)')
    values.update(overrides)
    policy = str(values['publish_on'])
    if policy not in STREAM_POLICIES:
        raise NotStreamable(f'publish_on {policy}')
    builder = ModelBuilder()
    model = builder.candidate(values, changed=['magic_formula.tir_file'])
    builder.commit()
    relaxation = str(values.get('dynamics', 'steady')) == 'relaxation'

    wheels = list(layout.wheels)
    index = {w: i for i, w in enumerate(wheels)}
    names = {n: i for i, n in enumerate(ALL_INPUTS)}
    from tyre_ros.replay.inputs import split_sources
    _, keys, constants, sources = split_sources(layout)
    key_wheel = np.asarray([index[w] for w, _ in keys] or [0], dtype=np.int64)
    key_name = np.asarray([names[n] for _, n in keys] or [0], dtype=np.int64)
    consts = {(index[w], names[n]): float(v) for w, n, v in constants}
    timeouts = columnar.node_timeouts(values)
    state = AlignState.initial(len(wheels))
    dynamics = (WheelDynamics(wheels, 'relaxation', float(values['input_timeout']))
                if relaxation else None)
    mapped = {(s.wheel, s.name): _Range() for s in layout.sources if s.mapped}
    others = [PARAMETER_EVENTS] if snapshot_t is not None else []
    per_wheel = dict.fromkeys(wheels, 0)
    invalid = 0
    windows = 0
    base = 0
    writer: WindowWriter | None = None
    try:
        for win in iter_event_windows(bag, layout, others, min_events=window_events,
                                      progress=progress):
            if writer is None:
                if snapshot_t is not None:
                    # the snapshot must precede the first input, as run_replay's rule
                    seen = win.others.get(PARAMETER_EVENTS, [])
                    first = int(win.order[0]) if win.order.size else 1 << 62
                    if not any(o <= first for o, _, _ in seen):
                        raise NotStreamable('the recorded parameters follow the first input')
                writer = WindowWriter(out, layout.namespace, wheels, values, model.kind,
                                      patches=patches, compression=compression)
            windows += 1
            n = int(win.key.size)
            if not n:
                continue
            w_ev = key_wheel[win.key]
            n_ev = key_name[win.key]
            aligned, state = align_window(policy, len(wheels), w_ev, n_ev, win.value,
                                          win.t_ns, timeouts, state, constants=consts,
                                          base=base)
            base += n
            batch: dict[str, tuple[Any, Any, Any, Any]] = {}
            for w, wheel in enumerate(wheels):
                mine = np.flatnonzero(aligned.wheel == w)
                if not mine.size:
                    continue
                t = aligned.t_ns[mine]
                cols = {name: np.ascontiguousarray(aligned.values[mine, k])
                        for k, name in enumerate(ALL_INPUTS)}
                for (wh, name), rng in mapped.items():
                    if wh == wheel:
                        rng.add(name, cols[name])
                result = _evaluate(model, cols, exact, patches != 0, dynamics, wheel, t)
                per_wheel[wheel] += int(t.size)
                invalid += int(np.count_nonzero(np.asarray(result.status) != Status.OK))
                batch[wheel] = (t, result, cols['fz'], None)
            if batch:
                writer.write(batch)
        if writer is None:   # no input at all: an empty output, as the whole-bag path
            writer = WindowWriter(out, layout.namespace, wheels, values, model.kind,
                                  patches=patches, compression=compression)
        counts = writer.close()
    except BaseException as exc:   # the bag finished with what it got; the error goes on
        if writer is not None:
            writer.__exit__(type(exc), exc, exc.__traceback__)
        raise
    warnings = _warnings(layout, mapped)
    return StreamReport(sum(per_wheel.values()), per_wheel, invalid, counts, policy, notes,
                        windows, warnings)


def _evaluate(model: Any, cols: Mapping[str, npt.NDArray[np.float64]], exact: bool,
              angles: bool, dynamics: Any, wheel: str, t: npt.NDArray[np.int64]) -> Any:
    """One wheel's samples of a window through the model, as the node computes them."""
    if dynamics is not None:
        from tyre_ros.replay.engine import ColumnResult
        data, patch_keys = dynamics.evaluate_series(
            model, wheel, t, cols['speed'], cols['slip'], cols['alpha'], cols['fz'],
            cols['camber'])
        return ColumnResult(data, patch_keys)
    if exact:   # the node's calls here: one sample each
        from tyre_ros.replay.engine import evaluate_exact
        return evaluate_exact(model, cols, True, angles=angles)
    # fast mode: numpy's path for every window, as the whole-bag replay of any bag of more
    # than SMALL_BATCH samples (a window's size must not pick the path)
    return model.evaluate(vx=cols['speed'], slip=cols['slip'], alpha=cols['alpha'],
                          fz=cols['fz'], camber=cols['camber'], path='vector')


def _warnings(layout: Layout, mapped: Mapping[tuple[str, str], _Range]) -> list[str]:
    """``inputs.plausibility_warnings`` from the running ranges (the same warnings)."""
    from tyre_ros.replay.inputs import plausibility_warning
    out = []
    for source in layout.sources:
        rng = mapped.get((source.wheel, source.name))
        if rng is not None and rng.outside:
            out.append(plausibility_warning(source, rng.outside, rng.finite, rng.lo, rng.hi))
    return out
