"""Numeric field extraction from CDR (XCDR1, as ROS 2 serializes) without rclpy.

The schema is the concatenated ``ros2msg`` text of an MCAP schema. Alignment is relative to
the first byte after the 4-byte encapsulation header; 8-byte primitives align to 8.
:class:`FieldExtractor` decodes one numeric field path (``twist.twist.linear.x``,
``position[1]``, ``header.stamp``) from many messages: when no variable-length member
precedes the field its offset is fixed and all messages are read with one numpy gather;
otherwise each message is walked in Python.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tyre_ros.bag.errors import BagError
from tyre_ros.bag.msgdefs import DELIMITER

ENCAPSULATION_HEADER_SIZE = 4
#: second header byte: 0x00 CDR_BE, 0x01 CDR_LE (also PL_CDR_BE/LE 0x02/0x03)
LITTLE_ENDIAN_KINDS = frozenset({0x01, 0x03})
BIG_ENDIAN_KINDS = frozenset({0x00, 0x02})
#: primitive -> (size, struct code); size is also the alignment
PRIMITIVES: dict[str, tuple[int, str]] = {
    'bool': (1, '?'), 'byte': (1, 'B'), 'char': (1, 'B'), 'int8': (1, 'b'), 'uint8': (1, 'B'),
    'int16': (2, 'h'), 'uint16': (2, 'H'), 'int32': (4, 'i'), 'uint32': (4, 'I'),
    'int64': (8, 'q'), 'uint64': (8, 'Q'), 'float32': (4, 'f'), 'float64': (8, 'd'),
}
STRING_TYPES = frozenset({'string', 'wstring'})
#: used when a schema omits them (some writers do)
BUILTIN_FALLBACKS = {
    'builtin_interfaces/Time': (('int32', 'sec'), ('uint32', 'nanosec')),
    'builtin_interfaces/Duration': (('int32', 'sec'), ('uint32', 'nanosec')),
}
TIME_TYPES = frozenset(BUILTIN_FALLBACKS)
#: a fixed array of messages longer than this is walked per message, not laid out up front
MAX_FIXED_ELEMENTS = 1 << 16
_FIELD_RE = re.compile(
    r'^(?P<type>[a-zA-Z][a-zA-Z0-9_/]*)(?:<=\d+)?(?P<array>\[(?P<bound><=)?(?P<size>\d*)\])?'
    r'\s+(?P<name>[a-zA-Z][a-zA-Z0-9_]*)(?P<rest>.*)$')
_PATH_RE = re.compile(r'([a-zA-Z][a-zA-Z0-9_]*)(?:\[(\d+)\])?$')


@dataclass(frozen=True)
class Field:
    name: str
    type: str  #: primitive name, 'string'/'wstring', or a normalized 'pkg/Type'
    array: int | None  #: None scalar, -1 sequence (bounded or not), N fixed array


def _normalize(type_name: str, package: str) -> str:
    if type_name in PRIMITIVES or type_name in STRING_TYPES:
        return type_name
    parts = type_name.split('/')
    if len(parts) == 1:
        return 'std_msgs/Header' if type_name == 'Header' else f'{package}/{type_name}'
    return f'{parts[0]}/{parts[-1]}'


def parse_msg_fields(text: str, package: str, source: str) -> tuple[Field, ...]:
    """Fields of one .msg body (constants and comments dropped)."""
    fields = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        match = _FIELD_RE.match(line)
        if not match:
            raise BagError(f'cannot parse field line {raw.strip()!r}', source=source, line=number)
        if match.group('rest').lstrip().startswith('='):
            continue  # constant
        size = match.group('size')
        if match.group('array') is None:
            array = None
        elif match.group('bound') or not size:
            array = -1
        else:
            array = int(size)
        fields.append(Field(match.group('name'), _normalize(match.group('type'), package), array))
    return tuple(fields)


def parse_schema(schema_name: str, schema_text: str) -> tuple[str, dict[str, tuple[Field, ...]]]:
    """Split a concatenated ros2msg schema into {'pkg/Type': fields}; returns (root, types)."""
    pkg = schema_name.split('/')[0]
    root = _normalize(schema_name, pkg)
    types: dict[str, tuple[Field, ...]] = {}
    sections = re.split(rf'^{DELIMITER}\s*$', schema_text, flags=re.MULTILINE)
    types[root] = parse_msg_fields(sections[0], pkg, schema_name)
    for section in sections[1:]:
        header, _, body = section.lstrip('\n').partition('\n')
        if not header.startswith('MSG:'):
            raise BagError(f'schema section does not start with "MSG: pkg/Type": {header!r}',
                           source=schema_name)
        name = header[4:].strip()
        dep_pkg = name.split('/')[0]
        types[_normalize(name, dep_pkg)] = parse_msg_fields(body, dep_pkg, name)
    for name, fields in BUILTIN_FALLBACKS.items():
        types.setdefault(name, tuple(Field(n, t, None) for t, n in fields))
    _check_acyclic(types, schema_name)
    return root, types


def _check_acyclic(types: dict[str, tuple[Field, ...]], source: str) -> None:
    """A type that contains itself (directly or not) has no finite CDR form."""
    done: set[str] = set()
    for start in types:
        if start in done:
            continue
        path: list[str] = []
        on_path: set[str] = set()
        stack: list[tuple[str, int]] = [(start, 0)]
        while stack:
            name, i = stack.pop()
            if i == 0:
                path.append(name)
                on_path.add(name)
            members = [f.type for f in types.get(name, ()) if f.type in types]
            if i < len(members):
                stack.append((name, i + 1))
                child = members[i]
                if child in on_path:
                    raise BagError(f'type {child} contains itself ({" -> ".join(path)} -> '
                                   f'{child})', source=source)
                if child not in done:
                    stack.append((child, 0))
            else:
                path.pop()
                on_path.discard(name)
                done.add(name)


def _align(pos: int, size: int) -> int:
    return pos + (-pos % size)


class _Walker:
    """Python CDR walk (offsets relative to the end of the encapsulation header)."""

    def __init__(self, types: dict[str, tuple[Field, ...]]) -> None:
        self.types = types

    def skip(self, buf: bytes, pos: int, type_name: str, array: int | None, endian: str) -> int:
        if array is None:
            return self._skip_one(buf, pos, type_name, endian)
        if array == -1:
            pos = _align(pos, 4)
            (count,) = struct.unpack_from(endian + 'I', buf, ENCAPSULATION_HEADER_SIZE + pos)
            pos += 4
        else:
            count = array
        if count > len(buf) - ENCAPSULATION_HEADER_SIZE - pos:  # every element takes a byte
            raise struct.error(f'{count} elements at offset {pos} do not fit in the message')
        if type_name in PRIMITIVES:
            size = PRIMITIVES[type_name][0]
            return _align(pos, size) + size * count if count else pos
        for _ in range(count):
            pos = self._skip_one(buf, pos, type_name, endian)
        return pos

    def _skip_one(self, buf: bytes, pos: int, type_name: str, endian: str) -> int:
        if type_name in PRIMITIVES:
            size = PRIMITIVES[type_name][0]
            return _align(pos, size) + size
        if type_name in STRING_TYPES:
            pos = _align(pos, 4)
            (length,) = struct.unpack_from(endian + 'I', buf, ENCAPSULATION_HEADER_SIZE + pos)
            width = 4 if type_name == 'wstring' else 1
            return int(pos + 4 + length * width)
        fields = self.types.get(type_name)
        if fields is None:
            raise BagError(f'type {type_name} is not defined in the schema')
        for field in fields:
            pos = self.skip(buf, pos, field.type, field.array, endian)
        return pos


@dataclass(frozen=True)
class _Step:
    field_index: int
    index: int | None


def gather_values(data: npt.NDArray[np.uint8], starts: npt.NDArray[np.int64],
                  offsets: Sequence[tuple[int, str]], big: npt.NDArray[np.bool_]
                  ) -> npt.NDArray[np.float64]:
    """The field at the fixed ``offsets`` (one primitive, or a time's sec and nanosec) of
    every message starting at ``starts`` in ``data`` (length and encapsulation already
    checked; ``big``: the big-endian messages), as float64."""
    values = []
    for offset, prim in offsets:
        size, code = PRIMITIVES[prim]
        idx = (starts + ENCAPSULATION_HEADER_SIZE + offset)[:, None] + np.arange(size)
        raw = np.ascontiguousarray(data[idx])
        dtype = np.dtype(code if code != '?' else 'u1')
        out = raw.view(dtype.newbyteorder('<')).reshape(-1).astype(np.float64)
        if big.any():
            out[big] = raw[big].view(dtype.newbyteorder('>')).reshape(-1)
        values.append(out)
    if len(values) == 2:
        return values[0] + values[1] * 1e-9
    return values[0]


class FieldExtractor:
    """Decode one numeric field from CDR messages of one type.

    ``path`` is dotted field names with optional ``[i]`` indices into arrays/sequences.
    A ``builtin_interfaces/Time`` or ``Duration`` leaf gives seconds as float.
    """

    def __init__(self, schema_name: str, schema_text: str, path: str) -> None:
        self.schema_name = schema_name
        self.path = path
        self.root, self.types = parse_schema(schema_name, schema_text)
        self._steps = self._resolve(path)
        self._walker = _Walker(self.types)
        self.fixed_offsets = self._fixed_offsets()

    # -- resolution -------------------------------------------------------------------------
    def numeric_fields(self) -> list[str]:
        """Every numeric field path reachable without indexing (for error messages)."""
        out: list[str] = []

        def visit(type_name: str, prefix: str, depth: int) -> None:
            for field in self.types.get(type_name, ()):
                name = f'{prefix}{field.name}'
                suffix = '' if field.array is None else '[i]'
                if field.type in PRIMITIVES:
                    out.append(name + suffix)
                elif field.type in self.types and depth < 10:
                    if field.type in TIME_TYPES:
                        out.append(name + suffix)
                    visit(field.type, f'{name}{suffix}.', depth + 1)
        visit(self.root, '', 0)
        return out

    def _unknown(self, why: str) -> BagError:
        listed = ', '.join(self.numeric_fields()) or '(none)'
        return BagError(f'{why}; numeric fields of {self.schema_name}: {listed}',
                        source=self.schema_name, key=self.path)

    def _resolve(self, path: str) -> list[_Step]:
        type_name = self.root
        steps: list[_Step] = []
        parts = path.split('.') if path else []
        if not parts:
            raise self._unknown('empty field path')
        for depth, part in enumerate(parts):
            match = _PATH_RE.match(part)
            if not match:
                raise self._unknown(f'bad path element {part!r}')
            name, index_text = match.groups()
            fields = self.types.get(type_name)
            if fields is None:
                raise self._unknown(f'type {type_name} is not defined in the schema')
            indices = [i for i, f in enumerate(fields) if f.name == name]
            if not indices:
                raise self._unknown(f'{type_name} has no field {name!r}')
            field = fields[indices[0]]
            index = int(index_text) if index_text is not None else None
            if field.array is not None and index is None:
                raise self._unknown(f'{name} is an array: give an index, e.g. {name}[0]')
            if field.array is None and index is not None:
                raise self._unknown(f'{name} is not an array')
            if field.array is not None and field.array >= 0 and index is not None \
                    and index >= field.array:
                raise self._unknown(f'index {index} out of range for {name}[{field.array}]')
            steps.append(_Step(indices[0], index))
            type_name = field.type
            last = depth == len(parts) - 1
            if last and type_name not in PRIMITIVES and type_name not in TIME_TYPES:
                raise self._unknown(f'{path} is a {type_name}, not a number')
            if not last and (type_name in PRIMITIVES or type_name in STRING_TYPES):
                raise self._unknown(f'{name} is a {type_name} and has no fields')
        return steps

    def _fixed_offsets(self) -> list[tuple[int, str]] | None:
        """[(offset, primitive)] of the leaf (two for Time), or None when offsets vary."""
        pos = 0
        type_name = self.root
        for step in self._steps:
            fields = self.types[type_name]
            for field in fields[:step.field_index]:
                size = self._fixed_size(field.type, field.array, pos)
                if size is None:
                    return None
                pos += size
            field = fields[step.field_index]
            if field.array == -1:
                return None
            for _ in range(step.index or 0):
                elem = self._fixed_size(field.type, None, pos)
                if elem is None:
                    return None
                pos += elem
            type_name = field.type
        if type_name in TIME_TYPES:
            sec = _align(pos, 4)
            return [(sec, 'int32'), (sec + 4, 'uint32')]
        size = PRIMITIVES[type_name][0]
        return [(_align(pos, size), type_name)]

    def _fixed_size(self, type_name: str, array: int | None, pos: int) -> int | None:
        """Bytes taken (incl. leading padding) at ``pos`` when independent of content."""
        if array == -1 or type_name in STRING_TYPES:
            return None
        count = 1 if array is None else array
        if type_name in PRIMITIVES:
            size = PRIMITIVES[type_name][0]
            return _align(pos, size) - pos + size * count if count else 0
        if type_name not in self.types or count > MAX_FIXED_ELEMENTS:
            return None  # walked per message instead (and checked against its length)
        start = pos
        for _ in range(count):
            for field in self.types[type_name]:
                member = self._fixed_size(field.type, field.array, pos)
                if member is None:
                    return None
                pos += member
        return pos - start

    # -- decoding ---------------------------------------------------------------------------
    def _endian(self, buf: bytes, number: int) -> str:
        if len(buf) < ENCAPSULATION_HEADER_SIZE:
            raise BagError(f'message {number} has {len(buf)} bytes, less than the CDR header',
                           source=self.schema_name, key=self.path)
        kind = buf[1]
        if kind in LITTLE_ENDIAN_KINDS:
            return '<'
        if kind in BIG_ENDIAN_KINDS:
            return '>'
        raise BagError(f'message {number}: unknown CDR encapsulation 0x{buf[0]:02x}{kind:02x}',
                       source=self.schema_name, key=self.path)

    def extract(self, buf: bytes, number: int = 0) -> float:
        """The field of one message (Python walk)."""
        endian = self._endian(buf, number)
        pos = 0
        type_name = self.root
        try:
            for step in self._steps:
                fields = self.types[type_name]
                for field in fields[:step.field_index]:
                    pos = self._walker.skip(buf, pos, field.type, field.array, endian)
                field = fields[step.field_index]
                if field.array is not None:
                    assert step.index is not None
                    if field.array == -1:
                        pos = _align(pos, 4)
                        (count,) = struct.unpack_from(endian + 'I', buf,
                                                      ENCAPSULATION_HEADER_SIZE + pos)
                        pos += 4
                        if step.index >= count:
                            raise BagError(
                                f'message {number}: index {step.index} out of range for '
                                f'{field.name} with {count} elements',
                                source=self.schema_name, key=self.path)
                    for _ in range(step.index):
                        pos = self._walker.skip(buf, pos, field.type, None, endian)
                type_name = field.type
            if type_name in TIME_TYPES:
                pos = _align(pos, 4)
                sec, nsec = struct.unpack_from(endian + 'iI', buf, ENCAPSULATION_HEADER_SIZE + pos)
                return float(sec + nsec * 1e-9)
            size, code = PRIMITIVES[type_name]
            pos = _align(pos, size)
            value = struct.unpack_from(endian + code, buf, ENCAPSULATION_HEADER_SIZE + pos)[0]
            return float(value)
        except struct.error as exc:
            raise BagError(f'message {number} ({len(buf)} bytes) ends before the field '
                           f'(at offset {ENCAPSULATION_HEADER_SIZE + pos})',
                           source=self.schema_name, key=self.path) from exc

    def extract_many(self, messages: Sequence[bytes]) -> npt.NDArray[np.float64]:
        """The field of every message, as float64."""
        if not messages:
            return np.empty(0, dtype=np.float64)
        if self.fixed_offsets is None:
            return np.fromiter((self.extract(m, i) for i, m in enumerate(messages)),
                               dtype=np.float64, count=len(messages))
        return self._gather(messages, self.fixed_offsets)

    def _gather(self, messages: Sequence[bytes], offsets: list[tuple[int, str]]
                ) -> npt.NDArray[np.float64]:
        lengths = np.fromiter((len(m) for m in messages), dtype=np.int64, count=len(messages))
        starts = np.zeros(len(messages), dtype=np.int64)
        np.cumsum(lengths[:-1], out=starts[1:])
        data = np.frombuffer(b''.join(messages), dtype=np.uint8)
        last_offset, last_type = offsets[-1]
        need = ENCAPSULATION_HEADER_SIZE + last_offset + PRIMITIVES[last_type][0]
        short = np.flatnonzero(lengths < need)
        if short.size:
            i = int(short[0])
            raise BagError(f'message {i} has {int(lengths[i])} bytes, the field needs {need}',
                           source=self.schema_name, key=self.path)
        kinds = data[starts + 1]
        little = np.isin(kinds, list(LITTLE_ENDIAN_KINDS))
        big = np.isin(kinds, list(BIG_ENDIAN_KINDS))
        if not np.all(little | big):
            i = int(np.flatnonzero(~(little | big))[0])
            raise BagError(f'message {i}: unknown CDR encapsulation kind {int(kinds[i])}',
                           source=self.schema_name, key=self.path)
        return gather_values(data, starts, offsets, big)
