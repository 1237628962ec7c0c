"""
Checks and files of a run's outputs: the bag directory, the in-memory trajectory, the YAML.

`to_parameter_file` writes the file that reproduces a run (a bag carries it); `from_parameter_file`
reads it back.
"""
from pathlib import Path

from arm_ftc.parameters.rcl_yaml import flatten
from arm_ftc.parameters.schema import ConfigError, MAX_LOOP_BYTES, RUN_SECTIONS, SCHEMA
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
    return yaml.safe_dump({'/**': {'ros__parameters': nested}}, sort_keys=False)


def from_parameter_file(text):
    """Read the text `to_parameter_file` writes back into {full name: value}."""
    return dict(flatten(yaml.safe_load(text)['/**']['ros__parameters']))
