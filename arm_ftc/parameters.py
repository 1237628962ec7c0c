"""
Every run parameter, declared once: name, default, description, rule, and who reads it.

The same ROS 2 parameter YAML files drive the nodes (through `--ros-args --params-file`) and the
ROS-free closed loop (through `load_config`), and both read them through `GraphParameters`: the
sections of a file (`/**`, a node's name, wildcards and namespaces), `-p` rules and remaps are
merged as rcl merges them, each node reads its own section and `/**`, and `resolve` checks the
values. So a file that one accepts the other accepts too. A parameter or file that breaks a rule
raises `ConfigError`, whose one-line message names the parameter or file, what is wrong and, where
it helps, what to write instead.
"""
from dataclasses import dataclass
import difflib
from fractions import Fraction
import json
import math
from pathlib import Path
import re
import sys

from arm_ftc import defaults
from arm_ftc.core.models import make_model, MODEL_NAMES, MODELS
import numpy as np
import yaml

# Parameters ROS itself may put into any node's file; they are not ours to reject.
ROS_OWNED_PREFIXES = ('use_sim_time', 'qos_overrides.', 'start_type_description_service')

# Sane bounds: a count of work per control period, the terms of gamma, the steps of a run, and
# what a parameter file may hold. Each keeps a typo (1000000000 for 10) from a run that never
# ends or a file that fills the memory.
MAX_SUBSTEPS = 1000
MAX_GAMMA_TERM = 999
MAX_STEPS = 10 ** 9
MAX_FILE_BYTES = 1 << 20
MAX_NESTING = 32
# The ROS-free loop keeps every signal of every step in memory (core.closed_loop.Trajectory).
MAX_LOOP_BYTES = 2 << 30


class ConfigError(ValueError):
    """A bad parameter or parameter file; str() is the one line a user sees."""


@dataclass(frozen=True)
class Parameter:
    """One parameter: its name, default (None: required), description, kind, rule and readers."""

    name: str
    default: object
    description: str
    kind: str  # "string", "double", "integer", "bool", "per_joint", "optional_per_joint",
    #            "per_parameter", "gain_matrix"; optional_per_joint: empty stays empty (= off);
    #            "strings", "doubles" (lists of any length), "vector3";
    #            "gain": one number for every joint, or one per joint
    # "positive", "nonnegative", "negative", "positive_odd", "nonempty" or "a|b|c" choices
    rule: str = ''
    section: str = 'run'
    readers: tuple = ()  # further sections whose node declares and reads it too
    maximum: object = None  # the largest value an integer may take

    @property
    def required(self):
        return self.default is None

    @property
    def choices(self):
        return tuple(self.rule.split('|')) if '|' in self.rule else ()

    @property
    def bounds(self):
        """
        Return the range ROS can describe, ('integer' or 'double', low, high, step), or None.

        Only scalars have one: ROS ranges apply to integer and double values, not to lists.
        Bounds are inclusive, as in ROS; a strict '> 0' on a double is said by `constraint`.
        """
        if self.kind == 'integer':
            low = 1 if self.rule in ('positive', 'positive_odd') else -(2 ** 63)
            high = self.maximum if self.maximum is not None else 2 ** 63 - 1
            return 'integer', low, high, 2 if self.rule == 'positive_odd' else 1
        if self.kind == 'double' and self.rule in ('positive', 'nonnegative'):
            return 'double', 0.0, sys.float_info.max, 0.0
        return None

    @property
    def constraint(self):
        """Return the rule as a reader would say it, for help texts and ROS descriptors."""
        rule = {'positive': '> 0', 'nonnegative': '>= 0', 'negative': '< 0',
                'positive_odd': 'odd, > 0', 'nonempty': 'not empty'}.get(self.rule, '')
        if self.choices:
            rule = 'one of ' + ', '.join(self.choices)
        if self.maximum is not None:
            rule += f', at most {self.maximum}'
        shape = {'per_joint': 'one value per joint',
                 'optional_per_joint': 'empty (off) or one value per joint',
                 'per_parameter': 'one value per model parameter, or one factor of the true one',
                 'gain_matrix': 'one number (times I), p diagonal or p*p entries, symmetric '
                 'positive definite', 'gain': 'one number, or one per joint',
                 'strings': 'a list of names', 'doubles': 'a list of numbers',
                 'vector3': 'three numbers'}.get(self.kind, '')
        if shape and rule:
            return f'{shape}, each {rule}'
        return shape or rule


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
              "kg m^2 (kg), added to M's diagonal (a URDF has no field for it); one number for "
              f'every joint; empty means {defaults.ARMATURE:g} per joint, a small geared drive '
              '(docs/urdf.md).', 'doubles', 'nonnegative'),
    Parameter('urdf.limits', True, "true: the URDF's effort limits are the defaults of "
              'plant.effort_limit and controller.effort_limit, its position limits those of the '
              "plant's hard stops, and a reference beyond a joint's range is refused; false: "
              'none of them.', 'bool'),
    Parameter('urdf.parameters', 'base', 'theta: base (the identifiable base parameters, by QR '
              'with pivoting), full (10 per link and the armature), or ' +
              ', '.join(sorted(MODELS)) + " (the base parameters in that closed-form model's "
              'basis, for its gains and estimates; the URDF must be that arm).', 'string',
              '|'.join(('base', 'full') + tuple(sorted(MODELS)))),
]

_PLANT = [
    Parameter('plant.substeps', 1, 'RK4 steps per control period.', 'integer', 'positive',
              'plant', maximum=MAX_SUBSTEPS),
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

# The plant and the controller read the reference too: with model urdf, q(0) = xd(0) and the
# gains' inertias over the reference's range are derived from it (arm_ftc.defaults).
_REFERENCE_READERS = ('plant', 'controller')
_REFERENCE = [
    Parameter('reference.type', 'sinusoid', 'sinusoid: offset + amplitude sin(frequency t + '
              'phase); setpoint: the constant offset.', 'string', 'sinusoid|setpoint',
              'reference', _REFERENCE_READERS),
    Parameter('reference.amplitude', [], 'Per joint, rad; empty means 0.', 'per_joint', '',
              'reference', _REFERENCE_READERS),
    Parameter('reference.frequency', [], 'Per joint, rad/s; empty means 0.', 'per_joint', '',
              'reference', _REFERENCE_READERS),
    Parameter('reference.phase', [], 'Per joint, rad; empty means 0.', 'per_joint', '',
              'reference', _REFERENCE_READERS),
    Parameter('reference.offset', [], 'Per joint, rad; empty means 0.', 'per_joint', '',
              'reference', _REFERENCE_READERS),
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
              'positive', 'command_filter', ('controller',), maximum=MAX_SUBSTEPS),
    Parameter('command_filter.x2c_dot_sample', 'new_input', "x2c' = l1 at t_k, where the held "
              'alpha1 jumps: new_input evaluates l1 with alpha1_k (as (15) reads), held_input '
              "with alpha1_k-1 (the filter's derivative at the end of the last period).",
              'string', 'new_input|held_input', 'command_filter', ('controller',)),
]

_CONTROLLER = [
    Parameter('controller.k1', None, 'Gain k1 of alpha1 and of the compensation (16), (19).',
              'gain', 'nonnegative', 'controller'),
    Parameter('controller.k2', None, 'Gain k2 of tau (16).', 'gain', 'nonnegative',
              'controller'),
    Parameter('controller.phi1', None, 'Finite-time gain phi1 of alpha1 (16); 0 in the baseline.',
              'gain', 'nonnegative', 'controller'),
    Parameter('controller.phi2', None, 'Finite-time gain phi2 of tau (16); 0 in the baseline.',
              'gain', 'nonnegative', 'controller'),
    Parameter('controller.kappa1', None, 'Finite-time gain kappa1 of the compensation (19); 0 in '
              'the baseline.', 'gain', 'nonnegative', 'controller'),
    Parameter('controller.gamma_numerator', 3, 'g1 of gamma = g1/g2, odd, 1/2 < gamma < 1.',
              'integer', 'positive_odd', 'controller', maximum=MAX_GAMMA_TERM),
    Parameter('controller.gamma_denominator', 5, 'g2 of gamma = g1/g2, odd.', 'integer',
              'positive_odd', 'controller', maximum=MAX_GAMMA_TERM),
    Parameter('controller.adaptation_gain', None, 'Gamma of (17): one number (that times I), p '
              'diagonal entries, or p*p entries row by row; symmetric positive definite.',
              'gain_matrix', '', 'controller'),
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
              'integer', 'positive', 'controller', maximum=MAX_SUBSTEPS),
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
              'layout: metadata.yaml and one .mcap file).', 'string', 'nonempty', 'recorder'),
    Parameter('recorder.overwrite', False, 'Replace an existing bag in recorder.output.', 'bool',
              '', 'recorder'),
]

SCHEMA = {p.name: p for p in
          _RUN + _URDF + _PLANT + _REFERENCE + _COMMAND_FILTER + _CONTROLLER + _RECORDER}
SECTIONS = ('run', 'plant', 'reference', 'command_filter', 'controller', 'recorder')
# The sections that describe the simulated run itself (what a bag must carry to be re-run).
RUN_SECTIONS = ('run', 'plant', 'reference', 'command_filter', 'controller')


# The nodes of the graph by name, each with the schema sections it reads (besides 'run').
NODES = {'plant': ('plant',), 'reference': ('reference',), 'command_filter': ('command_filter',),
         'controller': ('controller',), 'recorder': ('recorder',)}


def parameters_of(*sections):
    """
    Return the declarations a node reads.

    Those are the shared run parameters, the parameters of its own sections, and those of other
    sections that name one of its sections among their `readers`.
    """
    wanted = {'run', *sections}
    return [p for p in SCHEMA.values() if p.section in wanted or wanted.intersection(p.readers)]


# name -> the graph nodes that read it, in NODES order
_READERS = {name: [node for node, sections in NODES.items()
                   if any(p.name == name for p in parameters_of(*sections))] for name in SCHEMA}


def readers_of(name):
    """Return the graph nodes that read parameter `name`, in NODES order."""
    return _READERS.get(name, [])


class Config(dict):
    """Validated parameters by full name, plus the model they were checked against."""

    def __init__(self, values, model, warnings, derived=None):
        super().__init__(values)
        self.model = model
        self.warnings = warnings
        self.derived = derived or {}  # name -> defaults.Derived: a value from the arm

    @property
    def gamma(self):
        return Fraction(self['controller.gamma_numerator'], self['controller.gamma_denominator'])

    @property
    def period_ns(self):
        return round(self['control_period'] * 1e9)

    @property
    def steps(self):
        return int(round(self['duration'] / self['control_period']))


# -- reading YAML as rcl does ------------------------------------------------------------------

_PLAIN = 'tag:arm_ftc,2024:plain'  # an untagged, unquoted scalar: typed by rcl's rules
_STR = 'tag:yaml.org,2002:str'
_TRUE = {'Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'}
_FALSE = {'N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'}
_SPECIAL = {'.nan': math.nan, '.NaN': math.nan, '.NAN': math.nan, '.inf': math.inf,
            '.Inf': math.inf, '.INF': math.inf, '-.inf': -math.inf, '-.Inf': -math.inf,
            '-.INF': -math.inf}
_INTEGER = re.compile(r'[-+]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)')  # strtol, base 0
_DOUBLE = re.compile(r'[-+]?((\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|inf(inity)?|nan)', re.IGNORECASE)


def scalar_value(text):
    """
    Type an unquoted scalar as rcl's parameter parser does (bool, then integer, then double).

    Closer to YAML 1.2 than PyYAML's 1.1: `1e1` is 10.0, `1_000` and `~` are strings.
    """
    if text in _TRUE or text in _FALSE:
        return text in _TRUE
    if _INTEGER.fullmatch(text):
        value = int(text, 0) if not re.fullmatch(r'[-+]?0[0-7]+', text) else int(text, 8)
        if -2 ** 63 <= value < 2 ** 63:
            return value
        return float(value)  # strtol overflows, strtod reads it
    if text in _SPECIAL:
        return _SPECIAL[text]
    if _DOUBLE.fullmatch(text):
        value = float(text)
        if math.isinf(value) and 'inf' not in text.lower():
            return text  # strtod overflows: rcl keeps the string
        return value
    return text


class _Loader(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser,
              yaml.composer.Composer, yaml.constructor.BaseConstructor,
              yaml.resolver.BaseResolver):
    """
    PyYAML's pure-Python loader with the limits a parameter file needs.

    Anchors and aliases are refused where they appear, before anything is expanded (rcl does not
    read them either); nesting is bounded (composing is recursive); a key twice in one mapping is
    refused; scalars are typed as rcl types them (`scalar_value`). Errors are ConfigErrors.
    """

    def __init__(self, text, what):
        yaml.reader.Reader.__init__(self, text)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)
        yaml.composer.Composer.__init__(self)
        yaml.constructor.BaseConstructor.__init__(self)
        yaml.resolver.BaseResolver.__init__(self)
        self.what, self.depth = what, 0

    def fail(self, mark, problem, remedy=''):
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise ConfigError(f'{self.what} {problem}{where}' + (f': {remedy}' if remedy else ''))

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, 'anchor', None) is not None:
            self.fail(event.start_mark, 'uses a YAML anchor or alias (&name, *name)',
                      'ROS does not read them; write the values out')
        self.depth += 1
        if self.depth > MAX_NESTING:
            self.fail(event.start_mark, f'nests deeper than {MAX_NESTING} levels')
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

    def resolve(self, kind, value, implicit):
        if kind is yaml.ScalarNode:
            return _PLAIN if implicit[0] else _STR
        return super().resolve(kind, value, implicit)

    def construct_plain(self, node):
        return scalar_value(node.value)

    def construct_other(self, node):
        """Any other tag: rcl reads !!str as a string and ignores the rest."""
        if isinstance(node, yaml.ScalarNode):
            return node.value if node.tag == _STR or node.style else scalar_value(node.value)
        if isinstance(node, yaml.SequenceNode):
            return [self.construct_object(child, deep=True) for child in node.value]
        seen, mapping = {}, {}
        for key_node, value_node in node.value:
            key = self.construct_object(key_node, deep=True)
            if not isinstance(key, (str, int, float, bool)):
                self.fail(key_node.start_mark, 'has a key that is not a name')
            key = str(key)
            if key in seen:
                raise ConfigError(f'{self.what} gives {key!r} twice, at lines {seen[key] + 1} '
                                  f'and {key_node.start_mark.line + 1}: ROS would keep only the '
                                  'last; remove one')
            seen[key] = key_node.start_mark.line
            mapping[key] = self.construct_object(value_node, deep=True)
        return mapping


_Loader.add_constructor(_PLAIN, _Loader.construct_plain)
_Loader.add_constructor(None, _Loader.construct_other)


def parse_yaml(text, what):
    """Parse one YAML document with _Loader's limits; `what` begins every error message."""
    loader = None
    try:
        loader = _Loader(text, what)
        return loader.get_single_data()
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None) or getattr(error, 'context_mark', None)
        problem = getattr(error, 'problem', None) or ''
        if isinstance(error, yaml.reader.ReaderError):
            problem = f'a character YAML does not allow (#x{error.character:x})'
        raise ConfigError(f'{what} is not valid YAML'
                          + (f' at line {mark.line + 1}' if mark is not None else '')
                          + (f': {problem}' if problem else '')) from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml(path, what='parameter file'):
    """
    Read and parse the YAML file at `path`; every way a file can be unusable is one ConfigError.

    `what` names the file in the message ("parameter file 'x.yaml' is a directory").
    """
    what = f'{what} {str(path)!r}'
    try:
        with open(path, 'rb') as stream:
            data = stream.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(f'{what} does not exist') from None
    except IsADirectoryError:
        raise ConfigError(f'{what} is a directory, not a file') from None
    except PermissionError:
        raise ConfigError(f'{what} cannot be read: permission denied') from None
    except OSError as error:
        raise ConfigError(f'{what} cannot be read: {error.strerror or error}') from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f'{what} is larger than {MAX_FILE_BYTES >> 20} MiB: not a parameter '
                          'file')
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as error:
        raise ConfigError(f'{what} is not UTF-8 text (byte {data[error.start]:#04x} at offset '
                          f'{error.start})') from None
    return parse_yaml(text, what)


def file_sections(path):
    """
    Return the sections of a ROS 2 parameter file in file order: [(node key, {name: value})].

    Node keys are as rcl reads them: a node name, `/**` or another wildcard, or a namespace path,
    nested (`arm1: {plant: {ros__parameters: ...}}` is `arm1/plant`) or written out.
    """
    document = read_yaml(path)
    if not isinstance(document, dict):
        raise ConfigError(
            f"parameter file {str(path)!r} must map node names (or '/**') to 'ros__parameters'")
    sections = []

    def walk(key, body):
        if not isinstance(body, dict) or not body:
            raise ConfigError(f'parameter file {str(path)!r}: section {key!r} has no '
                              "'ros__parameters'")
        if 'ros__parameters' not in body:
            for child, child_body in body.items():
                walk(f'{key}/{child}', child_body)
            return
        if len(body) > 1:
            other = next(k for k in body if k != 'ros__parameters')
            raise ConfigError(f'parameter file {str(path)!r}: section {key!r} has {other!r} '
                              "beside 'ros__parameters'")
        values = {}
        for name, value in flatten(body['ros__parameters'] or {}):
            if name in values:
                raise ConfigError(f'parameter file {str(path)!r}: section {key!r} gives '
                                  f'{name!r} twice')
            if isinstance(value, list) and len({type(v) for v in value}) > 1:
                raise ConfigError(f'parameter {name!r} = {value}: ROS 2 needs every element of a '
                                  f'list to have one type (write 1.0, not 1, among floats)')
            values[name] = value
        sections.append((key, values))

    for key, body in document.items():
        walk(str(key), body)
    return sections


def flatten(mapping, prefix=''):
    """Yield (dotted full name, value) of every leaf of a nested mapping."""
    if not isinstance(mapping, dict):
        raise ConfigError(f"'ros__parameters' of {prefix or 'a section'} must map names to "
                          'values')
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            yield from flatten(value, name + '.')
        else:
            yield name, value


# -- what each node reads, as rcl merges files and -p rules ------------------------------------

_FLAGS_WITH_ARGUMENT = ('-e', '--enclave', '--log-level', '--log-config-file',
                        '--log-file-name')


def ros_arguments(argv):
    """Return the ROS arguments of a command line: what is inside `--ros-args ... [--]`."""
    return split_ros_arguments(argv)[1]


def split_ros_arguments(argv):
    """Return (the arguments of the program, its ROS arguments) of a command line."""
    program, ros, inside = [], [], False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        else:
            (ros if inside else program).append(arg)
    return program, ros


# rcl keeps one value per parameter and node key in a variant that a later value of another type
# does not clear; rclpy reads the first field set, in this order. So a later value is kept only
# if its type comes first here (an integer replaces a double; a string does not).
_RCL_TYPES = ('bool', 'integer', 'double', 'string', 'bool array', 'integer array',
              'double array', 'string array')


def _rcl_type(value):
    """Return the index in _RCL_TYPES of how rcl stores `value`, or None for an empty list."""
    scalar = {bool: 0, int: 1, float: 2, str: 3}
    if isinstance(value, list):
        return 4 + scalar[type(value[0])] if value and type(value[0]) in scalar else None
    return scalar.get(type(value))


def _key_pattern(key):
    """Compile rcl's node key (wildcards `/**` and `/*`) into a regular expression."""
    key = key if key.startswith('/') else '/' + key
    parts = re.split(r'(/\*\*|/\*)', key)
    pattern = ''.join({'/**': r'(/\w+)*', '/*': r'/\w+'}.get(p, re.escape(p)) for p in parts)
    return re.compile(pattern)


def same_value(a, b):
    """Return whether two parameter values are the same (1 and 1.0 are; lists element-wise)."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        a, b = list(a or []), list(b or [])
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


OVERRIDDEN = 'the command line'  # the origin of GraphParameters' overrides


class GraphParameters:
    """
    The parameters each node of the graph reads, from ROS arguments and explicit overrides.

    `arguments` are ROS arguments (`--params-file F`, `-p [node:]name:=value`, `-r` remaps of
    `__ns` and `__node`), merged in rcl's way: every section and rule goes into an entry per node
    key, kept in the order keys first appear, a later value replacing an earlier one; a node
    reads, in that order, every entry whose key matches its fully qualified name. `overrides`
    ({name: value}) then apply to every node, as a Node's `parameter_overrides` do.

    Construction checks what would otherwise go wrong quietly and raises ConfigError: a section
    for no node of the graph, an unknown parameter, a parameter set only for nodes that do not
    read it, a `-p` rule that a node's own section overrides, and nodes that would disagree on
    a parameter they share.
    """

    def __init__(self, arguments=(), overrides=None):
        self.entries = {}  # node key -> {name: (value, origin)}
        self.rules = []    # (key, name, value, origin, value text) of each -p rule
        self.files = []    # the --params-file paths, in order
        self.kept = {}     # (key, name) -> (value rcl keeps, its origin, the origin it ignores)
        namespace, renamed = {}, {}
        arguments = list(arguments)
        i = 0
        while i < len(arguments):
            flag = arguments[i]
            given = arguments[i + 1] if i + 1 < len(arguments) else None
            if flag == '--params-file' and given is not None:
                self.files.append(given)
                for key, values in file_sections(given):
                    origin = f'section {key!r} of {given!r}'
                    self._enter(key, {n: (v, origin) for n, v in values.items()})
            elif flag in ('-p', '--param') and given is not None:
                key, name, value = self._parse_rule(given)
                origin = f'-p {given}'
                self._enter(key, {name: (value, origin)})
                self.rules.append((key, name, value, origin, given.partition(':=')[2]))
            elif flag in ('-r', '--remap') and given is not None:
                target, _, to = given.partition(':=')
                node, _, source = target.rpartition(':')
                if source == '__ns':
                    if not re.fullmatch(r'/?(\w+/?)*', to):
                        raise ConfigError(f'{flag} {given}: a namespace is /NAME[/NAME ...], of '
                                          'letters, digits and _')
                    namespace[node or '*'] = '/' + to.strip('/')
                elif source in ('__node', '__name'):
                    if not re.fullmatch(r'\w+', to):
                        raise ConfigError(f'{flag} {given}: a node name is letters, digits and _')
                    renamed[node or '*'] = to
            elif flag not in _FLAGS_WITH_ARGUMENT:
                i -= 1  # a flag without an argument (rcl checks it)
            i += 2
        self.overrides = dict(overrides or {})
        self.fqn = {}
        for node in NODES:
            name = renamed.get(node, renamed.get('*', node))
            ns = namespace.get(node, namespace.get('*', '/'))
            self.fqn[node] = ns.rstrip('/') + '/' + name
        self.names = {self.fqn[node].rsplit('/', 1)[1]: node for node in NODES}
        self.views, self.origins = {}, {}
        for node in NODES:
            view, origin = {}, {}
            for key, values in self.entries.items():
                if _key_pattern(key).fullmatch(self.fqn[node]):
                    for name, (value, where) in values.items():
                        view[name], origin[name] = value, where
            for name, value in self.overrides.items():
                view[name], origin[name] = value, OVERRIDDEN
            self.views[node], self.origins[node] = view, origin
        self._check()

    @staticmethod
    def _parse_rule(rule):
        target, separator, text = rule.partition(':=')
        node, _, name = target.rpartition(':')
        if not separator or not name:
            raise ConfigError(f'-p {rule}: a parameter rule is NAME:=VALUE or NODE:NAME:=VALUE')
        value = parse_yaml(text, f'-p {rule}:') if text else ''
        return node or '/**', name, value

    def _enter(self, key, values):
        entry = self.entries.setdefault(key, {})
        for name, (value, where) in values.items():
            if name in entry:
                old, old_where = entry[name]
                kinds = _rcl_type(old), _rcl_type(value)
                if None not in kinds and kinds[0] < kinds[1] and not same_value(old, value):
                    self.kept[key, name] = (old, old_where, where)
                else:
                    self.kept.pop((key, name), None)
            entry[name] = (value, where)

    def _matched(self, key):
        pattern = _key_pattern(key)
        return [node for node in NODES if pattern.fullmatch(self.fqn[node])]

    def _check(self):
        for key, values in self.entries.items():
            leaf = key.rstrip('/').rsplit('/', 1)[-1]
            if leaf not in ('*', '**') and leaf not in self.names:
                where = next(iter(values.values()))[1] if values else f'section {key!r}'
                close = difflib.get_close_matches(leaf, self.names, n=1)
                hint = f'; did you mean {close[0]!r}?' if close else ''
                raise ConfigError(f'{where} is for no node of the graph '
                                  f"({', '.join(self.names)}){hint}")
            for name, (_, where) in values.items():
                check_known(name)
                if name.startswith(ROS_OWNED_PREFIXES):
                    continue
                matched = self._matched(key)
                readers = readers_of(name)
                if matched and not set(matched) & set(readers):
                    raise ConfigError(
                        f'{name} is set for node {matched[0]!r} ({where}) but the '
                        f"{' and the '.join(readers)} read{'s' if len(readers) == 1 else ''} "
                        f"it: move it to section {readers[0]!r} or '/**'")
        for name in self.overrides:
            check_known(name)
        for key, name, value, where, text in self.rules:
            for node in self._matched(key):
                seen = self.origins[node].get(name)
                if node not in readers_of(name) or seen == where \
                        or same_value(self.views[node][name], value):
                    continue
                if seen == OVERRIDDEN:
                    raise ConfigError(f'{where} conflicts with {seen}, which sets {name} = '
                                      f'{self.views[node][name]!r}: give one of them')
                raise ConfigError(f'{where} does not reach node {node!r}: {seen} overrides '
                                  f'it there; write -p {node}:{name}:={text} instead')
        for name in SCHEMA:
            readers = readers_of(name)
            seen = [(node, self.views[node][name]) for node in readers if name in self.views[node]]
            unset = [node for node in readers if name not in self.views[node]]
            if not seen:
                continue
            (first, value), origin = seen[0], self.origins[seen[0][0]][name]
            if unset and SCHEMA[name].required:
                raise ConfigError(f'{name} is set for node {first!r} ({origin}) but not for node '
                                  f'{unset[0]!r}, which reads it too: set it in '
                                  f"'/**' or in both nodes' sections")
            for node, other in seen[1:] + [(n, SCHEMA[name].default) for n in unset]:
                if not same_value(other, value):
                    where = self.origins[node].get(name, 'its default')
                    raise ConfigError(f'parameter {name!r} is {value!r} for node {first!r} '
                                      f'({origin}) but {other!r} for node {node!r} ({where}): '
                                      'the nodes must agree on it')

    def view(self, node):
        """Return {name: value} of what `node` reads (its sections, `/**`, the overrides)."""
        return dict(self.views[node])

    def given(self):
        """Return {name: value} of the graph: each parameter as the nodes that read it see it."""
        out = {}
        for node in NODES:
            for name, value in self.views[node].items():
                if name not in SCHEMA or node in readers_of(name):
                    out.setdefault(name, value)
        return out

    def config(self, node=None):
        """
        Return the resolved Config of `node`, or of the whole graph (node None).

        The whole graph's is checked node by node first, so that its errors are the nodes'.
        """
        if node is None:
            for each in NODES:
                self.config(each)
            return resolve(self.given(), model=self._model())
        view = self.views[node]
        for parameter in parameters_of(*NODES[node]):
            if parameter.required and parameter.name not in view:
                self._explain_missing(node, parameter.name)
        config = resolve(view, NODES[node], self._model())
        for (key, name), (old, old_where, where) in self.kept.items():
            if self.origins[node].get(name) == where and name in config:
                new = self.views[node][name]
                raise ConfigError(
                    f'{where} does not replace {name} = {old!r} of {old_where} for rcl, which '
                    f'keeps the earlier {_RCL_TYPES[_rcl_type(old)]} over a later '
                    f'{_RCL_TYPES[_rcl_type(new)]}: write both as {_RCL_TYPES[_rcl_type(new)]}s')
        return config

    def _model(self):
        """Build the arm model once: every node reads the run parameters that name it alike."""
        if not hasattr(self, '_built_model'):
            self._built_model = make_run_model(self.given())
        return self._built_model

    def _explain_missing(self, node, name):
        for key, values in self.entries.items():
            if name in values:
                raise ConfigError(
                    f'{name} is required by node {node!r}, but only {values[name][1]} sets it, '
                    f'which does not match {self.fqn[node]}: set it in section {node!r} or '
                    "'/**'")


def load_config(path, overrides=None, sections=None):
    """
    Read and check the parameter file at `path` as the whole graph reads it; return its Config.

    `overrides` ({name: value}) replace what the file sets, for every node. With `sections`,
    only their parameters (and the shared ones) are returned. This is the one loader of the
    command line, the runner, the nodes and the ROS-free loop.
    """
    graph = GraphParameters(['--params-file', str(path)], overrides)
    config = graph.config()
    return config if sections is None else resolve(graph.given(), sections)


def load_parameter_file(path):
    """
    Read a ROS 2 parameter YAML file into {full name: value}, as the graph's nodes read it.

    Sections for `/**` and for node names are merged as each node would read them; a parameter
    that two nodes would read with different values is an error, since they would then disagree
    about the run. Only the checks of the file itself are made, not the parameters' rules.
    """
    return GraphParameters(['--params-file', str(path)]).given()


def resolve(given, sections=SECTIONS, model=None):
    """
    Check `given` ({full name: value}) against the schema; return a Config with defaults filled.

    Only the parameters of `sections` (and the shared run parameters) are checked and returned,
    so each node validates what it uses; names that belong to no section are always an error.
    `model`, the arm model `given` names when the caller has built it already, saves building it
    again (a URDF model takes a while).
    """
    for name in given:
        check_known(name)
    declared = parameters_of(*sections)
    model = make_run_model(given) if model is None else model
    derived = _derived_defaults(given, declared, model)
    values = {p.name: _coerce(p, given[p.name] if _is_set(given, p.name) else
                              derived[p.name].value if p.name in derived else p.default, model)
              for p in declared}
    _check_timing(values)
    warnings = []
    if 'reference.offset' in values:
        _check_reference(values, model, warnings)
    if 'plant' in sections:
        _check_plant(values)
    if 'controller' in sections:
        _check_controller(values, model, warnings, 'controller.k2' in derived)
    return Config(values, model, warnings, {name: d for name, d in derived.items()
                                            if name in values})


def _is_set(given, name):
    """Whether `given` sets `name`: an empty list, as rclpy declares one unset, is not."""
    value = given.get(name)
    return value is not None and not (isinstance(value, (list, tuple)) and len(value) == 0)


def _derived_defaults(given, declared, model):
    """
    Return {name: defaults.Derived} of what the arm gives the parameters `given` does not set.

    Only a URDF arm has them (arm_ftc.defaults); the closed-form models keep the schema's
    defaults, and their required parameters stay required. The derivation reads the parameters
    it depends on (the reference, control_period, urdf.limits) checked, so that each node of
    the graph, which reads them all, derives the same values.
    """
    if not defaults.has_limits(model) or \
            not any(p.name in defaults.DERIVED for p in declared):
        return {}
    explicit = {}
    for name in defaults.DERIVED + ('reference.type', 'control_period', 'urdf.limits'):
        if _is_set(given, name):
            explicit[name] = _coerce(SCHEMA[name], given[name], model)
    limits_on = explicit.get('urdf.limits', SCHEMA['urdf.limits'].default)
    period = explicit.get('control_period', SCHEMA['control_period'].default)
    explicit = {name: value for name, value in explicit.items() if name in defaults.DERIVED
                or name == 'reference.type'}
    return defaults.derive(model, explicit, period, limits_on)


def check_known(name):
    """Raise ConfigError for a name that is neither in the schema nor ROS's own."""
    if name not in SCHEMA and not name.startswith(ROS_OWNED_PREFIXES):
        close = difflib.get_close_matches(name, SCHEMA, n=1)
        hint = f'; did you mean {close[0]!r}?' if close else ''
        raise ConfigError(f'unknown parameter {name!r}{hint}')


def make_run_model(given, description=None):
    """
    Build the arm model that `given` ({full name: value}) names, its urdf.* options checked.

    With model urdf, `description` (the URDF text, as a bag holds it) stands in for urdf.file.
    """
    name = given.get('model', SCHEMA['model'].default)
    _check_choice(SCHEMA['model'], name)
    if name != 'urdf':
        return make_model(name)
    armature = given.get('urdf.armature')
    if isinstance(armature, (int, float)) and not isinstance(armature, bool):
        given = dict(given, **{'urdf.armature': [armature]})  # one number: every joint
    options = {p.name: _coerce(p, given.get(p.name, p.default), None) for p in _URDF}
    # Empty: the default armature of a geared drive on every joint; one number: on every joint.
    if len(options['urdf.armature']) == 0:
        options['urdf.armature'] = np.float64(defaults.ARMATURE)
    elif isinstance(armature, (int, float)):
        options['urdf.armature'] = options['urdf.armature'][0]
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
        if parameter.rule == 'nonempty' and not value.strip():
            fail('must not be empty')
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
    if parameter.name == 'urdf.armature' and isinstance(value, (int, float)) and \
            not isinstance(value, bool):
        if not math.isfinite(value) or value < 0:
            fail('must be a finite number >= 0 (one for every joint)')
        return float(value)
    if parameter.kind == 'gain_matrix' and isinstance(value, (int, float)) and \
            not isinstance(value, bool):
        if not math.isfinite(value) or value <= 0:
            fail('must be a finite number > 0 (Gamma = that times I)')
        return float(value) * np.eye(model.p)
    if parameter.kind == 'integer':
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer() and abs(value) < 2 ** 63:
                fail(f'must be an integer (write {int(value)})')
            fail('must be an integer')
        if not -2 ** 63 <= value < 2 ** 63:
            fail('must fit in 64 bits')
        _check_sign(parameter, np.array([value]), fail)
        if parameter.rule == 'positive_odd' and value % 2 == 0:
            fail('must be an odd positive integer')
        if parameter.maximum is not None and value > parameter.maximum:
            fail(f'must be at most {parameter.maximum}')
        return int(value)
    if parameter.kind == 'double' or parameter.kind == 'gain' and \
            (isinstance(value, (int, float)) and not isinstance(value, bool)):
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
    if parameter.kind == 'gain':
        if len(array) != n:
            fail(f'must be one number, or have one entry per joint ({n} for model '
                 f'{type(model).__name__})')
        _check_sign(parameter, array, fail)
        return array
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
    exact = duration / period
    if exact > MAX_STEPS:
        raise ConfigError(f"parameter 'duration' = {duration!r}: {exact:.3g} steps of "
                          f'{period!r} s; a run has at most {MAX_STEPS:.0e} steps '
                          f'(duration <= {MAX_STEPS * period:.6g} s)')
    if abs(exact - round(exact)) > 1e-6:
        low = math.floor(exact)
        raise ConfigError(f"parameter 'duration' = {duration!r}: must be a whole number of "
                          f'control periods ({period!r} s): {low * period:.12g} s ({low} steps) '
                          f'or {(low + 1) * period:.12g} s ({low + 1} steps)')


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


def _check_controller(values, model, warnings, derived_gains=False):
    g1, g2 = values['controller.gamma_numerator'], values['controller.gamma_denominator']
    if not Fraction(1, 2) < Fraction(g1, g2) < 1:
        raise ConfigError("parameters 'controller.gamma_numerator'/'controller.gamma_denominator'"
                          f' = {g1}/{g2}: gamma must lie strictly between 1/2 and 1')
    gamma = g1 / g2
    k1, k2 = values['controller.k1'], values['controller.k2']
    kappa1, phi1 = values['controller.kappa1'], values['controller.phi1']
    # Remark 3 (42) is sufficient, not necessary; the paper's own baselines break it on purpose.
    shown = {name: _shown(values[f'controller.{name}']) for name in ('k1', 'k2', 'kappa1', 'phi1')}
    bound = kappa1 / (1 + gamma)
    for broken, text in ((k1 <= 1, f"k1 = {shown['k1']} <= 1"),
                         (k2 <= 0.5, f"k2 = {shown['k2']} <= 1/2"),
                         (kappa1 <= 0.5, f"kappa1 = {shown['kappa1']} <= 1/2"),
                         (phi1 <= bound, f"phi1 = {shown['phi1']} <= kappa1/(1+gamma) = "
                          + (f'{bound:.4g}' if np.ndim(bound) == 0 else
                             str([float(f'{b:.4g}') for b in bound])))):
        if np.any(broken):
            warnings.append(
                f'Remark 3 condition not met: {text}; finite-time convergence is not guaranteed')
    if derived_gains:
        for name, inertia in defaults.light_joints(model, values, values['control_period']):
            warnings.append(
                f"joint {name}: M_jj >= {inertia:.3g} over the reference's range is too light "
                f'for the default gains at h = {values["control_period"]:g} s (their floor k2 = '
                f'{defaults.K2_MIN:g} breaks h (k2 + phi2) / M_jj < 2): raise urdf.armature '
                'for it, or give controller.k2 and controller.phi2')
    else:
        warnings.extend(defaults.stability_warnings(model, values, values['control_period']))


def _shown(value):
    return value.tolist() if isinstance(value, np.ndarray) else value


def _check_reference(values, model, warnings):
    """
    Refuse a reference beyond a joint's URDF range (urdf.limits true), one line naming both.

    A reference faster than a joint's URDF velocity limit is a warning: the arm may still
    follow it, the URDF's drive could not.
    """
    if not defaults.has_limits(model) or not values.get('urdf.limits'):
        return
    limits = defaults.joint_limits(model)
    low, high = defaults.reference_box(values, model.n)
    for j, name in enumerate(model.joint_names):
        unit = defaults.unit(limits, j)
        if limits.ranged(j) and (low[j] < limits.lower[j] or high[j] > limits.upper[j]):
            raise ConfigError(
                f'reference of joint {name!r} spans [{low[j]:.6g}, {high[j]:.6g}] {unit}, outside '
                f'its URDF range [{limits.lower[j]:.6g}, {limits.upper[j]:.6g}] {unit}: change '
                'reference.offset or reference.amplitude (or set urdf.limits: false)')
    if values['reference.type'] == 'sinusoid':
        speed = np.abs(values['reference.amplitude'] * values['reference.frequency'])
        for j, name in enumerate(model.joint_names):
            if np.isfinite(limits.velocity[j]) and speed[j] > limits.velocity[j]:
                warnings.append(
                    f'reference of joint {name!r} peaks at {speed[j]:.4g} '
                    f'{defaults.unit(limits, j)}/s, beyond its URDF velocity limit '
                    f'{limits.velocity[j]:.4g}: lower reference.frequency or reference.amplitude')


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
        if _is_set(given, name):
            value = given[name]
        elif name in config.derived:
            value, note = config.derived[name].value, config.derived[name].note
        elif name == 'urdf.armature' and config['model'] == 'urdf':
            value = defaults.ARMATURE
            note = (f'{defaults.ARMATURE:g} kg m^2 (kg) per joint: the reflected rotor inertia '
                    "G^2 Jm of a small geared drive, as the URDF has no field for it; your "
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
