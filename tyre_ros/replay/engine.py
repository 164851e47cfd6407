"""The replay engine: recorded inputs through ``InputSync`` and ``TyreModel``, as live.

The node's parameters are those it recorded on ``/parameter_events`` (a full snapshot when
recording starts, then every accepted change, in the order the node applied them), with the
tool's overrides on top; without recorded parameters, the node's defaults and the overrides.
Each live change opens a new *segment* whose samples are evaluated with that segment's model.
``exact=True`` evaluates through the path the node used for its small live batches
(``path='scalar'``), so a replay of a node's recording with the same parameters gives the
same float64 values; ``exact=False`` uses the numpy path (~1e-12 relative difference).

Segments with ``dynamics: relaxation`` are evaluated call by call, in the order the node
made its computations, through the node's own ``WheelDynamics`` (the same batches, the same
receive times as ``dt``, the ``~/reset_dynamics`` calls the node recorded on
``<node>/dynamics_reset`` applied where they happened), so they too are bit for bit. A run
of calls with no reset and no segment switch between them, of at most 8 samples of distinct
wheels each, is evaluated wheel by wheel with ``WheelDynamics.evaluate_series`` (the same
values, statuses and state as those calls; see ``_evaluate_dynamics`` for the runs kept call
by call).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from tyre_ros.bag import Bag
from tyre_ros.bag.errors import BagError
from tyre_ros.core.brush import SMALL_BATCH
from tyre_ros.core.conventions import Status, wrench_fz
from tyre_ros.core.dynamics_state import WheelDynamics
from tyre_ros.core.magic_formula import SCALAR_PATH_MAX
from tyre_ros.core.models import ModelResult, TyreModel
from tyre_ros.core.sync import InputSync, Sample
from tyre_ros.replay.inputs import Layout, collect

PARAMETER_EVENTS = '/parameter_events'
#: the node's ``~/reset_dynamics`` calls, one std_msgs/Header each (suffix of the topic)
RESET_TOPIC_SUFFIX = '/dynamics_reset'
INPUT_COLUMNS = ('speed', 'slip', 'alpha', 'fz', 'camber')
#: the most samples of a call that ``_evaluate_dynamics`` takes as series (the steady models'
#: scalar path: ``brush.SMALL_BATCH`` = ``magic_formula.SCALAR_PATH_MAX``)
SERIES_CALL_MAX = min(SMALL_BATCH, SCALAR_PATH_MAX)
#: samples of one wheel per ``evaluate_series`` call (bounds its temporary tables)
SERIES_CHUNK = 1 << 16


def wrench_values(result: ModelResult, fz: npt.NDArray[np.float64],
                  ok: npt.NDArray[np.bool_]) -> list[npt.NDArray[np.float64]]:
    """The six WrenchStamped values of the valid samples, as the node publishes them:
    force (Fx, Fy, ``wrench_fz``), torque (Mx, My, Mz)."""
    return [np.asarray(result.fx)[ok], np.asarray(result.fy)[ok],
            wrench_fz(np.asarray(fz)[ok]), np.asarray(result.mx)[ok],
            np.asarray(result.my)[ok], np.asarray(result.mz)[ok]]


@dataclass
class ColumnResult:
    """A model result assembled from rows of several calls (the relaxation segments, which
    are evaluated call by call): the same ``fx .. my``, ``status``, ``columns()`` and
    ``patch_columns()`` as a model's own result."""

    data: dict[str, npt.NDArray[Any]]
    patch_keys: tuple[str, ...]

    @property
    def fx(self) -> npt.NDArray[np.float64]:
        return self.data['fx']

    @property
    def fy(self) -> npt.NDArray[np.float64]:
        return self.data['fy']

    @property
    def mz(self) -> npt.NDArray[np.float64]:
        return self.data['mz']

    @property
    def mx(self) -> npt.NDArray[np.float64]:
        return self.data['mx']

    @property
    def my(self) -> npt.NDArray[np.float64]:
        return self.data['my']

    @property
    def status(self) -> npt.NDArray[np.uint8]:
        return self.data['status']

    def columns(self) -> dict[str, npt.NDArray[Any]]:
        return dict(self.data)

    def patch_columns(self) -> dict[str, npt.NDArray[Any]]:
        return {k: self.data[k] for k in self.patch_keys}


@dataclass
class Segment:
    """A stretch of the run with one parameter set."""

    index: int
    t_ns: int | None             #: when it began (None: from the start)
    values: dict[str, Any]       #: node parameter values
    model: TyreModel
    changed: tuple[str, ...] = ()


@dataclass
class WheelReplay:
    """One wheel's computations: when, from which inputs, in which segment, and results."""

    wheel: str
    t_ns: npt.NDArray[np.int64]
    inputs: dict[str, npt.NDArray[np.float64]]
    segment: npt.NDArray[np.int32]
    results: list[tuple[npt.NDArray[np.intp], ModelResult]] = field(default_factory=list)

    def wrenches(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """(stamps, values [n, 6]) of the wrenches the node publishes for these samples
        (valid ones only, in time order)."""
        stamps, rows = [], []
        for idx, result in self.results:
            ok = np.asarray(result.status) == Status.OK
            stamps.append(self.t_ns[idx[ok]])
            rows.append(np.column_stack(wrench_values(result, self.inputs['fz'][idx], ok)))
        if not rows:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 6))
        t = np.concatenate(stamps)
        values = np.concatenate(rows)
        order = np.argsort(t, kind='stable')
        return t[order], values[order]

    def column(self, name: str) -> npt.NDArray[np.float64]:
        """A result column over all segments (NaN where a segment's model lacks it)."""
        out = np.full(self.t_ns.size, np.nan)
        for idx, result in self.results:
            cols = result.columns()
            if name in cols:
                out[idx] = cols[name]
            elif name in ('mx', 'my'):     # every model has them, not all list them
                out[idx] = getattr(result, name)
        return out


@dataclass
class Replay:
    layout: Layout
    segments: list[Segment]
    wheels: dict[str, WheelReplay]
    policy: str
    recorded_parameters: bool
    notes: list[str]

    @property
    def samples(self) -> int:
        return sum(w.t_ns.size for w in self.wheels.values())


def node_defaults() -> dict[str, Any]:
    """tyre_node's parameters at their defaults (``brush.*`` and the settings)."""
    from tyre_ros.node import ros_params
    values: dict[str, Any] = {ros_params.BRUSH_PREFIX + spec.name: spec.default
                              for spec in ros_params.BRUSH_SCHEMA}
    values.update({s.name: s.default for s in ros_params.SETTINGS})
    return values


def recorded_parameter_changes(messages: Sequence[tuple[int, int, bytes]],
                               node: str | None = None
                               ) -> tuple[str | None, list[tuple[int, int, dict[str, Any]]]]:
    """(node name, [(order, t_ns, {name: value})]) from recorded ParameterEvent messages of
    the tyre node (the node whose events carry ``brush.*`` parameters, or ``node``)."""
    if not messages:
        return None, []
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.parameter import parameter_value_to_python
    from rclpy.serialization import deserialize_message
    decoded = []
    for order, t_ns, data in messages:
        try:
            event = deserialize_message(data, ParameterEvent)
        except Exception as exc:  # a corrupt message: say which, keep the rest
            raise BagError(f'{PARAMETER_EVENTS} message at {t_ns} ns does not decode: '
                           f'{exc}') from None
        changes = {p.name: parameter_value_to_python(p.value)
                   for p in [*event.new_parameters, *event.changed_parameters]}
        decoded.append((order, t_ns, event.node, changes))
    if node is None:
        candidates = [n for _, _, n, ch in decoded if any(k.startswith('brush.') for k in ch)]
        node = candidates[0] if candidates else None
    return node, [(o, t, ch) for o, t, n, ch in decoded if n == node and ch]


def run_replay(bag: Bag, layout: Layout, *, overrides: Mapping[str, Any] | None = None,
               use_recorded: bool = True, exact: bool = True, node: str | None = None,
               progress: Callable[[int], None] | None = None) -> Replay:
    """Align and evaluate a recording; see the module docstring."""
    from tyre_ros.node.ros_params import ModelBuilder
    overrides = dict(overrides or {})
    notes: list[str] = []
    wrench_topics = [f'{layout.namespace}/{w}/wrench' for w in layout.wheels]
    reset_topics = [t for t in bag.topics if t.endswith(RESET_TOPIC_SUFFIX)]
    events = collect(bag, layout, others=[PARAMETER_EVENTS, *wrench_topics, *reset_topics],
                     progress=progress)
    node_name, changes = recorded_parameter_changes(
        events.others.get(PARAMETER_EVENTS, []) if use_recorded else [], node)
    if node_name:
        notes.append(f'parameters recorded by {node_name}: {len(changes)} event(s)')
    reset_topic = f'{node_name or layout.namespace + "/tyre_node"}{RESET_TOPIC_SUFFIX}'
    resets = [o for o, _, _ in events.others.get(reset_topic, [])]
    if resets:
        notes.append(f'{len(resets)} reset_dynamics call(s) recorded on {reset_topic}')
    values = node_defaults()
    builder = ModelBuilder()
    pending = list(changes)
    if pending and pending[0][0] <= (int(events.order[0]) if events.order.size else 0):
        values.update(pending.pop(0)[2])   # the snapshot taken when recording started
    values.update(overrides)
    model = builder.candidate(values, changed=['magic_formula.tir_file'])
    builder.commit()
    segments = [Segment(0, None, dict(values), model)]
    policy = str(values['publish_on'])
    sync = InputSync(layout.wheels, policy=policy, input_timeout=float(values['input_timeout']))
    sync.set_timeouts(values)   # the node's per-input timeout.* settings
    for wheel, name, value in events.constants:
        sync.set_constant(wheel, name, value)
    ticks = _ticks(policy, events, wrench_topics, values, notes)
    from tyre_ros.replay import columnar
    if columnar.applies(pending, values):
        # one parameter set, steady: the columnar path (same samples as InputSync's)
        aligned = columnar.align_events(layout.wheels, events, policy, values, ticks)
        return Replay(layout, segments, _evaluate_columns(aligned, segments[0], exact, policy),
                      policy, bool(node_name), notes)
    samples: list[tuple[Any, int]] = []
    calls: list[int] = []         #: index in ``samples`` where each node computation starts
    reset_marks: list[int] = []   #: index in ``samples`` before which a reset happened
    seg = 0
    p_i = t_i = r_i = 0
    n_p, n_t, n_r = len(pending), len(ticks), len(resets)
    keys = events.keys
    feed = sync.feed

    def catch_up(order: int) -> None:
        """Parameter changes, resets and timer ticks before ``order``, in bag order."""
        nonlocal seg, p_i, t_i, r_i
        while True:
            o_p = pending[p_i][0] if p_i < n_p else order
            o_r = resets[r_i] if r_i < n_r else order
            o_t = ticks[t_i][0] if t_i < n_t else order
            first = min(o_p, o_r, o_t)
            if first >= order:
                return
            if o_p == first:
                seg = _apply(pending[p_i], values, overrides, builder, sync, segments, notes)
                p_i += 1
            elif o_r == first:
                reset_marks.append(len(samples))
                r_i += 1
            else:
                batch = sync.tick(ticks[t_i][1])
                if batch:
                    calls.append(len(samples))
                    samples.extend((s, seg) for s in batch)
                t_i += 1

    for order, t_ns, key, value in zip(events.order.tolist(), events.t_ns.tolist(),
                                       events.key.tolist(), events.value.tolist(), strict=True):
        if ((p_i < n_p and pending[p_i][0] < order) or (t_i < n_t and ticks[t_i][0] < order)
                or (r_i < n_r and resets[r_i] < order)):
            catch_up(order)
        wheel, name = keys[key]
        sample = feed(wheel, name, value, t_ns)
        if sample is not None:
            calls.append(len(samples))
            samples.append((sample, seg))
    catch_up(1 << 62)
    wheels = _evaluate(layout.wheels, samples, segments, exact)
    if any(g.values.get('dynamics') == 'relaxation' for g in segments):
        _evaluate_dynamics(layout.wheels, samples, calls, reset_marks, segments, wheels,
                           notes)
    return Replay(layout, segments, wheels, policy, bool(node_name), notes)


def _ticks(policy: str, events: Any, wrench_topics: list[str], values: dict[str, Any],
           notes: list[str]) -> list[tuple[int, int]]:
    """Timer decisions as (order, t_ns): the recorded output stamps, else a regular grid."""
    if policy != 'timer':
        return []
    recorded = sorted({(o, t) for topic in wrench_topics for o, t, _ in
                       events.others.get(topic, [])}, key=lambda x: x[0])
    if recorded:
        first: dict[int, int] = {}
        for o, t in recorded:
            first.setdefault(t, o)
        notes.append(f'timer ticks taken from {len(first)} recorded output stamps')
        return sorted(((o - 1, t) for t, o in first.items()))  # before the outputs they made
    if not events.t_ns.size:
        return []
    period = int(round(1e9 / float(values['rate_hz'])))
    grid = range(int(events.t_ns[0]) + period, int(events.t_ns[-1]) + 1, period)
    positions = np.searchsorted(events.t_ns, np.asarray(list(grid), dtype=np.int64),
                                side='right')
    notes.append(f'timer ticks on a {values["rate_hz"]} Hz grid ({len(grid)} ticks)')
    return [(int(events.order[p - 1]) if p else -1, t) for p, t in zip(positions, grid,
                                                                        strict=True)]


def _apply(change: tuple[int, int, dict[str, Any]], values: dict[str, Any],
           overrides: Mapping[str, Any], builder: Any, sync: InputSync,
           segments: list[Segment], notes: list[str]) -> int:
    _, t_ns, updates = change
    candidate = dict(values)
    candidate.update(updates)
    candidate.update(overrides)
    try:
        model = builder.candidate(candidate, changed=list(updates))
    except ValueError as exc:
        notes.append(f'recorded change at {t_ns} ns not applicable here: {exc}')
        return segments[-1].index
    builder.commit()
    values.clear()
    values.update(candidate)
    if 'input_timeout' in updates:
        sync.input_timeout = float(values['input_timeout'])
    if any(str(n).startswith('timeout.') for n in updates):
        sync.set_timeouts(values)
    segments.append(Segment(len(segments), t_ns, dict(values), model, tuple(updates)))
    return segments[-1].index


def _evaluate(wheels: Sequence[str], samples: list[tuple[Any, int]], segments: list[Segment],
              exact: bool) -> dict[str, WheelReplay]:
    out: dict[str, WheelReplay] = {}
    for wheel in wheels:
        mine = [(s, g) for s, g in samples if s.wheel == wheel]
        t = np.asarray([s.t_ns for s, _ in mine], dtype=np.int64)
        inputs = {name: np.asarray([getattr(s, name) for s, _ in mine], dtype=np.float64)
                  for name in INPUT_COLUMNS}
        seg = np.asarray([g for _, g in mine], dtype=np.int32)
        replay = WheelReplay(wheel, t, inputs, seg)
        for segment in segments:
            idx = np.flatnonzero(seg == segment.index)
            if not idx.size or segment.values.get('dynamics') == 'relaxation':
                continue  # relaxation: _evaluate_dynamics, call by call
            result = segment.model.evaluate(
                vx=inputs['speed'][idx], slip=inputs['slip'][idx], alpha=inputs['alpha'][idx],
                fz=inputs['fz'][idx], camber=inputs['camber'][idx],
                path='scalar' if exact else 'auto')
            replay.results.append((idx, result))
        out[wheel] = replay
    return out


def evaluate_exact(model: Any, cols: Mapping[str, npt.NDArray[np.float64]],
                   one_sample_calls: bool, angles: bool = True) -> Any:
    """One wheel's samples through ``model`` with the bits of the node's scalar path: the
    brush by ``brush_exact``, the Magic Formula by ``mf_exact``, else (or where those cannot
    vouch) ``model.evaluate(path='scalar')``.

    ``one_sample_calls``: the node computed each sample in a call of its own
    (``all_inputs``, ``any_input``). Where a Magic Formula sample's scalar path raises, the
    node took numpy's path for that sample's call alone; a batch evaluated at once would
    take it for every sample, so the batch is halved until the raising samples stand alone
    and each is computed as the node did. (``timer`` calls hold every wheel of a tick: the
    batch keeps the scalar path's rule, as before.)"""
    vx, slip, alpha, fz, camber = (cols[k] for k in ('speed', 'slip', 'alpha', 'fz',
                                                     'camber'))
    if model.kind == 'brush':
        from tyre_ros.core.brush_exact import evaluate_scalar_exact
        brush = evaluate_scalar_exact(model.brush, vx, slip, alpha, fz, angles=angles)
        if brush is not None:
            return brush
    elif model.kind == 'magic_formula':
        from tyre_ros.core.mf_exact import evaluate_mf_exact
        mf = evaluate_mf_exact(model.tyre, vx, slip, alpha, fz, camber)
        if mf is not None:
            return mf
        if one_sample_calls and vx.size > 1:
            mid = vx.size // 2
            parts = [evaluate_exact(model, {k: v[sel] for k, v in cols.items()}, True)
                     for sel in (slice(None, mid), slice(mid, None))]
            return _joined(parts)
    return model.evaluate(vx=vx, slip=slip, alpha=alpha, fz=fz, camber=camber, path='scalar')


def _joined(parts: Sequence[Any]) -> ColumnResult:
    """Model results of consecutive samples as one."""
    datas = [{**r.columns(), **r.patch_columns(), 'mx': np.asarray(r.mx),
              'my': np.asarray(r.my), 'status': np.asarray(r.status)} for r in parts]
    return ColumnResult({k: np.concatenate([np.asarray(d[k]) for d in datas])
                         for k in datas[0]}, tuple(parts[0].patch_columns()))


def _evaluate_columns(aligned: Mapping[str, tuple[npt.NDArray[np.int64],
                                                   dict[str, npt.NDArray[np.float64]]]],
                      segment: Segment, exact: bool, policy: str) -> dict[str, WheelReplay]:
    """``_evaluate`` for the columnar path: one segment, each wheel in one model call."""
    out: dict[str, WheelReplay] = {}
    for wheel, (t, inputs) in aligned.items():
        replay = WheelReplay(wheel, t, inputs, np.zeros(t.size, dtype=np.int32))
        if t.size:
            if exact:   # the scalar path's bits, on arrays
                result = evaluate_exact(segment.model, inputs, policy != 'timer')
            else:
                result = segment.model.evaluate(
                    vx=inputs['speed'], slip=inputs['slip'], alpha=inputs['alpha'],
                    fz=inputs['fz'], camber=inputs['camber'], path='auto')
            replay.results.append((np.arange(t.size, dtype=np.intp), result))
        out[wheel] = replay
    return out


def _evaluate_dynamics(wheels: Sequence[str], samples: list[tuple[Any, int]],
                       calls: list[int], reset_marks: list[int], segments: list[Segment],
                       out: dict[str, WheelReplay], notes: list[str] | None = None, *,
                       series: bool = True) -> None:
    """The relaxation segments, call by call through ``WheelDynamics`` as the node made
    them: same batches, same order, segment switches and resets between the same calls.
    Each wheel's rows go straight into preallocated arrays per segment (compact for
    millions of samples).

    A run of consecutive calls in one relaxed segment, with no reset and no segment switch
    between them, each of at most ``SERIES_CALL_MAX`` samples of distinct wheels (the
    steady models' scalar path: wheels are independent), is evaluated wheel by wheel with
    ``WheelDynamics.evaluate_series`` (``series``; its contract: the values, statuses and
    state of the single-sample calls bit for bit), from the inputs ``out`` holds. Where that
    cannot be shown to be the node's computation, the run goes call by call: if a series
    raises (a call would have raised: the node publishes nothing for it and keeps the
    samples before it), or if the Magic Formula's scalar back end raised in a run with calls
    of several wheels (``evaluate_mf`` then takes numpy's path for the whole call)."""
    dynamics = WheelDynamics(wheels, 'steady', float(segments[0].values['input_timeout']))
    relaxed = {g.index for g in segments if g.values.get('dynamics') == 'relaxation'}
    counts: dict[tuple[str, int], int] = {}
    for s, g in samples:
        if g in relaxed:
            counts[(s.wheel, g)] = counts.get((s.wheel, g), 0) + 1
    position = dict.fromkeys(wheels, 0)   # next index of each wheel in its WheelReplay
    store: dict[tuple[str, int], tuple[dict[str, npt.NDArray[Any]], npt.NDArray[np.intp],
                                       tuple[str, ...]]] = {}
    filled: dict[tuple[str, int], int] = {}
    failed = 0
    current = -1
    r_i = 0
    n_calls = len(calls)
    bounds = [*calls, len(samples)]

    def slot(key: tuple[str, int], cols: Mapping[str, npt.NDArray[Any]],
             patch_keys: tuple[str, ...]) -> tuple[dict[str, npt.NDArray[Any]],
                                                   npt.NDArray[np.intp]]:
        """The arrays of one wheel and segment (made from the first result's columns)."""
        entry = store.get(key)
        if entry is None:
            n = counts[key]
            entry = ({name: np.empty(n, dtype=np.asarray(col).dtype)
                      for name, col in cols.items()}, np.empty(n, dtype=np.intp), patch_keys)
            store[key] = entry
            filled[key] = 0
        return entry[0], entry[1]

    def one_call(k: int) -> None:
        """Call ``k`` as the node made it (after its resets and segment switches)."""
        nonlocal failed
        batch = samples[calls[k]:bounds[k + 1]]
        seg = batch[0][1]
        mine: list[Sample] = [s for s, _ in batch]
        if seg not in relaxed:
            for s in mine:
                position[s.wheel] += 1
            return
        try:
            result = dynamics.evaluate(segments[seg].model, mine)
        except Exception:  # as the node: nothing published for this call, state unchanged
            failed += 1
            for s in mine:
                position[s.wheel] += 1
            return
        cols = {**result.columns(), **result.patch_columns(),
                'mx': np.asarray(result.mx), 'my': np.asarray(result.my),
                'status': np.asarray(result.status)}
        patch_keys = tuple(result.patch_columns())
        for i, s in enumerate(mine):
            key = (s.wheel, seg)
            arrays, idx = slot(key, cols, patch_keys)
            j = filled[key]
            for name, col in cols.items():
                arrays[name][j] = col[i]
            idx[j] = position[s.wheel]
            filled[key] = j + 1
            position[s.wheel] += 1

    def run_end(k: int, seg: int) -> tuple[int, dict[str, int], bool]:
        """(end, samples per wheel, any call of several samples) of the longest run of
        series calls from call ``k`` (``end`` = k: call ``k`` is not one)."""
        per_wheel: dict[str, int] = {}
        multi = False
        m = k
        n_marks = len(reset_marks)
        while m < n_calls:
            start, stop = calls[m], bounds[m + 1]
            if samples[start][1] != seg or (m > k and r_i < n_marks
                                            and reset_marks[r_i] <= start):
                break   # a segment switch or a reset before call m
            if stop - start == 1:
                w = samples[start][0].wheel
                per_wheel[w] = per_wheel.get(w, 0) + 1
            else:
                names = [s.wheel for s, _ in samples[start:stop]]
                if len(names) > SERIES_CALL_MAX or len(set(names)) != len(names):
                    break   # numpy's path, or a wheel twice: not independent wheels
                for w in names:
                    per_wheel[w] = per_wheel.get(w, 0) + 1
                multi = True
            m += 1
        return m, per_wheel, multi

    def run_series(seg: int, per_wheel: Mapping[str, int], multi: bool) -> bool:
        """Each wheel's samples of a run through ``evaluate_series``, into the arrays after
        their filled rows; False (the dynamics and the arrays as before) where the run must
        go call by call."""
        model = segments[seg].model
        saved = {w: dataclasses.replace(dynamics.wheels[w]) for w in per_wheel}
        fallbacks = dynamics.series_fallbacks
        made: list[tuple[str, int]] = []
        try:
            for w, n in per_wheel.items():
                key = (w, seg)
                replay = out[w]
                inputs = replay.inputs
                lo = position[w]
                j = filled.get(key, 0) - lo   # row of sample position p: j + p
                for a in range(lo, lo + n, SERIES_CHUNK):
                    b = min(lo + n, a + SERIES_CHUNK)
                    cols, patch_keys = dynamics.evaluate_series(
                        model, w, replay.t_ns[a:b], inputs['speed'][a:b],
                        inputs['slip'][a:b], inputs['alpha'][a:b], inputs['fz'][a:b],
                        inputs['camber'][a:b])
                    if key not in store:
                        made.append(key)
                    arrays, idx = slot(key, cols, patch_keys)
                    for name, col in cols.items():
                        arrays[name][j + a:j + b] = col
                    idx[j + a:j + b] = np.arange(a, b, dtype=np.intp)
            ok = not (multi and dynamics.series_fallbacks != fallbacks)
        except Exception:  # a call would raise: the node's way, call by call
            ok = False
        if not ok:
            dynamics.wheels.update(saved)
            dynamics.series_fallbacks = fallbacks
            for key in made:
                del store[key], filled[key]
            return False
        for w, n in per_wheel.items():
            position[w] += n
            filled[(w, seg)] += n
        return True

    k = 0
    while k < n_calls:
        start = calls[k]
        seg = samples[start][1]
        while r_i < len(reset_marks) and reset_marks[r_i] <= start:
            dynamics.reset()
            r_i += 1
        for g in range(current + 1, seg + 1):   # every change in between, in order
            dynamics.set_mode(str(segments[g].values.get('dynamics', 'steady')))
            dynamics.input_timeout = float(segments[g].values['input_timeout'])
        current = max(current, seg)
        if series and seg in relaxed:
            end, per_wheel, multi = run_end(k, seg)
            if end - k >= 2 and run_series(seg, per_wheel, multi):
                k = end
                continue
            for q in range(k, max(end, k + 1)):   # no reset or switch in between
                one_call(q)
            k = max(end, k + 1)
            continue
        one_call(k)
        k += 1
    for (wheel, seg_i), (arrays, idx, patch_keys) in store.items():
        n = filled[(wheel, seg_i)]
        out[wheel].results.append((idx[:n], ColumnResult(
            {name: a[:n] for name, a in arrays.items()}, patch_keys)))
    if failed and notes is not None:
        notes.append(f'{failed} computation(s) raised in the model: nothing published for '
                     'them, as the node does')
