"""Message definitions and type hashes, as rosbag2 (Jazzy) puts them in MCAP schemas.

The text is that of rosbag2_cpp's LocalMessageDefinitionSource: the type's .msg file, then for
each dependency not seen before (depth first, sorted within a file) a line of 80 '=', the line
'MSG: <type as the .msg file writes it>' and its text. The RIHS01 hash is rosidl's <Type>.json.
"""
import functools
import importlib.util
import json
import os
from pathlib import Path
import re
import sys

_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')  # rosbag2's regex
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string'}
_TYPE_NAME = re.compile(r'([a-zA-Z]\w*)/(?:([a-zA-Z]\w*)/)?([a-zA-Z]\w*)')


class DefinitionNotFoundError(LookupError):
    """No interface file of a type in any share directory."""


def normalize_type_name(type_name):
    """Return 'pkg/msg/Type' for 'pkg/Type' or 'pkg/msg/Type'."""
    match = _TYPE_NAME.fullmatch(type_name)
    if not match:
        raise ValueError(f'not a ROS type name: {type_name!r}')
    package, namespace, name = match.groups()
    return f"{package}/{namespace or 'msg'}/{name}"


@functools.lru_cache(maxsize=None)
def _shares(package):
    """Return the share directories that may hold `package`, best first."""
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    # <prefix>/lib/pythonX.Y/site-packages/<pkg> -> <prefix>; then the ament and Python prefixes
    prefixes = [Path(p).resolve().parents[3] for p in (spec.submodule_search_locations or [])
                if len(Path(p).resolve().parents) > 3] if spec else []
    prefixes += [Path(p) for p in (*os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep),
                                   sys.prefix, sys.base_prefix) if p]
    shares = [prefix / 'share' / package for prefix in prefixes]
    return [share for i, share in enumerate(shares) if share not in shares[:i] and share.is_dir()]


def _interface_file(type_name, suffix):
    package, namespace, name = normalize_type_name(type_name).split('/')
    for share in _shares(package):
        if (share / namespace / f'{name}{suffix}').is_file():
            return share / namespace / f'{name}{suffix}'
    raise DefinitionNotFoundError(f'{package}/{namespace}/{name}{suffix}')


@functools.lru_cache(maxsize=None)
def message_definition(type_name):
    """Return the ros2msg definition of `type_name` with its dependencies (cached)."""
    seen = set()

    def text_of(name, depth):
        if depth == 0:  # rosbag2's limit: 50 levels
            raise RecursionError(f'the definition of {type_name} nests too deep')
        text = _interface_file(name, '.msg').read_bytes().decode('utf-8')
        package = name.split('/')[0]
        for dep in sorted({t if '/' in t else f'{package}/{t}'
                           for t in _FIELD_TYPE.findall(text) if t not in _PRIMITIVES}):
            if dep not in seen:
                seen.add(dep)
                text += f"\n{'=' * 80}\nMSG: {dep}\n" + text_of(dep, depth - 1)
        return text

    return text_of(normalize_type_name(type_name), 50)


@functools.lru_cache(maxsize=None)
def type_description_hash(type_name):
    """Return the RIHS01 type hash of `type_name`, or None without its type description."""
    full = normalize_type_name(type_name)
    try:
        description = json.loads(_interface_file(full, '.json').read_text(encoding='utf-8'))
    except (DefinitionNotFoundError, OSError, ValueError):
        return None
    return next((entry.get('hash_string') for entry in description.get('type_hashes', [])
                 if entry.get('type_name') == full), None)
