"""Shared by the bag tests: where the interface definitions are, and CDR built by hand."""

from __future__ import annotations

import os
import struct
from pathlib import Path

from jamming_control.bag.msgdefs import MessageDefinitionSource
from jamming_control.errors import MessageDefinitionError

ROOT = Path(__file__).resolve().parent.parent


def prefixes() -> list[Path]:
    """The install prefixes to read ``.msg`` files from: AMENT_PREFIX_PATH, else the workspace."""
    env = os.environ.get('AMENT_PREFIX_PATH')
    if env:
        return [Path(entry) for entry in env.split(os.pathsep) if entry]
    return [ROOT / 'install' / 'jamming_interfaces', ROOT / '.venv']


def definitions_of(*packages: str) -> MessageDefinitionSource:
    """A definition source that has ``packages`` installed.

    :raises AssertionError: one is missing (run ``make setup``): a test must not pass without
        the definitions it checks against.
    """
    found = MessageDefinitionSource(prefixes())
    for package in packages:
        try:
            found.share_dir(package)
        except MessageDefinitionError as exc:
            raise AssertionError(f'interfaces not installed (run make setup): {exc}') from exc
    return found


def cdr_string(text: str) -> bytes:
    """std_msgs/String, CDR little endian, built by hand."""
    raw = text.encode() + b'\x00'
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(raw)) + raw
