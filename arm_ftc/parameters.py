"""
Every run parameter, declared once: name, default, description, rule, and who reads it.

The same ROS 2 parameter YAML files drive the nodes (through `--ros-args --params-file`) and the
ROS-free closed loop (through `load_config`); both validate through `resolve`, so a file that
one accepts the other accepts too. A parameter that breaks its rule raises `ConfigError`,
whose one-line message names the parameter, the value given and the rule.
"""
from dataclasses import dataclass
import difflib
from fractions import Fraction
import math
from pathlib import Path
import sys

from arm_ftc.core.models import make_model, MODEL_NAMES, MODELS
import numpy as np
import yaml

# Parameters ROS itself may put into any node's file; they are not ours to reject.
ROS_OWNED_PREFIXES = ('use_sim_time', 'qos_overrides.', 'start_type_description_service')


class ConfigError(ValueError):
    """A bad parameter or parameter file; str() is the one line a user sees."""


@dataclass(frozen=True)
class Parameter:
    name: str
    default: object
    description: str
    kind: str  # "string", "double", "integer", "bool", "per_joint", "optional_per_joint",
    #            "per_parameter", "gain_matrix"; optional_per_joint: empty stays empty (= off);
    #            "strings", "doubles" (lists of any length), "vector3"
    rule: str = ''  # "positive", "nonnegative", "negative", "positive_odd", or "a|b|c" choices
    section: str = 'run'
    readers: tuple = ()  # further sections whose node declares and reads it too

    @property
    def required(self):
        return self.default is None


_RUN = [
    Parameter('model', 'two_link', 'Arm model: ' + ', '.join(sorted(MODELS)) + ' (closed forms), '
              'or urdf (any serial arm from a URDF, through Pinocchio: the urdf.* parameters).',
              'string', '|'.join(MODEL_NAMES)),
    Parameter('control_period', 0.001, 'Control period h in s; every node steps at this period.',
              'double', 'positive'),
    Parameter('duration', 20.0, 'Simulated time of a run in s.', 'double', 'positive'),
    Parameter('lockstep', True, "True: the plant waits for each step's torque (deterministic). "
              'False: the plant runs on a wall-clock timer and holds the latest torque.', 'bool'),
    Parameter('real_time_factor', 1.0, 'With lockstep false: simulated seconds per wall second.',
              'double', 'positive'),
    Parameter('peer_timeout', 5.0, "Wall seconds (steady clock) a node waits for a peer's "
              'message before it reports the missing topic and stops, free-running too (plus a '
              "step's wall period there). Before step 0 the plant waits this long for every "
              'peer and names the missing ones; the other nodes wait twice as long for their '
              'first message, so that the plant reports first.', 'double', 'positive'),
    Parameter('wait_for_recorder', False, 'The plant starts only once a recorder subscribes to '
              'every topic (the runner and the launch file set it when they record).', 'bool'),
]

# Read with model: urdf only (see arm_ftc.core.models.urdf); every node builds the model.
_URDF = [
    Parameter('urdf.file', '', 'With model urdf: the URDF file, a path or relative to the '
              "package's share directory (urdf/puma560.urdf).", 'string'),
    Parameter('urdf.joints', [], "The joints to control, in the URDF's order; the other movable "
              'joints are locked. Empty means every movable joint.', 'strings'),
    Parameter('urdf.locked_positions', [], "Position of each locked joint, in the URDF's order, "
              'rad (or m); empty means 0.', 'doubles'),
    Parameter('urdf.gravity', [0.0, 0.0, -9.81], "Gravity in the URDF's base frame, m/s^2.",
              'vector3'),
    Parameter('urdf.armature', [], 'Reflected motor inertia G^2 Jm per controlled joint, '
              "kg m^2, added to M's diagonal (a URDF has no field for it); empty means 0.",
              'doubles', 'nonnegative'),
    Parameter('urdf.parameters', 'base', 'theta: base (the identifiable base parameters, by QR '
              'with pivoting), full (10 per link and the armature), or ' +
              ', '.join(sorted(MODELS)) + " (the base parameters in that closed-form model's "
              'basis, for its gains and estimates; the URDF must be that arm).', 'string',
              '|'.join(('base', 'full') + tuple(sorted(MODELS)))),
]

_PLANT = [
    Parameter('plant.substeps', 1, 'RK4 steps per control period.', 'integer', 'positive',
              'plant'),
    Parameter('plant.initial_position', None, 'q(0) in rad.', 'per_joint', '', 'plant'),
    Parameter('plant.initial_velocity', [], "q'(0) in rad/s; empty means zero.", 'per_joint', '',
              'plant'),
    Parameter('plant.backlash.slope', None, 'Backlash slope D > 0 per joint.', 'per_joint',
              'positive', 'plant'),
    Parameter('plant.backlash.right', None, 'Backlash right crossing Sr > 0 per joint, N m.',
              'per_joint', 'positive', 'plant'),
    Parameter('plant.backlash.left', None, 'Backlash left crossing Sl < 0 per joint, N m.',
              'per_joint', 'negative', 'plant'),
    Parameter('plant.backlash.initial_output', [], 'phi(0) per joint, N m; the paper gives none, '
              'empty means 0 (the gear in the middle of its play).', 'per_joint', '', 'plant'),
    Parameter('plant.effort_limit', [], 'Drive saturation per joint, N m > 0: the commanded tau '
              'is clipped to [-limit, limit] before the backlash; empty means off '
              "(the paper's unlimited drive).", 'optional_per_joint', 'positive', 'plant'),
    Parameter('plant.position_limit_lower', [], 'Hard stop per joint, rad: q is held at it and '
              'the velocity into it zeroed (inelastic); below plant.position_limit_upper, at most '
              'q(0); empty means off.', 'optional_per_joint', '', 'plant'),
    Parameter('plant.position_limit_upper', [], 'Hard stop per joint, rad, as '
              'plant.position_limit_lower; at least q(0); empty means off.',
              'optional_per_joint', '', 'plant'),
    Parameter('plant.state_bound', 1e3, "The run stops with a fault when a joint's q (rad) or q' "
              '(rad/s) is non-finite or beyond +-this bound.', 'double', 'positive', 'plant'),
]

_REFERENCE = [
    Parameter('reference.type', 'sinusoid', 'sinusoid: offset + amplitude sin(frequency t + '
              'phase); setpoint: the constant offset.', 'string', 'sinusoid|setpoint',
              'reference'),
    Parameter('reference.amplitude', [], 'Per joint, rad; empty means 0.', 'per_joint', '',
              'reference'),
    Parameter('reference.frequency', [], 'Per joint, rad/s; empty means 0.', 'per_joint', '',
              'reference'),
    Parameter('reference.phase', [], 'Per joint, rad; empty means 0.', 'per_joint', '',
              'reference'),
    Parameter('reference.offset', [], 'Per joint, rad; empty means 0.', 'per_joint', '',
              'reference'),
]

_COMMAND_FILTER = [
    Parameter('command_filter.r1', None, 'Levant differentiator gain r1 per joint (15).',
              'per_joint', 'positive', 'command_filter', ('controller',)),
    Parameter('command_filter.r2', None, 'Levant differentiator gain r2 per joint (15).',
              'per_joint', 'positive', 'command_filter', ('controller',)),
    Parameter('command_filter.discretisation', 'explicit', 'explicit: forward Euler in substeps; '
              'implicit: backward Euler, chattering-free (Acary-Brogliato).', 'string',
              'explicit|implicit', 'command_filter', ('controller',)),
    Parameter('command_filter.substeps', 10, 'Filter steps per control period.', 'integer',
              'positive', 'command_filter', ('controller',)),
    Parameter('command_filter.x2c_dot_sample', 'new_input', "x2c' = l1 at t_k, where the held "
              'alpha1 jumps: new_input evaluates l1 with alpha1_k (as (15) reads), held_input '
              "with alpha1_k-1 (the filter's derivative at the end of the last period).",
              'string', 'new_input|held_input', 'command_filter', ('controller',)),
]

_CONTROLLER = [
    Parameter('controller.k1', None, 'Gain k1 of alpha1 and of the compensation (16), (19).',
              'double', 'nonnegative', 'controller'),
    Parameter('controller.k2', None, 'Gain k2 of tau (16).', 'double', 'nonnegative',
              'controller'),
    Parameter('controller.phi1', None, 'Finite-time gain phi1 of alpha1 (16); 0 in the baseline.',
              'double', 'nonnegative', 'controller'),
    Parameter('controller.phi2', None, 'Finite-time gain phi2 of tau (16); 0 in the baseline.',
              'double', 'nonnegative', 'controller'),
    Parameter('controller.kappa1', None, 'Finite-time gain kappa1 of the compensation (19); 0 in '
              'the baseline.', 'double', 'nonnegative', 'controller'),
    Parameter('controller.gamma_numerator', 3, 'g1 of gamma = g1/g2, odd, 1/2 < gamma < 1.',
              'integer', 'positive_odd', 'controller'),
    Parameter('controller.gamma_denominator', 5, 'g2 of gamma = g1/g2, odd.', 'integer',
              'positive_odd', 'controller'),
    Parameter('controller.adaptation_gain', None, 'Gamma of (17): p diagonal entries, or p*p '
              'entries row by row; symmetric positive definite.', 'gain_matrix', '', 'controller'),
    Parameter('controller.rho', None, 'Leakage rho of the adaptive law (17).', 'double',
              'nonnegative', 'controller'),
    Parameter('controller.leakage', 'gamma', "Where Gamma acts in (17), lost from the paper's "
              "text: gamma, theta^' = -Gamma (Y^T v2 + 2 rho theta^), as the proof's (32) needs; "
              "identity, theta^' = -Gamma Y^T v2 - 2 rho theta^ (the other reading).", 'string',
              'gamma|identity', 'controller'),
    Parameter('controller.initial_estimate', None, 'theta^(0), one entry per model parameter, '
              "or one number: that factor of the model's true theta (0.5: theta/2).",
              'per_parameter', '', 'controller'),
    Parameter('controller.substeps', 10, 'Euler steps per period for the compensation xi1 (19).',
              'integer', 'positive', 'controller'),
    Parameter('controller.effort_limit', [], 'The torque limit the controller knows, N m > 0 per '
              'joint: it clips its tau to [-limit, limit] and freezes theta^ (17) on every step '
              'it clipped (conditional-integration anti-windup, a per-arm trade: see '
              'core.controller.SaturatingController); empty means off.',
              'optional_per_joint', 'positive', 'controller'),
    Parameter('controller.torque_bound', 1e6, "The run stops with a fault when a joint's "
              'commanded tau (N m) is non-finite or beyond +-this bound; the plant checks it on '
              'every command.', 'double', 'positive', 'controller', ('plant',)),
]

_RECORDER = [
    Parameter('recorder.output', 'output/run', 'Bag directory the recorder writes (rosbag2 '
              'layout: metadata.yaml and one .mcap file).', 'string', '', 'recorder'),
    Parameter('recorder.overwrite', False, 'Replace an existing bag in recorder.output.', 'bool',
              '', 'recorder'),
]

SCHEMA = {p.name: p for p in
          _RUN + _URDF + _PLANT + _REFERENCE + _COMMAND_FILTER + _CONTROLLER + _RECORDER}
SECTIONS = ('run', 'plant', 'reference', 'command_filter', 'controller', 'recorder')
# The sections that describe the simulated run itself (what a bag must carry to be re-run).
RUN_SECTIONS = ('run', 'plant', 'reference', 'command_filter', 'controller')


def parameters_of(*sections):
    """
    Return the declarations a node reads.

    Those are the shared run parameters, the parameters of its own sections, and those of other
    sections that name one of its sections among their `readers`.
    """
    wanted = {'run', *sections}
    return [p for p in SCHEMA.values() if p.section in wanted or wanted.intersection(p.readers)]


class Config(dict):
    """Validated parameters by full name, plus the model they were checked against."""

    def __init__(self, values, model, warnings):
        super().__init__(values)
        self.model = model
        self.warnings = warnings

    @property
    def gamma(self):
        return Fraction(self['controller.gamma_numerator'], self['controller.gamma_denominator'])

    @property
    def period_ns(self):
        return round(self['control_period'] * 1e9)

    @property
    def steps(self):
        return int(round(self['duration'] / self['control_period']))


def load_parameter_file(path):
    """
    Read a ROS 2 parameter YAML file into {full name: value}.

    Sections for `/**` and for node names are merged, as every node of the graph would read them;
    the same parameter set to two different values in two sections is an error, since the nodes
    would then disagree about the run.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except FileNotFoundError:
        raise ConfigError(f'parameter file {path!r} does not exist') from None
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise ConfigError(f'parameter file {path!r} is not valid YAML{where}') from None
    if not isinstance(document, dict):
        raise ConfigError(
            f"parameter file {path!r} must map node names (or '/**') to 'ros__parameters'")
    values, origin = {}, {}
    for node, body in document.items():
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            raise ConfigError(
                f"parameter file {path!r}: section {node!r} has no 'ros__parameters'")
        for name, value in flatten(body['ros__parameters'] or {}):
            if isinstance(value, list) and len({type(v) for v in value}) > 1:
                raise ConfigError(f'parameter {name!r} = {value}: ROS 2 needs every element of a '
                                  f'list to have one type (write 1.0, not 1, among floats)')
            if name in values and values[name] != value:
                raise ConfigError(f'parameter {name!r} is {values[name]!r} in section '
                                  f'{origin[name]!r} but {value!r} in section {node!r}')
            values[name], origin[name] = value, node
    return values


def load_config(path, overrides=None, sections=SECTIONS):
    """Read and check a parameter file, with `overrides` ({full name: value}) on top of it."""
    given = load_parameter_file(path)
    given.update(overrides or {})
    return resolve(given, sections)


def flatten(mapping, prefix=''):
    """Yield (dotted full name, value) of every leaf of a nested mapping."""
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            yield from flatten(value, name + '.')
        else:
            yield name, value


def resolve(given, sections=SECTIONS):
    """
    Check `given` ({full name: value}) against the schema; return a Config with defaults filled.

    Only the parameters of `sections` (and the shared run parameters) are checked and returned,
    so each node validates what it uses; names that belong to no section are always an error.
    """
    for name in given:
        if name not in SCHEMA and not name.startswith(ROS_OWNED_PREFIXES):
            close = difflib.get_close_matches(name, SCHEMA, n=1)
            hint = f'; did you mean {close[0]!r}?' if close else ''
            raise ConfigError(f'unknown parameter {name!r}{hint}')
    declared = parameters_of(*sections)
    model = make_run_model(given)
    values = {p.name: _coerce(p, given.get(p.name, p.default), model) for p in declared}
    _check_timing(values)
    if 'plant' in sections:
        _check_plant(values)
    warnings = []
    if 'controller' in sections:
        _check_controller(values, model, warnings)
    return Config(values, model, warnings)


def make_run_model(given, description=None):
    """
    Build the arm model that `given` ({full name: value}) names, its urdf.* options checked.

    With model urdf, `description` (the URDF text, as a bag holds it) stands in for urdf.file.
    """
    name = given.get('model', SCHEMA['model'].default)
    _check_choice(SCHEMA['model'], name)
    if name != 'urdf':
        return make_model(name)
    options = {p.name: _coerce(p, given.get(p.name, p.default), None) for p in _URDF}
    if description is None:
        if not options['urdf.file']:
            raise ConfigError("parameter 'urdf.file' = '': is required with model urdf (a URDF "
                              "path, or one relative to the package's share directory, such as "
                              'urdf/puma560.urdf)')
        description = find_package_file(options['urdf.file'], 'urdf.file')
    try:
        return make_model('urdf', urdf=description, joints=options['urdf.joints'],
                          locked_positions=options['urdf.locked_positions'],
                          gravity=options['urdf.gravity'], armature=options['urdf.armature'],
                          parameters=options['urdf.parameters'])
    except ValueError as error:  # UrdfError names the option it rejects
        option = 'urdf.' + getattr(error, 'option', 'file')
        value = options[option]
        value = value.tolist() if isinstance(value, np.ndarray) else value
        raise ConfigError(f'parameter {option!r} = {value!r}: {error}') from None


def share_directories():
    """Where the package's data (config/, urdf/) may be: the checkout, then the installed share."""
    candidates = [Path(__file__).resolve().parents[1]]
    candidates += [Path(p) / 'share' / 'arm_ftc' for p in (sys.prefix, sys.base_prefix)]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('arm_ftc')))
    except Exception:  # not installed through ament, or ament_index not importable
        pass
    return candidates


def find_package_file(name, parameter):
    """`name` as a path (absolute, or from the working directory), else in a share directory."""
    path = Path(name).expanduser()
    if path.is_file():
        return str(path)
    if not path.is_absolute():
        for directory in share_directories():
            if (directory / path).is_file():
                return str(directory / path)
    raise ConfigError(f'parameter {parameter!r} = {name!r}: no such file, neither from the '
                      f"working directory nor in the package's share directory")


def _coerce(parameter, value, model):
    name = parameter.name

    def fail(rule):
        raise ConfigError(f'parameter {name!r} = {value!r}: {rule}')

    if value is None:
        fail(f'is required ({parameter.description})')
    if parameter.kind == 'string':
        if not isinstance(value, str):
            fail('must be a string')
        _check_choice(parameter, value)
        return value
    if parameter.kind == 'bool':
        if not isinstance(value, bool):
            fail('must be true or false')
        return value
    if parameter.kind == 'strings':
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') or \
                not all(isinstance(v, str) for v in value):
            fail('must be a list of strings')
        return list(value)
    if parameter.kind == 'per_parameter' and isinstance(value, (int, float)) and \
            not isinstance(value, bool):
        if not math.isfinite(value):
            fail('must be finite')
        return float(value) * model.theta
    if parameter.kind == 'integer':
        if isinstance(value, bool) or not isinstance(value, int):
            fail('must be an integer')
        _check_sign(parameter, np.array([value]), fail)
        if parameter.rule == 'positive_odd' and value % 2 == 0:
            fail('must be an odd positive integer')
        return int(value)
    if parameter.kind == 'double':
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail('must be a number')
        if not math.isfinite(value):
            fail('must be finite')
        _check_sign(parameter, np.array([value]), fail)
        return float(value)
    # Arrays from YAML arrive as lists, from rclpy as lists or array.array.
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        fail('must be a list of numbers')
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        fail('must be a list of numbers')
    array = np.array(value, dtype=float)
    if not np.all(np.isfinite(array)):
        fail('must be finite')
    if parameter.kind == 'doubles':
        _check_sign(parameter, array, fail)
        return array
    if parameter.kind == 'vector3':
        if len(array) != 3:
            fail('must have 3 entries (x, y, z)')
        return array
    n, p = model.n, model.p
    if parameter.kind in ('per_joint', 'optional_per_joint'):
        if len(array) == 0 and not parameter.required:
            return np.zeros(n) if parameter.kind == 'per_joint' else np.zeros(0)
        if len(array) != n:
            fail(f'must have one entry per joint ({n} for model {type(model).__name__})')
        _check_sign(parameter, array, fail)
        return array
    if parameter.kind == 'per_parameter':
        if len(array) != p:
            fail(f'must be one number (a factor of theta) or have one entry per model '
                 f"parameter ({p}: {', '.join(model.parameter_names)})")
        return array
    if parameter.kind == 'gain_matrix':
        if len(array) == p:
            matrix = np.diag(array)
        elif len(array) == p * p:
            matrix = array.reshape(p, p)
        else:
            fail(f'must have {p} (diagonal) or {p * p} (full) entries '
                 f"for the model's {p} parameters")
        if not np.allclose(matrix, matrix.T, rtol=0, atol=1e-12 * max(1.0, np.abs(matrix).max())):
            fail('must be symmetric')
        if np.linalg.eigvalsh(matrix).min() <= 0:
            fail('must be positive definite')
        return matrix
    raise AssertionError(f'unknown parameter kind {parameter.kind}')  # a schema bug, not input


def _check_choice(parameter, value):
    choices = parameter.rule.split('|')
    if '|' in parameter.rule and value not in choices:
        raise ConfigError(
            f"parameter {parameter.name!r} = {value!r}: must be one of {', '.join(choices)}")


def _check_sign(parameter, array, fail):
    rule = parameter.rule
    if rule in ('positive', 'positive_odd') and np.any(array <= 0):
        fail('must be > 0')
    if rule == 'nonnegative' and np.any(array < 0):
        fail('must be >= 0')
    if rule == 'negative' and np.any(array >= 0):
        fail('must be < 0')


def _check_timing(values):
    period, duration = values['control_period'], values['duration']
    # The graph carries time as integer nanoseconds, t_k = k * round(h / 1 ns).
    if round(period * 1e9) < 1 or abs(period * 1e9 - round(period * 1e9)) > 1e-6 * period * 1e9:
        raise ConfigError(f"parameter 'control_period' = {period!r}: must be a whole number of "
                          'nanoseconds, at least 1 ns')
    if duration < period:
        raise ConfigError(f"parameter 'duration' = {duration!r}: must be at least one control "
                          f'period ({period!r} s)')


def _check_plant(values):
    lower, upper = values['plant.position_limit_lower'], values['plant.position_limit_upper']
    q0, bound = values['plant.initial_position'], values['plant.state_bound']
    if len(lower) and len(upper) and np.any(lower >= upper):
        raise ConfigError(f"parameters 'plant.position_limit_lower' = {lower.tolist()} and "
                          f"'plant.position_limit_upper' = {upper.tolist()}: lower must be < "
                          'upper on every joint')
    for name, limit, sign in (('plant.position_limit_lower', lower, 1.0),
                              ('plant.position_limit_upper', upper, -1.0)):
        if len(limit) and np.any(sign * (q0 - limit) < 0):
            raise ConfigError(f"parameter {name!r} = {limit.tolist()}: 'plant.initial_position' = "
                              f'{q0.tolist()} lies beyond it')
    for name in ('plant.initial_position', 'plant.initial_velocity'):
        if np.any(np.abs(values[name]) > bound):
            raise ConfigError(f'parameter {name!r} = {values[name].tolist()}: beyond '
                              f"'plant.state_bound' = {bound!r}")


def _check_controller(values, model, warnings):
    g1, g2 = values['controller.gamma_numerator'], values['controller.gamma_denominator']
    if not Fraction(1, 2) < Fraction(g1, g2) < 1:
        raise ConfigError("parameters 'controller.gamma_numerator'/'controller.gamma_denominator'"
                          f' = {g1}/{g2}: gamma must lie strictly between 1/2 and 1')
    gamma = g1 / g2
    k1, k2 = values['controller.k1'], values['controller.k2']
    kappa1, phi1 = values['controller.kappa1'], values['controller.phi1']
    # Remark 3 (42) is sufficient, not necessary; the paper's own baselines break it on purpose.
    for broken, text in ((k1 <= 1, f'k1 = {k1} <= 1'), (k2 <= 0.5, f'k2 = {k2} <= 1/2'),
                         (kappa1 <= 0.5, f'kappa1 = {kappa1} <= 1/2'),
                         (phi1 <= kappa1 / (1 + gamma), f'phi1 = {phi1} <= kappa1/(1+gamma) = '
                          f'{kappa1 / (1 + gamma):.4g}')):
        if broken:
            warnings.append(
                f'Remark 3 condition not met: {text}; finite-time convergence is not guaranteed')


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


def describe_markdown():
    """Return the README's parameter reference, generated from SCHEMA so that it cannot drift."""
    lines = ['| parameter | node | default | description |', '| --- | --- | --- | --- |']
    for p in SCHEMA.values():
        default = 'required' if p.required else f'`{p.default!r}`' if p.default == '' else \
            f'`{p.default}`'
        node = 'all' if p.section == 'run' else ', '.join((p.section,) + p.readers)
        lines.append(f'| `{p.name}` | {node} | {default} | {p.description} |')
    return '\n'.join(lines)
