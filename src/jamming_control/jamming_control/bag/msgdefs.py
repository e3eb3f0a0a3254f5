"""Complete message definitions in rosbag2's ``ros2msg`` schema format, from installed files.

rosbag2 (``rosbag2_cpp/message_definitions/local_message_definition_source.cpp``, Jazzy) stores
one MCAP Schema per message type: name ``pkg/msg/Type``, encoding ``ros2msg``, data the
*complete* definition: the type's own ``.msg`` file verbatim, then for every dependency not
seen yet (in sorted order of the dependency names as written in the parent, depth first) a
newline, a line of 80 ``=``, a line ``MSG: <dependency name>`` and that dependency's text. A
dependency name is the field type as spelled in the parent file (``std_msgs/Header``), or
``<parent package>/<Type>`` for a package-relative type (``Connection`` inside
``jamming_interfaces``). When no ``.msg`` file exists rosbag2 falls back to the ``.idl`` files
(encoding ``ros2idl``, every definition preceded by the delimiter with ``IDL:``); this module
does the same.

The text is always read from the interface files installed under a prefix of
``AMENT_PREFIX_PATH`` (``<prefix>/share/<pkg>/<msg|srv|action>/<Type>.msg``); a package counts
as installed where the ament resource index marks it, as ``ament_index_cpp`` requires.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

from jamming_control.errors import MessageDefinitionError

SCHEMA_ENCODING_MSG = 'ros2msg'
SCHEMA_ENCODING_IDL = 'ros2idl'
MESSAGE_ENCODING = 'cdr'
PROFILE = 'ros2'
DELIMITER_LINE = '=' * 80
MAX_RECURSION_DEPTH = 50

# The same regular expressions rosbag2 uses to find the field types of a definition.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_ROS_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$')
# rosbag2's primitive list, plus wstring (rosbag2 would look for a package-relative
# ``wstring`` type, fail and fall back to IDL; no stack type uses wstring).
PRIMITIVE_TYPES = frozenset(
    {
        'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
        'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
    }
)


@dataclass(frozen=True)
class MessageDefinition:
    """A complete definition as stored in a Schema record.

    ``type_name`` is the canonical ``pkg/msg/Type``; ``encoding`` is ``ros2msg`` or
    ``ros2idl``; ``text`` is the complete definition; ``type_hash`` is the REP-2011 hash string
    (``RIHS01_...``) from the installed ``.json`` type description, or ``''`` if none is
    installed.
    """

    type_name: str
    encoding: str
    text: str
    type_hash: str


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """Split ``pkg/Type`` or ``pkg/ns/Type`` into (package, namespace, type).

    The namespace defaults to ``msg``. Raises :class:`MessageDefinitionError` for a name that
    is not of either form.
    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise MessageDefinitionError(
            f'invalid message type name {type_name!r}: expected "pkg/msg/Type" or "pkg/Type"'
        )
    package, namespace, name = match.group(1), match.group(2) or 'msg', match.group(3)
    return package, namespace, name


def canonical_type_name(type_name: str) -> str:
    """Return ``pkg/ns/Type`` for ``pkg/Type`` or ``pkg/ns/Type`` (raises like split)."""
    package, namespace, name = split_type_name(type_name)
    return f'{package}/{namespace}/{name}'


def parse_msg_dependencies(text: str, package: str) -> list[str]:
    """Return the sorted, de-duplicated non-primitive field types of a ``.msg`` text.

    A package-relative type becomes ``<package>/<Type>``; constants and comments are not
    dependencies. Mirrors rosbag2's ``parse_msg_dependencies`` (a ``std::set``, hence sorted).
    """
    dependencies: set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(dependencies)


def parse_idl_dependencies(text: str) -> list[str]:
    """Return the sorted ``#include``d definitions (``pkg/msg/Type``) of an ``.idl`` text."""
    return sorted({match.group(1) for match in _IDL_INCLUDE.finditer(text)})


def ament_prefixes() -> list[Path]:
    """Return the prefixes of ``AMENT_PREFIX_PATH`` in order (empty when unset)."""
    raw = os.environ.get('AMENT_PREFIX_PATH', '')
    return [Path(entry) for entry in raw.split(os.pathsep) if entry]


class MessageDefinitionSource:
    """Builds and caches complete definitions from installed interface files.

    ``prefixes`` overrides ``AMENT_PREFIX_PATH`` (read once, at the first look-up). Reads
    files only; not thread-safe (give each thread its own source or lock around it).
    """

    def __init__(self, prefixes: list[Path] | None = None) -> None:
        self._prefixes = prefixes
        self._share_dirs: dict[str, Path] = {}
        self._texts: dict[tuple[str, str], str] = {}
        self._definitions: dict[str, MessageDefinition] = {}

    def _prefix_list(self) -> list[Path]:
        if self._prefixes is None:
            self._prefixes = ament_prefixes()
        return self._prefixes

    def share_dir(self, package: str) -> Path:
        """Return ``<prefix>/share/<package>`` of the first prefix whose index lists it."""
        cached = self._share_dirs.get(package)
        if cached is not None:
            return cached
        prefixes = self._prefix_list()
        for prefix in prefixes:
            marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
            if marker.is_file():
                share = prefix / 'share' / package
                self._share_dirs[package] = share
                return share
        searched = ', '.join(str(prefix) for prefix in prefixes) or '(AMENT_PREFIX_PATH unset)'
        raise MessageDefinitionError(
            f'package {package!r} is not installed in any prefix of AMENT_PREFIX_PATH: '
            f'{searched}'
        )

    def _read(self, type_name: str, extension: str) -> str | None:
        key = (type_name, extension)
        if key in self._texts:
            return self._texts[key]
        package, namespace, name = split_type_name(type_name)
        path = self.share_dir(package) / namespace / f'{name}{extension}'
        try:
            text = path.read_text(encoding='utf-8')
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise MessageDefinitionError(f'cannot read {path}: {exc.strerror}') from exc
        self._texts[key] = text
        return text

    def _full_text(self, root: str, extension: str) -> str | None:
        """Concatenate like rosbag2's ``append_recursive``; ``None`` if the root file is absent.

        Raises :class:`MessageDefinitionError` when a dependency is missing.
        """
        root_text = self._read(root, extension)
        if root_text is None:
            return None
        seen: set[str] = set()
        label = 'MSG' if extension == '.msg' else 'IDL'

        def append(type_name: str, text: str, depth: int) -> str:
            if depth <= 0:
                raise MessageDefinitionError(
                    f'reached the maximum recursion depth resolving the definition of {root}'
                )
            package = split_type_name(type_name)[0]
            if extension == '.msg':
                dependencies = parse_msg_dependencies(text, package)
            else:
                dependencies = parse_idl_dependencies(text)
            parts = [text]
            for dependency in dependencies:
                if dependency in seen:
                    continue
                seen.add(dependency)
                dependency_text = self._read(dependency, extension)
                if dependency_text is None:
                    raise MessageDefinitionError(
                        f'definition of {dependency} (needed by {type_name}) is not installed'
                    )
                parts.append(f'\n{DELIMITER_LINE}\n{label}: {dependency}\n')
                parts.append(append(dependency, dependency_text, depth - 1))
            return ''.join(parts)

        body = append(root, root_text, MAX_RECURSION_DEPTH)
        if extension == '.idl':
            return f'{DELIMITER_LINE}\n{label}: {root}\n{body}'
        return body

    def type_hash(self, type_name: str) -> str:
        """Return the installed REP-2011 hash (``RIHS01_...``) of a type, ``''`` if absent."""
        canonical = canonical_type_name(type_name)
        package, namespace, name = split_type_name(canonical)
        path = self.share_dir(package) / namespace / f'{name}.json'
        try:
            document = json.loads(path.read_text(encoding='utf-8'))
        except FileNotFoundError:
            return ''
        except (OSError, ValueError) as exc:
            raise MessageDefinitionError(
                f'cannot read the type description {path}: {exc}'
            ) from exc
        for entry in document.get('type_hashes', []):
            if entry.get('type_name') == canonical:
                return str(entry.get('hash_string', ''))
        return ''

    def definition(self, type_name: str) -> MessageDefinition:
        """Return the complete definition of ``type_name`` (``pkg/msg/Type`` or ``pkg/Type``).

        Raises :class:`MessageDefinitionError` if the package, the type or a dependency is
        not installed, or the name is malformed.
        """
        canonical = canonical_type_name(type_name)
        cached = self._definitions.get(canonical)
        if cached is not None:
            return cached
        text = self._full_text(canonical, '.msg')
        encoding = SCHEMA_ENCODING_MSG
        if text is None:
            text = self._full_text(canonical, '.idl')
            encoding = SCHEMA_ENCODING_IDL
        if text is None:
            package, namespace, name = split_type_name(canonical)
            raise MessageDefinitionError(
                f'no definition of {canonical} is installed: neither {name}.msg nor {name}.idl '
                f'in {self.share_dir(package) / namespace}'
            )
        definition = MessageDefinition(canonical, encoding, text, self.type_hash(canonical))
        self._definitions[canonical] = definition
        return definition


def parse_constants(definition_text: str) -> dict[str, int | float | str]:
    """Return the constants of the *top-level* part of a ``ros2msg`` complete definition.

    ``uint8 MODE_SOFT=1`` gives ``{'MODE_SOFT': 1}``; used by the tools to name enum values
    from the bag's own schema instead of a hand-written table.
    """
    top = definition_text.split(f'\n{DELIMITER_LINE}\n', 1)[0]
    constants: dict[str, int | float | str] = {}
    pattern = re.compile(r'^\s*([a-z0-9_]+)\s+([A-Z][A-Z0-9_]*)\s*=\s*([^#\n]*?)\s*(?:#.*)?$')
    for line in top.splitlines():
        match = pattern.match(line)
        if match is None:
            continue
        field_type, name, raw = match.groups()
        value: int | float | str
        if field_type == 'string':
            value = raw.strip('"\'')
        elif field_type.startswith('float'):
            value = float(raw)
        elif field_type == 'bool':
            value = int(raw.lower() == 'true')
        else:
            value = int(raw, 0)
        constants[name] = value
    return constants
