"""
Validation: check given values against the schema and return a Config with defaults filled.

Every value is checked for its kind and rule (`coerce`), then across parameters (timing, the
plant's limits, the controller's gamma and Remark 3); the arm model is built first, since the
per-joint and per-parameter lengths depend on it.
"""
import difflib
from fractions import Fraction
import math
from pathlib import Path
import sys

from arm_ftc.core.models import make_model
from arm_ftc.core.models.mjcf import is_mjcf, MjcfError, read_mjcf
from arm_ftc.core.models.urdf_text import expand_xacro, is_xacro
from arm_ftc.parameters import defaults
from arm_ftc.parameters.schema import (
    ConfigError,
    MAX_STEPS,
    parameters_of,
    ROS_OWNED_PREFIXES,
    SCHEMA,
    SECTIONS,
    URDF_OPTIONS,
)
import numpy as np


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


def resolve(given, sections=SECTIONS, model=None, context=None):
    """
    Check `given` ({full name: value}) against the schema; return a Config with defaults filled.

    Only the parameters of `sections` (and the shared run parameters) are checked and returned,
    so each node validates what it uses; names that belong to no section are always an error.
    `model`, the arm model `given` names when the caller has built it already, saves building it
    again (a URDF model takes a while). `context`, the whole graph's parameters when `given` is
    one node's, is what the defaults derived from a URDF arm depend on (the plant's q(0) on the
    reference, the controller's gains on the reference's range), so that every node derives
    what the whole graph does.
    """
    for name in given:
        check_known(name)
    given = with_implied_model(given)
    context = None if context is None else with_implied_model(context)
    declared = parameters_of(*sections)
    model = make_run_model(given) if model is None else model
    source = given if context is None else context
    derived = _derived_defaults(source, declared, model)

    def value_of(parameter, given):
        name = parameter.name
        return coerce(parameter, given[name] if is_set(given, name) else
                      derived[name].value if name in derived else parameter.default, model)

    values = {p.name: value_of(p, given) for p in declared}
    if values['model'] == 'urdf' and np.size(values['urdf.armature']) == 0:
        values['urdf.armature'] = defaults.ARMATURE  # as make_run_model built it: on record
    if getattr(model, 'mjcf', None) and values['model'] == 'urdf':  # an MJCF's own, on record
        if not is_set(given, 'urdf.armature'):
            values['urdf.armature'] = np.array(model.model.armature, dtype=float)
        if not is_set(given, 'urdf.gravity'):
            values['urdf.gravity'] = np.array(model.model.gravity.linear, dtype=float)
    _check_timing(values)
    warnings = []
    if 'reference.offset' in values:
        _check_reference(values, model, warnings)
    if 'plant' in sections:
        _check_plant(values)
        if values['plant.engine'] == 'mujoco':
            make_run_physics(values, model)  # a file MuJoCo cannot take fails here, not in a node
    if 'plant' in sections:  # what the URDF reader found odd but not wrong: said once, here
        warnings += list(getattr(model, 'warnings', ()))
    if 'controller' in sections:
        # the reference the run follows: the gains' check depends on its range
        reference = {name: values[name] if name in values else value_of(SCHEMA[name], source)
                     for name in SCHEMA if name.startswith('reference.')}
        _check_controller(dict(reference, **values), model, warnings, 'controller.k2' in derived)
    return Config(values, model, warnings, {name: d for name, d in derived.items()
                                            if name in values})


def with_implied_model(given):
    """Return `given` with model urdf when it sets urdf.file and no model: the file is the arm."""
    if 'model' not in given and is_set(given, 'urdf.file'):
        return dict(given, model='urdf')
    return given


def is_set(given, name):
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
        if is_set(given, name):
            explicit[name] = coerce(SCHEMA[name], given[name], model)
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
    A urdf.file that is an MJCF file (a <mujoco> root) is read by core.models.mjcf into the URDF
    of Pinocchio's reading of it (the run's robot_description); its joint armature and
    `<option gravity>` are the defaults of urdf.armature and urdf.gravity, and the model keeps
    the file's path as `mjcf`, which the MuJoCo plant steps (make_run_physics).
    """
    given = with_implied_model(given)
    name = given.get('model', SCHEMA['model'].default)
    _check_choice(SCHEMA['model'], name)
    if name != 'urdf':
        return make_model(name)
    armature = given.get('urdf.armature')
    if isinstance(armature, (int, float)) and not isinstance(armature, bool):
        given = dict(given, **{'urdf.armature': [armature]})  # one number: every joint
    options = {p.name: coerce(p, given.get(p.name, p.default), None) for p in URDF_OPTIONS}
    # Empty: the default armature of a geared drive on every joint; one number: on every joint.
    if len(options['urdf.armature']) == 0:
        options['urdf.armature'] = np.float64(defaults.ARMATURE)
    elif isinstance(armature, (int, float)):
        options['urdf.armature'] = options['urdf.armature'][0]
    mjcf = None
    if description is None:
        if not options['urdf.file']:
            raise ConfigError("parameter 'urdf.file' = '': is required with model urdf (a URDF "
                              "path, or one relative to the package's share directory, such as "
                              'urdf/puma560.urdf)')
        description = find_package_file(options['urdf.file'], 'urdf.file')
        if is_mjcf(description):
            mjcf = description
            description = _read_mjcf_arm(options, given, mjcf)
    try:
        if is_xacro(description) and not description.lstrip().startswith('<'):
            description = expand_xacro(description, options['urdf.xacro_args'])
        model = make_model('urdf', urdf=description, joints=options['urdf.joints'],
                           locked_positions=options['urdf.locked_positions'],
                           gravity=options['urdf.gravity'], armature=options['urdf.armature'],
                           parameters=options['urdf.parameters'])
        model.mjcf = mjcf
        return model
    except ValueError as error:  # UrdfError names the option it rejects
        option = 'urdf.' + getattr(error, 'option', 'file')
        value = options[option]
        value = value.tolist() if isinstance(value, np.ndarray) else value
        raise ConfigError(f'parameter {option!r} = {value!r}: {error}') from None


def _read_mjcf_arm(options, given, path):
    """
    Return the URDF of the MJCF arm at `path`, and set `options`' defaults from the file.

    urdf.armature not given: the MJCF's joint armature (of the controlled joints); urdf.gravity
    not given: its `<option gravity>`.
    """
    try:
        arm = read_mjcf(path)
    except MjcfError as error:
        raise ConfigError(f"parameter 'urdf.file' = {options['urdf.file']!r}: {error}") from None
    if not is_set(given, 'urdf.armature'):
        controlled = options['urdf.joints'] or arm.joints
        index = {name: j for j, name in enumerate(arm.joints)}
        options['urdf.armature'] = np.array([arm.armature[index[name]] for name in controlled
                                             if name in index])  # an unknown one: UrdfArm says
    if not is_set(given, 'urdf.gravity'):
        options['urdf.gravity'] = arm.gravity
    return arm.urdf


# The shipped URDF of each closed-form model, as the MuJoCo engine builds it: the controlled
# joints, the locked ones at 0, and the closed form's motor inertia G^2 Jm as armature.
CLOSED_FORM_URDFS = {
    'two_link': {'file': 'urdf/two_link.urdf', 'joints': ('joint1', 'joint2'), 'locked': {},
                 'armature': None},
    'puma560': {'file': 'urdf/puma560.urdf', 'joints': ('joint2', 'joint3'),
                'locked': {'joint1': 0.0, 'joint4': 0.0, 'joint5': 0.0, 'joint6': 0.0},
                'armature': (2.324814845, 0.576873331938)},
}


def make_run_physics(values, model):
    """
    Compile the MuJoCo model the plant steps with engine mujoco (core.mujoco_plant).

    plant.mujoco.mjcf when given; else the arm's own MJCF (urdf.file an MJCF: its locked joints,
    gravity and armature as the model's), the run's URDF (model urdf: its joints, locked joints,
    gravity and armature), or the closed form's shipped URDF (CLOSED_FORM_URDFS). A file MuJoCo
    cannot take is a ConfigError naming the parameter.
    """
    from arm_ftc.core import mujoco_plant  # MuJoCo loads only for a run that uses it
    option = 'plant.mujoco.mjcf'
    try:
        if values['plant.mujoco.mjcf']:
            path = find_package_file(values['plant.mujoco.mjcf'], option)
            physics = mujoco_plant.from_mjcf(path)
        elif getattr(model, 'mjcf', None):
            option = 'urdf.file'
            physics = mujoco_plant.from_mjcf(
                model.mjcf, model.joint_names, model.locked_joints, model.model.gravity.linear,
                np.array(model.model.armature))
        else:
            option = 'model'
            if hasattr(model, 'description'):
                description, joints, locked = (model.description, model.joint_names,
                                               model.locked_joints)
                gravity, armature = model.model.gravity.linear, np.array(model.model.armature)
            else:
                source = CLOSED_FORM_URDFS[values['model']]
                path = find_package_file(source['file'], 'model')
                description = Path(path).read_text(encoding='utf-8')
                joints, locked = source['joints'], source['locked']
                gravity, armature = (0.0, 0.0, -9.81), source['armature']
            physics = mujoco_plant.from_urdf(description, joints, locked, gravity, armature)
        mujoco_plant.check_joints(physics, model.joint_names)
    except mujoco_plant.MujocoError as error:
        value = values.get(option, '')
        raise ConfigError(f'parameter {option!r} = {value!r}: {error} (plant.engine mujoco)') \
            from None
    return physics


def share_directories():
    """Where the package's data (config/, urdf/) may be: the checkout, then the installed share."""
    candidates = [Path(__file__).resolve().parents[2]]
    candidates += [Path(p) / 'share' / 'arm_ftc' for p in (sys.prefix, sys.base_prefix)]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('arm_ftc')))
    except Exception:  # not installed through ament, or ament_index not importable
        pass
    return candidates


def find_package_file(name, parameter):
    """
    Return the path of the file `name` names, as ROS resolves it; ConfigError if there is none.

    package://PKG/PATH: PATH in PKG's share directory (the ament index; this package's own
    share directories for arm_ftc); file:///PATH and absolute paths: themselves. A relative
    path is looked up in the package's share directory first, then from the working directory,
    so that a same-named file in the working directory never shadows the shipped one (a
    parameter file's own relative paths are made absolute when the file is read, from its
    folder: GraphParameters).
    """
    text = str(name)
    if text.startswith('package://'):
        package, _, rest = text[len('package://'):].partition('/')
        folders = package_share_directories(package)
        if not folders:
            raise ConfigError(f'parameter {parameter!r} = {name!r}: package {package!r} is not '
                              'found (not in the ament index: source its workspace, or give a '
                              'path)')
        candidates = [folder / rest for folder in folders]
    elif text.startswith('file://'):
        candidates = [Path(text[len('file://'):])]
    else:
        path = Path(text).expanduser()
        candidates = [path] if path.is_absolute() else [
            directory / path for directory in share_directories()] + [path]
    for candidate in candidates:
        if candidate.is_dir():
            raise ConfigError(f'parameter {parameter!r} = {name!r}: {str(candidate)!r} is a '
                              'directory; name the URDF file in it')
        if candidate.is_file():
            return str(candidate)
    where = ('in that package' if text.startswith('package://') else 'there'
             if text.startswith('file://') or Path(text).expanduser().is_absolute() else
             "neither next to the parameter file, nor in the package's share directory, nor "
             'from the working directory')
    raise ConfigError(f'parameter {parameter!r} = {name!r}: no such file, {where}')


def package_share_directories(package):
    """Return the share directories of ROS package `package` that exist, best first."""
    if package == 'arm_ftc':
        return [d for d in share_directories() if d.is_dir()]
    try:
        from ament_index_python.packages import get_package_share_directory
        return [Path(get_package_share_directory(package))]
    except Exception:  # not in the index, or ament_index not importable
        return []


SCALAR_KINDS = ('string', 'bool', 'integer', 'double')  # checked without the model


def coerce(parameter, value, model):
    """Return `value` as `parameter` takes it, checked; ConfigError naming the rule it breaks."""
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
            (isinstance(value, (str, bytes)) or not hasattr(value, '__len__')):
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
        if parameter.maximum is not None and np.any(np.abs(array) > parameter.maximum):
            fail(f'each entry must be at most {parameter.maximum:g} in magnitude')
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
    # The graph carries time as integer nanoseconds, t_k = k * round(h / 1 ns), in 64 bits.
    if period * 1e9 >= 2 ** 63:  # the steps bound the duration (MAX_STEPS)
        raise ConfigError(f"parameter 'control_period' = {period!r}: must be below 2^63 ns "
                          f'({2 ** 63 / 1e9:.4g} s)')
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
