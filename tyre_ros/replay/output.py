"""Writing a replay: the node's wrench and patch topics as a rosbag2 MCAP, and a CSV table.

The messages carry what the node would have published for the same computations (same
frame ids, the decision time as stamp and log time, patch values formatted as the node does,
invalid samples left out, patches decimated alike).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from tyre_ros.bag import BagWriter
from tyre_ros.bag.cdr_write import wrench_stamped_batch
from tyre_ros.core.conventions import Status, regime_text, status_text
from tyre_ros.core.errors import TyreRosError
from tyre_ros.node.messages import PatchEncoder
from tyre_ros.replay.engine import INPUT_COLUMNS, Replay, wrench_values

WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
PATCH_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
FORCE_COLUMNS = ('fx', 'fy', 'mz', 'mx', 'my')


def write_bag(replay: Replay, out: str | Path, *, node_name: str = 'tyre_node',
              compression: str = 'zstd') -> dict[str, int]:
    """Write the replay's outputs; returns messages written per topic."""
    ns = replay.layout.namespace
    counts: dict[str, int] = {}
    with BagWriter(str(out), compression=compression) as writer:
        _write_vehicle_wrench(replay, writer, counts)
        for wheel, data in replay.wheels.items():
            wrench_topic = f'{ns}/{wheel}/wrench'
            patch_topic = f'{ns}/{wheel}/patch'
            writer.add_topic(wrench_topic, WRENCH_TYPE)
            writer.add_topic(patch_topic, PATCH_TYPE)
            messages: list[tuple[int, str, bytes]] = []
            patch_count = 0
            for idx, result in sorted(data.results, key=lambda r: int(r[0][0])):
                segment = replay.segments[int(data.segment[idx[0]])]
                values = segment.values
                frame = str(values['frame_id_template']).format(wheel=wheel)
                every = int(values['patch_decimation'])
                ok = np.asarray(result.status) == Status.OK
                keep = idx[ok]
                t = data.t_ns[keep]
                cols = wrench_values(result, data.inputs['fz'][idx], ok)
                for t_ns, raw in zip(t.tolist(), wrench_stamped_batch(t, frame, cols),
                                     strict=True):
                    messages.append((t_ns, wrench_topic, raw))
                if every:
                    encoder = PatchEncoder(f'{node_name}: {wheel} patch', wheel, frame)
                    # vehicle replays: the derived wheel states first, as the node sends them
                    states = {k: v[idx] for k, v in
                              getattr(replay, 'states', {}).get(wheel, {}).items()}
                    patch = {k: np.asarray(v)[ok]
                             for k, v in {**states, **result.patch_columns()}.items()}
                    kind = segment.model.kind
                    for j, t_ns in enumerate(t.tolist()):
                        patch_count += 1
                        if patch_count % every == 0:
                            messages.append((t_ns, patch_topic,
                                             encoder.encode(t_ns, patch, j, kind)))
            messages.sort(key=lambda m: (m[0], m[1] != wrench_topic))
            for t_ns, topic, raw in messages:
                writer.write(topic, raw, t_ns)
                counts[topic] = counts.get(topic, 0) + 1
    return counts


def _write_vehicle_wrench(replay: Replay, writer: BagWriter, counts: dict[str, int]) -> None:
    """A vehicle replay's ``vehicle_wrench`` (in the vehicle's base frame)."""
    from tyre_ros.replay.vehicle import VehicleReplay
    if not isinstance(replay, VehicleReplay) or replay.vehicle is None:
        return
    vehicle = replay.vehicle
    topic = f'{replay.layout.namespace}/vehicle_wrench'
    writer.add_topic(topic, WRENCH_TYPE)
    t = replay.wrench_t_ns
    values = replay.wrench
    cols = [values[:, k] for k in range(6)]
    for t_ns, raw in zip(t.tolist(), wrench_stamped_batch(t, str(vehicle.base_frame), cols),
                         strict=True):
        writer.write(topic, raw, t_ns)
        counts[topic] = counts.get(topic, 0) + 1


def write_csv(replay: Replay, out: str | Path) -> int:
    """One row per computation: time, wheel, inputs, status, forces and patch state."""
    extra: list[str] = []
    for data in replay.wheels.values():
        for _, result in data.results:
            for name in result.columns():
                if name not in extra and name not in FORCE_COLUMNS and name != 'status':
                    extra.append(name)
    header = ['t', 'wheel', 'segment', *INPUT_COLUMNS, 'status', *FORCE_COLUMNS, *extra]
    try:
        return _write_csv_rows(replay, out, header, extra)
    except OSError as exc:
        raise TyreRosError(f'cannot write {out}: {exc.strerror}') from None


def _write_csv_rows(replay: Replay, out: str | Path, header: list[str], extra: list[str]) -> int:
    rows = 0
    with open(out, 'w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for wheel, data in replay.wheels.items():
            status = data.column('status')
            cols = {name: data.column(name) for name in (*FORCE_COLUMNS, *extra)}
            for i in range(data.t_ns.size):
                code = int(status[i])
                cells = [f'{data.t_ns[i] * 1e-9:.9f}', wheel, str(int(data.segment[i]))]
                cells += [repr(float(data.inputs[n][i])) for n in INPUT_COLUMNS]
                cells.append(status_text(code))
                for name in (*FORCE_COLUMNS, *extra):
                    value = cols[name][i]
                    cells.append(regime_text(int(value)) if name == 'regime'
                                 and not np.isnan(value) else repr(float(value)))
                writer.writerow(cells)
                rows += 1
    return rows
