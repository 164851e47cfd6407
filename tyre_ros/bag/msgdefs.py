"""Message definitions and type hashes from the installed interface packages.

Builds the concatenated ``ros2msg`` text that rosbag2 stores as an MCAP schema
(``rosbag2_cpp::LocalMessageDefinitionSource::get_full_text``): the root ``.msg`` text, then
for each dependency, depth first in sorted order and each only once, a newline, a line of 80
``=``, a line ``MSG: pkg/Type`` and that type's ``.msg`` text.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from tyre_ros.bag.errors import BagError

SCHEMA_ENCODING = 'ros2msg'
DELIMITER = '=' * 80
#: recursion limit of rosbag2 (ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH)
MAX_RECURSION_DEPTH = 50
#: field types that are not messages
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
# the field-type pattern rosbag2 uses on .msg text ("foo_msgs/Bar" in "foo_msgs/Bar[] bar")
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_RE = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')


@dataclass(frozen=True)
class MessageDefinition:
    """Everything a bag stores about one message type."""

    msg_type: str  #: ``pkg/msg/Type``
    encoding: str  #: ``ros2msg``
    text: str  #: the concatenated definition
    type_hash: str  #: ``RIHS01_<hex>``, '' when the package ships no .json


def split_type(msg_type: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, 'msg', Type)."""
    match = _TYPE_RE.match(msg_type)
    if not match:
        raise BagError(f'message type {msg_type!r} is not of the form pkg/msg/Type')
    pkg, namespace, name = match.groups()
    return pkg, namespace or 'msg', name


def ament_prefixes() -> list[Path]:
    """Prefixes of AMENT_PREFIX_PATH, then ``sys.prefix``."""
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if Path(sys.prefix) not in prefixes:
        prefixes.append(Path(sys.prefix))
    return prefixes


def find_interface_file(msg_type: str, extension: str) -> Path | None:
    """``<prefix>/share/<pkg>/<ns>/<Type><extension>`` over the prefixes, or None."""
    pkg, namespace, name = split_type(msg_type)
    for prefix in ament_prefixes():
        candidate = prefix / 'share' / pkg / namespace / f'{name}{extension}'
        if candidate.is_file():
            return candidate
    return None


@functools.lru_cache(maxsize=256)
def _load_msg(msg_type: str) -> tuple[str, tuple[str, ...]]:
    path = find_interface_file(msg_type, '.msg')
    if path is None:
        searched = ', '.join(str(p / 'share') for p in ament_prefixes())
        raise BagError(f'no .msg definition for {msg_type} (searched {searched}); '
                       'set AMENT_PREFIX_PATH to the install prefix of its package')
    text = path.read_text(encoding='utf-8')
    pkg = split_type(msg_type)[0]
    deps: set[str] = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        dep = match.group(1)
        if dep in PRIMITIVE_TYPES:
            continue
        deps.add(dep if '/' in dep else f'{pkg}/{dep}')
    return text, tuple(sorted(deps))


def full_definition_text(msg_type: str) -> str:
    """The concatenated ``ros2msg`` definition, as rosbag2 writes it into an MCAP schema."""
    seen: set[str] = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'reached max recursion depth resolving definition of {msg_type}')
        text, deps = _load_msg(type_name)
        parts = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                parts.append(f'\n{DELIMITER}\nMSG: {dep}\n')
                parts.append(append(dep, depth - 1))
        return ''.join(parts)

    return append(msg_type, MAX_RECURSION_DEPTH)


@functools.lru_cache(maxsize=256)
def type_hash(msg_type: str) -> str:
    """The RIHS01 type hash from ``<Type>.json`` ('' when there is no such file)."""
    path = find_interface_file(msg_type, '.json')
    if path is None:
        return ''
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError) as exc:
        raise BagError(f'cannot read type hashes: {exc}', source=str(path)) from exc
    pkg, namespace, name = split_type(msg_type)
    wanted = f'{pkg}/{namespace}/{name}'
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == wanted:
            return str(entry.get('hash_string', ''))
    raise BagError(f'no type hash for {wanted} in type_hashes', source=str(path))


def message_definition(msg_type: str) -> MessageDefinition:
    """Definition text and hash of ``pkg/msg/Type`` from the installed packages."""
    pkg, namespace, name = split_type(msg_type)
    full = f'{pkg}/{namespace}/{name}'
    return MessageDefinition(full, SCHEMA_ENCODING, full_definition_text(full), type_hash(full))
