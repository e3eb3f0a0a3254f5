"""A small block-style YAML emitter in the layout yaml-cpp gives rosbag2's metadata files.

Maps are ``key: value`` with nested blocks indented by two spaces, sequences are indented
under their key with ``- `` items, ``None`` is ``~``, empty strings are ``""`` and any string
that would not read back as the same string is double-quoted (JSON escapes are valid YAML).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

_PLAIN = re.compile(r'^[A-Za-z0-9_./][A-Za-z0-9_./ +-]*$')


def scalar(value: Any) -> str:
    """Format one scalar (str, int, float, bool or None)."""
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        if value == '':
            return '""'
        if _PLAIN.match(value) and not value.endswith(' ') and yaml.safe_load(value) == value:
            return value
        return json.dumps(value)
    raise TypeError(f'cannot emit {type(value).__name__} as a YAML scalar')


def _is_block(value: Any) -> bool:
    return (isinstance(value, Mapping) and bool(value)) or (
        isinstance(value, list) and bool(value)
    )


def _lines(node: Any, indent: int) -> list[str]:
    pad = ' ' * indent
    out: list[str] = []
    if isinstance(node, Mapping):
        for key, value in node.items():
            if _is_block(value):
                out.append(f'{pad}{key}:')
                out.extend(_lines(value, indent + 2))
            elif isinstance(value, Mapping):
                out.append(f'{pad}{key}: {{}}')
            elif isinstance(value, list):
                out.append(f'{pad}{key}: []')
            else:
                out.append(f'{pad}{key}: {scalar(value)}')
        return out
    if isinstance(node, Sequence) and not isinstance(node, str):
        for item in node:
            if _is_block(item):
                inner = _lines(item, indent + 2)
                inner[0] = f'{pad}- {inner[0][indent + 2:]}'
                out.extend(inner)
            else:
                out.append(f'{pad}- {scalar(item)}')
        return out
    return [f'{pad}{scalar(node)}']


def dump(node: Mapping[str, Any]) -> str:
    """Emit a mapping as a block YAML document ending in a newline."""
    return '\n'.join(_lines(node, 0)) + '\n'
