"""Message definition text and type hashes, as rosbag2 (Jazzy) stores them in MCAP schemas.

The concatenated ``ros2msg`` text follows rosbag2_cpp's
``rosbag2_cpp/src/rosbag2_cpp/message_definitions/local_message_definition_source.cpp``
(``LocalMessageDefinitionSource::get_full_text``):

* the raw ``.msg`` file of the top type (from ``<share>/<pkg>/msg/<Type>.msg``), then, for each
  dependency not seen before, depth first and in ``std::set`` (sorted) order within a file::

      "\\n" + "=" * 80 + "\\n" + "MSG: " + dep + "\\n" + <dep's .msg text, recursively>

* dependencies are the field types found by the regex
  ``(?:^|\\n)\\s*([a-zA-Z0-9_/]+)(?:\\[[^\\]]*\\])?\\s+`` minus the primitive types; a type
  without ``/`` gets the current package prepended.  The ``MSG:`` line therefore carries the
  name as written in the ``.msg`` file, e.g. ``MSG: std_msgs/Header`` and
  ``MSG: builtin_interfaces/Time`` -- without ``msg/``.

The type hash (``RIHS01_...``) is what rosbag2 Jazzy stores as ``type_description_hash`` in
``metadata.yaml`` and as the ``topic_type_hash`` channel metadata; it is read from the
``<Type>.json`` type description that rosidl installs next to the ``.msg`` file.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
from pathlib import Path
import re
import sys
from typing import List, Optional, Set, Tuple

__all__ = [
    'DefinitionNotFoundError',
    'message_definition',
    'dependencies',
    'type_description_hash',
    'package_share_directory',
    'split_type_name',
    'normalize_type_name',
]

DELIMITER = '=' * 80 + '\n'

# Same pattern as rosbag2_cpp's MSG_FIELD_TYPE_REGEX (ECMAScript there; '^' is start of text).
_MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')

_PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8',
    'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string',
})

_ROS_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_NO_NAMESPACE_RE = re.compile(rf'^({_ROS_NAME})/({_ROS_NAME})$')
_WITH_NAMESPACE_RE = re.compile(rf'^({_ROS_NAME})/({_ROS_NAME})/({_ROS_NAME})$')


class DefinitionNotFoundError(LookupError):
    """No interface file for a type could be found in any share directory."""


def split_type_name(type_name: str) -> Tuple[str, str, str]:
    """``"pkg/msg/Type"`` or ``"pkg/Type"`` -> ``("pkg", "msg", "Type")``."""
    m = _NO_NAMESPACE_RE.match(type_name)
    if m:
        return m.group(1), 'msg', m.group(2)
    m = _WITH_NAMESPACE_RE.match(type_name)
    if m:
        return m.group(1), m.group(2), m.group(3)
    raise ValueError(f'Invalid topic_type: {type_name!r}')


def normalize_type_name(type_name: str) -> str:
    """``"pkg/Type"`` -> ``"pkg/msg/Type"``; full names are returned unchanged."""
    pkg, ns, name = split_type_name(type_name)
    return f'{pkg}/{ns}/{name}'


@functools.lru_cache(maxsize=None)
def _share_candidates(package: str) -> Tuple[Path, ...]:
    """Share directories that may hold ``package``, best first (deduplicated)."""
    found: List[Path] = []
    # 1. The ament index (a sourced ROS install, or a venv with AMENT_PREFIX_PATH set).
    try:
        from ament_index_python.packages import get_package_share_directory

        found.append(Path(get_package_share_directory(package)))
    except Exception:  # not installed, AMENT_PREFIX_PATH unset, or package unknown
        pass
    # 2. Next to the Python package: <prefix>/lib/pythonX.Y/site-packages/<pkg> ->
    #    <prefix>/share/<pkg>.  True for /opt/ros/<distro> and for the PyPI ROS wheels.
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None:
        locations = list(spec.submodule_search_locations or [])
        if not locations and spec.origin:
            locations = [str(Path(spec.origin).parent)]
        for loc in locations:
            p = Path(loc).resolve()
            # .../<prefix>/lib/pythonX.Y/{site,dist}-packages/<pkg>
            if len(p.parents) >= 4:
                found.append(p.parents[3] / 'share' / package)
    # 3. Interpreter prefixes (venvs put data_files under sys.prefix/share).
    for prefix in {sys.prefix, sys.base_prefix}:
        found.append(Path(prefix) / 'share' / package)
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            found.append(Path(prefix) / 'share' / package)
    out: List[Path] = []
    for p in found:
        if p not in out and p.is_dir():
            out.append(p)
    return tuple(out)


def package_share_directory(package: str) -> Path:
    """The share directory of an installed ROS package (ament index first, then fallbacks)."""
    cands = _share_candidates(package)
    if not cands:
        raise DefinitionNotFoundError(f'share directory of package {package!r} not found')
    return cands[0]


def _interface_file(package: str, namespace: str, name: str, ext: str) -> Path:
    for share in _share_candidates(package):
        f = share / namespace / f'{name}{ext}'
        if f.is_file():
            return f
    raise DefinitionNotFoundError(f'{package}/{namespace}/{name}{ext}')


@functools.lru_cache(maxsize=None)
def _load_msg_spec(type_name: str) -> Tuple[str, Tuple[str, ...]]:
    """(raw .msg text, sorted dependency names as written) of one type."""
    package, namespace, name = split_type_name(type_name)
    path = _interface_file(package, namespace, name, '.msg')
    # rosbag2 reads the file with std::ifstream in text mode: bytes unchanged on POSIX.
    text = path.read_bytes().decode('utf-8')
    deps: Set[str] = set()
    for m in _MSG_FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVE_TYPES:
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    # std::set<std::string> iterates in byte-wise lexicographic order.
    return text, tuple(sorted(deps, key=lambda s: s.encode('utf-8')))


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """Full concatenated ``ros2msg`` definition of ``type_name`` (cached)."""
    seen: Set[str] = set()

    def append_recursive(t: str, depth: int) -> str:
        if depth <= 0:
            raise RuntimeError(f'Reached max recursion depth resolving definition of {type_name}')
        text, deps = _load_msg_spec(t)
        result = text
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                result += '\n' + DELIMITER + 'MSG: ' + dep + \
                    '\n' + append_recursive(dep, depth - 1)
        return result

    # ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH is 50.
    return append_recursive(type_name, 50)


def dependencies(type_name: str) -> List[str]:
    """Every type named in the ``MSG:`` lines of :func:`message_definition`, in order."""
    return [line[5:] for line in message_definition(
        type_name).split('\n') if line.startswith('MSG: ')]


@functools.lru_cache(maxsize=None)
def type_description_hash(type_name: str) -> Optional[str]:
    """The ``RIHS01_<sha256>`` type hash of ``type_name``, or None if no type description found."""
    package, namespace, name = split_type_name(type_name)
    full = f'{package}/{namespace}/{name}'
    try:
        path = _interface_file(package, namespace, name, '.json')
    except DefinitionNotFoundError:
        return None
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == full:
            return entry.get('hash_string')
    return None
