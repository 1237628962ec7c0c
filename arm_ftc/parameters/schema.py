"""
The schema: every run parameter, declared once, with its default, rule and the nodes that read it.

This is the one table of parameters; the other modules of the package read, merge and check
values against it, and the README's reference is generated from it (`describe_markdown`).
"""
from dataclasses import dataclass
import re
import sys

from arm_ftc.core.models import MODEL_NAMES, MODELS
from arm_ftc.parameters import defaults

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
    """
    A bad parameter or parameter file; str() is the one line a user sees.

    A value too long for one line (a list of 150,000 numbers, a long string) is cut to its start
    and its size: the line names the value, it does not echo it.
    """

    def __init__(self, message='', *args):
        super().__init__(cut_values(str(message)), *args)


_LONG_LIST = re.compile(r'\[([^\[\]]{120,})\]')
_LONG_STRING = re.compile(r"'([^'\n]{200,})'")  # longer than a path


def cut_values(text):
    """Return `text` with each list over 120 characters, quoted string over 200, cut short."""
    def cut_list(match):
        items = match.group(1).split(', ')
        return '[' + ', '.join(items[:6]) + f', ... ({len(items)} entries)]'

    def cut_string(match):
        return f"'{match.group(1)[:60]}...' ({len(match.group(1))} characters)"
    return _LONG_STRING.sub(cut_string, _LONG_LIST.sub(cut_list, text))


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
    maximum: object = None  # the largest value an integer may take (a vector3: |entry|)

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
        # rclpy applies a floating-point range to a double only: a gain's list is checked here
        if self.kind in ('double', 'gain') and self.rule in ('positive', 'nonnegative'):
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
              'or urdf (any serial arm from a URDF or MJCF file, through Pinocchio: the urdf.* '
              'parameters; the default when urdf.file is set).',
              'string', '|'.join(MODEL_NAMES)),
    Parameter('control_period', 0.001, 'Control period h in s; every node steps at this period.',
              'double', 'positive'),
    Parameter('duration', 20.0, 'Simulated time of a run in s.', 'double', 'positive'),
    Parameter('lockstep', True, "True: the plant waits for each step's torque (deterministic). "
              'False: the plant runs on a wall-clock timer and holds the latest torque.', 'bool'),
    Parameter('real_time_factor', 1.0, 'With lockstep false: simulated seconds per wall second.',
              'double', 'positive'),
    Parameter('peer_timeout', 5.0, "Wall seconds (steady clock) a node waits for a peer's "
              'message once the run has started before it reports the missing topic and stops, '
              "free-running too (plus a step's wall period there).", 'double', 'positive'),
    Parameter('startup_timeout', 0.0, 'Wall seconds the nodes wait for their peers before the '
              'first step; 0: no deadline, as ROS nodes wait for their peers (each says every '
              'few seconds what it waits for). With a deadline the plant then names the missing '
              'topics and stops, and the other nodes wait peer_timeout longer for their first '
              'message, so that the plant reports first. `arm-ftc sim` sets it to peer_timeout '
              "and the launch file to 30 s, as they start every node; it is not in a bag's "
              'parameter record, which is the same however the graph was started.', 'double',
              'nonnegative'),
    Parameter('wait_for_recorder', False, 'The plant starts only once a recorder subscribes to '
              'every topic (the runner and the launch file set it when they record).', 'bool'),
]

# Read with model: urdf only (see arm_ftc.core.models.urdf); every node builds the model.
_URDF = [
    # An MJCF is taken here rather than by a parameter of its own: like a xacro file, it is
    # turned into the URDF the run uses (robot_description), and every urdf.* option applies to
    # it as to a URDF (docs/mujoco.md, "Arms given as MJCF").
    Parameter('urdf.file', '', 'With model urdf: the URDF, xacro (.xacro, .urdf.xacro) or MJCF '
              '(root element mujoco; the plant then defaults to engine mujoco on it) file: '
              'package://PKG/PATH or file:///PATH as ROS resolves them, an absolute path, or a '
              "relative one: from the parameter file's folder, else in the package's share "
              'directory (urdf/puma560.urdf), else from the working directory. A node other '
              'than the plant given none takes the URDF from robot_description.', 'string'),
    Parameter('urdf.xacro_args', [], "With a xacro urdf.file: its arguments, 'name:=value' each "
              '(the command line: --xacro-arg name:=value).', 'strings'),
    Parameter('urdf.joints', [], "The joints to control, in the URDF's order; the other movable "
              'joints are locked. Empty means every movable joint.', 'strings'),
    Parameter('urdf.locked_positions', [], "Position of each locked joint, in the URDF's order, "
              'rad (or m); empty means 0.', 'doubles'),
    # At most 1e4 m/s^2 in each direction (1000 g): beyond, the model's terms overflow and the
    # failure would be blamed on the dynamics it breaks (urdf.parameters, adaptation_gain).
    Parameter('urdf.gravity', [0.0, 0.0, -9.81], "Gravity in the URDF's base frame, m/s^2 (an "
              "MJCF's option gravity when not given).", 'vector3', maximum=1e4),
    Parameter('urdf.armature', [], 'Reflected motor inertia G^2 Jm per controlled joint, '
              "kg m^2 (kg), added to M's diagonal (a URDF has no field for it); one number for "
              f'every joint; empty means {defaults.ARMATURE:g} per joint, a small geared drive '
              "(docs/urdf.md), or an MJCF's joint armature.", 'doubles', 'nonnegative'),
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
    Parameter('plant.substeps', 1, 'Integrator steps per control period (RK4; with engine '
              "mujoco, MuJoCo's timestep is control_period / substeps).", 'integer', 'positive',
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

# The plant's engine (core.plant, core.mujoco_plant); the controller's model stays `model`'s.
_ENGINE = [
    Parameter('plant.engine', 'model', "model: the arm model's dynamics under RK4; mujoco: the "
              "MuJoCo physics engine, built from the run's URDF (a closed form: its shipped URDF) "
              'or MJCF, or from plant.mujoco.mjcf (docs/mujoco.md); an MJCF urdf.file makes '
              'mujoco the default.', 'string', 'model|mujoco', 'plant'),
    Parameter('plant.mujoco.mjcf', '', 'With engine mujoco: an MJCF file the plant steps instead '
              "of the run's URDF, a path or relative to the package's share directory; its "
              "joints must be the model's.", 'string', '', 'plant'),
    Parameter('plant.mujoco.integrator', 'RK4', "With engine mujoco: MuJoCo's integrator (RK4 "
              'integrates as the model engine does).', 'string',
              'RK4|implicitfast|implicit|Euler', 'plant'),
    Parameter('plant.mujoco.damping', [], 'With engine mujoco: viscous joint damping, N m s/rad '
              "per joint; empty means the model file's (a URDF's <dynamics damping>, else 0).",
              'optional_per_joint', 'nonnegative', 'plant'),
    Parameter('plant.mujoco.frictionloss', [], 'With engine mujoco: dry joint friction, N m per '
              "joint; empty means the model file's (a URDF's <dynamics friction>, else 0).",
              'optional_per_joint', 'nonnegative', 'plant'),
    Parameter('plant.mujoco.armature', [], 'With engine mujoco: reflected motor inertia, kg m^2 '
              "per joint; empty means the model's (urdf.armature, a closed form's G^2 Jm, or "
              "the MJCF's).", 'optional_per_joint', 'nonnegative', 'plant'),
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
          _RUN + _URDF + _PLANT + _ENGINE + _REFERENCE + _COMMAND_FILTER + _CONTROLLER + _RECORDER}
SECTIONS = ('run', 'plant', 'reference', 'command_filter', 'controller', 'recorder')
# The sections that describe the simulated run itself (what a bag must carry to be re-run).
RUN_SECTIONS = ('run', 'plant', 'reference', 'command_filter', 'controller')
# The urdf.* options: `make_run_model` reads them first, since they build the model.
URDF_OPTIONS = tuple(_URDF)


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


def describe_markdown():
    """
    Return the README's parameter reference, generated from SCHEMA so that it cannot drift.

    A parameter that a URDF arm derives when it is not set says so in its default column.
    """
    lines = ['| parameter | node | default | description |', '| --- | --- | --- | --- |']
    for p in SCHEMA.values():
        default = 'required' if p.required else f'`{p.default!r}`' if p.default == '' else \
            f'`{p.default}`'
        if p.name in defaults.DERIVED:
            default += ' (urdf: from the arm)'  # docs/urdf.md, parameters/defaults.py
        node = 'all' if p.section == 'run' else ', '.join((p.section,) + p.readers)
        lines.append(f'| `{p.name}` | {node} | {default} | {p.description} |')
    return '\n'.join(lines)
