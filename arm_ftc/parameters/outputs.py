"""
Checks and files of a run's outputs: the bag directory, the in-memory trajectory, the YAML.

`to_parameter_file` writes the file that reproduces a run (a bag carries it); `from_parameter_file`
reads it back; `annotated_parameter_file` writes a run's file for a user to edit
(`arm-ftc config`).
"""
import json
from pathlib import Path

from arm_ftc.parameters import defaults
from arm_ftc.parameters.rcl_yaml import flatten
from arm_ftc.parameters.schema import ConfigError, MAX_LOOP_BYTES, RUN_SECTIONS, SCHEMA
from arm_ftc.parameters.validation import find_package_file, is_set
import numpy as np
import yaml


def check_bag_output(path, overwrite):
    """Check before a run that a recorder can write its bag into directory `path`."""
    from arm_ftc.paths import directory_problem
    path = Path(path)
    problem = directory_problem(path)
    if problem:
        raise ConfigError(f'cannot write the bag to {str(path)!r}: {problem}')
    if not overwrite and path.is_dir() and ((path / 'metadata.yaml').exists()
                                            or any(path.glob('*.mcap'))):
        raise ConfigError(f'{str(path)!r} holds a bag already: replace it with --overwrite '
                          '(recorder.overwrite: true), or record to another directory')


def check_in_memory(config):
    """Check that the ROS-free loop's trajectory of `config` (every signal, every step) fits."""
    from arm_ftc.core.closed_loop import SIGNALS
    widths = {'n': config.model.n, 'p': config.model.p}
    per_step = 8 * (1 + sum(widths[w] for _, w in SIGNALS))
    if config.steps * per_step > MAX_LOOP_BYTES:
        longest = MAX_LOOP_BYTES // per_step * config['control_period']
        raise ConfigError(f"parameter 'duration' = {config['duration']!r}: the loop keeps every "
                          f'step in memory, {config.steps * per_step / 2 ** 30:.3g} GiB for '
                          f'{config.steps} steps, at most {MAX_LOOP_BYTES >> 30} GiB (duration '
                          f'<= {longest:.6g} s); sim streams a longer run to a bag')


def to_parameter_file(config, sections=RUN_SECTIONS):
    """Return the ROS 2 parameter YAML of a resolved config: a file that reproduces the run."""
    nested = {}
    for name, value in config.items():
        if SCHEMA[name].section not in sections:
            continue
        if isinstance(value, np.ndarray):
            value = value.ravel().tolist()
        node = nested
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return safe_dump({'/**': {'ros__parameters': nested}})


def safe_dump(document):
    """
    Return the YAML text PyYAML's safe_dump writes, through libyaml's emitter when it can.

    PyYAML's own emitter is pure Python, slow for a study of thousands of runs. libyaml's writes
    the same text for every value a run's file holds except strings outside printable ASCII,
    which it folds and escapes differently: a document with one of those takes PyYAML's.
    """
    dumper = getattr(yaml, 'CSafeDumper', None)
    if dumper is None or not _plain_strings(document):
        dumper = yaml.SafeDumper
    return yaml.dump(document, Dumper=dumper, sort_keys=False)


def _plain_strings(value):
    """Whether every string in `value` (keys too) is printable ASCII."""
    if isinstance(value, str):
        return value.isascii() and value.isprintable()
    if isinstance(value, dict):
        return all(_plain_strings(k) and _plain_strings(v) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return all(_plain_strings(v) for v in value)
    return True


def annotated_parameter_file(config, given, sections=RUN_SECTIONS):
    """
    Return the ROS 2 parameter YAML of a run with a comment on each value derived from the arm.

    `config` is the resolved whole graph, `given` what the user set ({full name: value}). Each
    value is written as the user gave it, as it was derived (`config.derived`: the note above
    it says where it came from and what to change it to), or as the schema's default, so that a
    run of the file derives nothing and is the run of `given`, bit for bit.
    """
    nested = {}
    for name, parameter in SCHEMA.items():
        if parameter.section not in sections:
            continue
        note = ''
        if is_set(given, name):
            value = given[name]
        elif name in config.derived:
            value, note = config.derived[name].value, config.derived[name].note
        elif name in ('urdf.armature', 'urdf.gravity') and getattr(config.model, 'mjcf', None):
            value = config[name]
            note = ("the MJCF's joint armature" if name == 'urdf.armature' else
                    "the MJCF's <option gravity>")
        elif name == 'urdf.armature' and config['model'] == 'urdf':
            value = defaults.ARMATURE
            note = (f'{defaults.ARMATURE:g} kg m^2 (kg) per joint: the reflected rotor inertia '
                    'G^2 Jm of a small geared drive, as the URDF has no field for it; your '
                    "motors' here, one number or one per joint")
        else:
            value = parameter.default
        if name == 'urdf.file' and value:
            value = str(Path(find_package_file(value, name)).resolve())
        node = nested
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = (value, note)
    lines = ['/**:', '  ros__parameters:']

    def emit(tree, indent):
        for key, item in tree.items():
            if isinstance(item, dict):
                lines.append(f"{' ' * indent}{key}:")
                emit(item, indent + 2)
                continue
            value, note = item
            if note:
                lines.append(f"{' ' * indent}# {note}")
            lines.append(f"{' ' * indent}{key}: {_yaml_value(value)}")

    emit(nested, 4)
    return '\n'.join(lines) + '\n'


def _yaml_value(value):
    """Write a value as rcl reads it back: floats exactly (repr), strings quoted."""
    if isinstance(value, (np.ndarray, np.generic)):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_yaml_value(v) for v in value) + ']'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    return json.dumps(str(value))


def from_parameter_file(text):
    """Read the text `to_parameter_file` writes back into {full name: value}."""
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)  # libyaml's parser, where built
    return dict(flatten(yaml.load(text, Loader=loader)['/**']['ros__parameters']))
