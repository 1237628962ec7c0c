"""
Study files: parse one (`load_study`) and expand it into runs (`expand`).

See the package docstring (`arm_ftc.study`) for the format. Everything here is pure: no ROS, no
processes. A study file that is malformed raises `StudyError` (a `ConfigError`, so `arm-ftc`
prints it as one line and exits with status 2); a run whose parameters break the schema is not
an error of the study but a `RunSpec` with `.error` set, which becomes an `invalid` row.
"""
from dataclasses import dataclass, field
import difflib
import hashlib
import itertools
import json
import math
from pathlib import Path
import re

from arm_ftc.parameters import (
    ConfigError,
    flatten,
    load_parameter_file,
    make_run_model,
    read_yaml,
    resolve,
    SCHEMA,
    to_parameter_file,
    URDF_OPTIONS,
)
import numpy as np

MODEL_ERROR = 'model_error'
TOP_KEYS = ('name', 'description', 'base', 'controllers', 'set', 'vary', 'random', 'metrics',
            'timeout')
GRID_KINDS = ('values', 'linspace', 'geomspace')
RANDOM_KINDS = ('uniform', 'loguniform', 'normal', 'choice')
AXIS_KINDS = GRID_KINDS + RANDOM_KINDS + ('same_as',)
# The keys an axis of each kind takes beside its kind and `log`.
AXIS_OPTIONS = {'values': (), 'linspace': (), 'geomspace': (), 'uniform': ('size',),
                'loguniform': ('size',), 'normal': ('size',), 'choice': (),
                'same_as': ('scale', 'offset')}
# The most runs a study may have, and the longest vector a random axis may draw: a typo (a count
# of 1e9) is refused at once instead of being expanded.
MAX_RUNS = 100_000
MAX_SIZE = 1000
# Set by the runner / the study for every run; a study may not choose them.
RESERVED = ('recorder.output', 'recorder.overwrite', 'wait_for_recorder')
CONTROLLER_FROM_SECTIONS = ('controller', 'command_filter')


class StudyError(ConfigError):
    """A malformed study file; str() is the one line a user sees."""


@dataclass
class Axis:
    """One varied parameter: `kind` is grid, random or tied; grid axes carry their values."""

    name: str
    kind: str
    spec: dict
    values: list = field(default_factory=list)
    log: bool = False  # plot against a log axis

    def describe(self):
        """Describe the axis in a few words, for the report."""
        if self.kind == 'tied':
            scale, offset = self.spec.get('scale', 1.0), self.spec.get('offset', 0.0)
            target = self.spec['same_as']
            text = f'{_fmt(scale)} x {target}' if scale != 1 else target
            return text + (f' + {_fmt(offset)}' if offset else '')
        if self.kind == 'random':
            (kind, arguments), = ((k, v) for k, v in self.spec.items() if k in RANDOM_KINDS)
            size = f", size {self.spec['size']}" if 'size' in self.spec else ''
            return f'random {kind} {arguments}{size}'
        return f'{len(self.values)} values: ' + ', '.join(_fmt(v) for v in self.values)


@dataclass
class Study:
    path: Path
    name: str
    description: str
    base: Path
    controllers: dict          # name -> (from-file values, explicit overrides)
    fixed: dict                # `set:` -- the same for every run
    axes: list                 # [Axis], in declaration order
    samples: int = 0           # random draws (0: no random axis)
    seed: int = 0
    band: float = 0.1
    start: float = 5.0
    timeout: float = None      # wall seconds per run; None: none
    duration: float = None     # the --duration override, if any
    text: str = ''             # the study file as written

    @property
    def independent_axes(self):
        """Return the grid and random axes (those not tied to another)."""
        return [a for a in self.axes if a.kind != 'tied']

    @property
    def columns(self):
        """Return the names of the varied values, as table columns, in declaration order."""
        return [a.name for a in self.axes]


@dataclass
class RunSpec:
    """One run of a study: a controller at one point of the parameter space."""

    index: int
    controller: str
    point: dict                # varied name -> value as given (scalars stay scalars)
    given: dict                # every parameter of the run, before validation
    params_yaml: str = ''      # the resolved parameter file ("" when invalid)
    key: str = ''              # hash of what determines the row (parameters and metric options)
    error: str = ''            # the ConfigError of an invalid run
    warnings: list = field(default_factory=list)


def _fmt(value):
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, list):
        return '[' + ', '.join(_fmt(v) for v in value) + ']'
    return str(value)


def _suggest(name, known):
    close = difflib.get_close_matches(name, list(known), n=1)
    return f'; did you mean {close[0]!r}?' if close else ''


def find_file(name, study_dir, what):
    """Find a file a study names: relative to the study file's folder, else to the cwd."""
    path = Path(name).expanduser()
    candidates = [path] if path.is_absolute() else [study_dir / path, Path.cwd() / path]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    raise StudyError(
        f"{what} {name!r} not found (looked in {', '.join(str(c.parent) for c in candidates)})")


def _check_name(name, where):
    if name == MODEL_ERROR:
        return
    if name in RESERVED:
        raise StudyError(f'{where}: {name!r} is set by the study runner itself (see --keep-bags)')
    if name not in SCHEMA:
        raise StudyError(
            f'{where}: unknown parameter {name!r}{_suggest(name, list(SCHEMA) + [MODEL_ERROR])}')


def _flat_overrides(mapping, where):
    if mapping is None:
        return {}
    if not isinstance(mapping, dict):
        raise StudyError(f'{where} must map parameter names to values')
    values = dict(flatten(mapping))
    for name in values:
        _check_name(name, where)
    return values


def _flat_axes(mapping, prefix=''):
    """vary: dotted names or nested sections; a mapping with an axis keyword is an axis."""
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict) and not any(k in value for k in AXIS_KINDS):
            yield from _flat_axes(value, name + '.')
        else:
            yield name, value


def _number(value, where):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StudyError(f'{where}: {value!r} is not a number')
    return value


def _clean(value, digits=None):
    """
    Convert numpy scalars and arrays to plain Python.

    With `digits`, floats are rounded to that many significant digits: values the study computes
    (linspace, ties) then read as typed, 0.3 and not 0.30000000000000004. Values the user lists
    are kept to the bit.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_clean(v, digits) for v in value]
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(f'{float(value):.{digits}g}') if digits else float(value)
    return value


def _parse_axis(name, spec):
    where = f'vary: {name}'
    _check_name(name, 'vary')
    if not isinstance(spec, dict):
        raise StudyError(f"{where} must be a mapping with one of {', '.join(AXIS_KINDS)}")
    kinds = [k for k in spec if k in AXIS_KINDS]
    if len(kinds) != 1:
        raise StudyError(
            f"{where} must have exactly one of {', '.join(AXIS_KINDS)} (has {kinds or 'none'})")
    kind = kinds[0]
    allowed = {kind, 'log', *AXIS_OPTIONS[kind]}
    for key in spec:
        if key not in allowed:
            raise StudyError(
                f'{where}: unknown key {key!r} for a {kind} axis{_suggest(key, allowed)}')
    log = bool(spec.get('log', False))
    arguments = spec[kind]
    if kind == 'values':
        if not isinstance(arguments, list) or not arguments:
            raise StudyError(f'{where}: values must be a non-empty list')
        return Axis(name, 'grid', spec, [_clean(v) for v in arguments], log)
    if kind in ('linspace', 'geomspace'):
        if not isinstance(arguments, list) or len(arguments) != 3:
            raise StudyError(f'{where}: {kind} takes [start, stop, count]')
        start, stop, count = (_number(a, where) for a in arguments)
        if isinstance(count, float) or count < 1:
            raise StudyError(f'{where}: the count of {kind} must be a positive integer')
        if count > MAX_RUNS:
            raise StudyError(f'{where}: the count of {kind} is {count}; a study has at most '
                             f'{MAX_RUNS} runs')
        if kind == 'geomspace' and (start <= 0 or stop <= 0):
            raise StudyError(f'{where}: geomspace needs positive start and stop')
        values = (np.linspace if kind == 'linspace' else np.geomspace)(start, stop, count)
        return Axis(name, 'grid', spec, _clean(values, 12), log or kind == 'geomspace')
    if kind == 'same_as':
        if not isinstance(arguments, str):
            raise StudyError(f'{where}: same_as names another varied parameter')
        for option in ('scale', 'offset'):
            if option in spec:
                _number(spec[option], f'{where}: {option}')
        return Axis(name, 'tied', spec, [], log)
    # random
    if kind == 'choice':
        if not isinstance(arguments, list) or not arguments:
            raise StudyError(f'{where}: choice takes a non-empty list')
    elif not isinstance(arguments, list) or len(arguments) != 2:
        raise StudyError(
            f"{where}: {kind} takes [{'mean, sd' if kind == 'normal' else 'low, high'}]")
    else:
        a, b = (_number(x, where) for x in arguments)
        if kind in ('uniform', 'loguniform') and not a < b:
            raise StudyError(f'{where}: {kind} needs low < high')
        if kind == 'loguniform' and a <= 0:
            raise StudyError(f'{where}: loguniform needs low > 0')
        if kind == 'normal' and b < 0:
            raise StudyError(f'{where}: normal needs sd >= 0')
    if 'size' in spec and (isinstance(spec['size'], bool) or not isinstance(spec['size'], int)
                           or not 1 <= spec['size'] <= MAX_SIZE):
        raise StudyError(f'{where}: size must be an integer from 1 to {MAX_SIZE}')
    return Axis(name, 'random', spec, [], log or kind == 'loguniform')


NAME = re.compile(r'[A-Za-z0-9_][A-Za-z0-9_.-]*')


def study_name(given, path):
    """
    Return the study's name: `given` (its `name:`), else the file's name without .yaml.

    A name is one folder name of letters, digits, '_', '.' and '-' (not starting with '.'),
    never a path: the default output folder is output/studies/<name>, which a name must not
    leave. A file's name that is none is made one ('_' for the rest).
    """
    if given is None or given == '':
        return re.sub(r'[^A-Za-z0-9_.-]', '_', path.stem).lstrip('.') or 'study'
    text = str(given)
    if not NAME.fullmatch(text):
        raise StudyError(f'name: {text[:80]!r} is not a name (letters, digits, _ . -, not '
                         'starting with a dot; no /): it names the folder output/studies/NAME; '
                         'give --out DIR to write elsewhere')
    return text


def load_study(path, *, duration=None):
    """Parse and check a study file; return a Study. `duration` overrides every run's."""
    path = Path(path)
    try:
        document = read_yaml(path, 'study file')
    except StudyError:
        raise
    except ConfigError as error:
        raise StudyError(str(error)) from None
    text = path.read_text(encoding='utf-8')
    if not isinstance(document, dict):
        raise StudyError(
            f'study file {str(path)!r} must be a mapping (base, controllers, vary, ...)')
    for key in document:
        if key not in TOP_KEYS:
            raise StudyError(
                f'study file {str(path)!r}: unknown key {key!r}{_suggest(key, TOP_KEYS)}')
    folder = path.resolve().parent
    if 'base' not in document:
        raise StudyError(f"study file {str(path)!r}: 'base' (the parameter file the runs start "
                         'from) is required')
    base = find_file(str(document['base']), folder, 'base parameter file')
    load_parameter_file(base)  # a bad base file is a study error, reported now

    controllers = {}
    given_controllers = document.get('controllers') or {base.stem: {}}
    if not isinstance(given_controllers, dict):
        raise StudyError('controllers must map a name to overrides (or to a parameter file)')
    for name, body in given_controllers.items():
        name = str(name)
        if isinstance(body, str):
            body = {'from': body}
        body = dict(body or {})
        inherited = {}
        if 'from' in body:
            source = find_file(str(body.pop('from')), folder, f'controllers: {name}: file')
            inherited = {k: v for k, v in load_parameter_file(source).items()
                         if k in SCHEMA and SCHEMA[k].section in CONTROLLER_FROM_SECTIONS}
        controllers[name] = (inherited, _flat_overrides(body, f'controllers: {name}'))

    fixed = _flat_overrides(document.get('set'), 'set')
    vary = document.get('vary') or {}
    if not isinstance(vary, dict):
        raise StudyError(
            'vary must map parameter names to axes ({values: [...]}, {linspace: [...]}, ...)')
    axes = [_parse_axis(name, spec) for name, spec in _flat_axes(vary)]
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise StudyError('vary: a parameter is given twice')
    by_name = {a.name: a for a in axes}
    for axis in axes:  # ties must end at a grid or random axis, without cycles
        seen, current = [axis.name], axis
        while current.kind == 'tied':
            target = current.spec['same_as']
            if target not in by_name:
                raise StudyError(f'vary: {current.name}: same_as {target!r} is not a varied '
                                 f'parameter{_suggest(target, by_name)}')
            if target in seen:
                raise StudyError(f"vary: same_as cycle {' -> '.join(seen + [target])}")
            seen.append(target)
            current = by_name[target]

    for name, (_, overrides) in controllers.items():
        for other, where in ((fixed, 'set'), (by_name, 'vary')):
            clash = sorted(set(overrides) & set(other))
            if clash:
                raise StudyError(f"controllers: {name} and {where} both set {', '.join(clash)}")
    clash = sorted(set(fixed) & set(by_name))
    if clash:
        raise StudyError(f"set and vary both give {', '.join(clash)}")
    explicit = set(fixed) | set(by_name) | {k for _, o in controllers.values() for k in o}
    if MODEL_ERROR in explicit and 'controller.initial_estimate' in explicit:
        raise StudyError('model_error sets controller.initial_estimate = (1 + e) theta_true; '
                         'give one or the other, not both')
    if duration is not None:
        if 'duration' in by_name:
            raise StudyError("--duration: the study varies 'duration' itself")
        if not isinstance(duration, (int, float)) or not (math.isfinite(duration)
                                                          and duration > 0):
            raise StudyError(f'--duration = {duration!r}: must be > 0')

    random = document.get('random') or {}
    if not isinstance(random, dict) or set(random) - {'samples', 'seed'}:
        raise StudyError('random takes {samples: N, seed: S}')
    has_random = any(a.kind == 'random' for a in axes)
    samples = random.get('samples', 0)
    if has_random and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 1):
        raise StudyError(
            'random: samples (a positive integer) is required when a vary entry draws at random')
    if random and not has_random:
        raise StudyError(
            'random: no vary entry draws at random (uniform, loguniform, normal, choice)')
    grid = math.prod(len(a.values) for a in axes if a.kind == 'grid')
    total = grid * (samples if has_random else 1) * len(controllers)
    if total > MAX_RUNS:
        raise StudyError(f'the study has {total} runs ({grid} grid points'
                         + (f' x {samples} samples' if has_random else '')
                         + f' x {len(controllers)} controllers); at most {MAX_RUNS}')
    seed = random.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise StudyError('random: seed must be a non-negative integer')

    metrics = document.get('metrics') or {}
    if not isinstance(metrics, dict) or set(metrics) - {'band', 'start'}:
        raise StudyError('metrics takes {band: rad, start: s}')
    from arm_ftc.analysis.metrics import DEFAULT_BAND, DEFAULT_START
    band = float(_number(metrics.get('band', DEFAULT_BAND), 'metrics: band'))
    start = float(_number(metrics.get('start', DEFAULT_START), 'metrics: start'))
    if not (math.isfinite(band) and band > 0):
        raise StudyError(f'metrics: band {band!r}: must be a number > 0 (rad)')
    if not (math.isfinite(start) and start >= 0):
        raise StudyError(f'metrics: start {start!r}: must be a number >= 0 (s)')
    timeout = document.get('timeout')
    if timeout is not None and (_number(timeout, 'timeout') <= 0):
        raise StudyError('timeout must be > 0 (wall seconds per run)')
    return Study(path=path, name=study_name(document.get('name'), path),
                 description=str(document.get('description') or '').strip(), base=base,
                 controllers=controllers, fixed=fixed, axes=axes,
                 samples=samples if has_random else 0, seed=seed, band=band, start=start,
                 timeout=float(timeout) if timeout is not None else None,
                 duration=float(duration) if duration is not None else None, text=text)


def _draw(rng, axis, samples):
    """
    Draw `samples` values of a random axis from the generator `rng`, as one numpy array.

    A choice axis gives the indices of its choices. `_drawn` makes sample i's value of it.
    """
    spec = axis.spec
    size = spec.get('size')
    shape = (samples,) if size is None else (samples, size)
    if 'uniform' in spec:
        low, high = spec['uniform']
        return rng.uniform(low, high, shape)
    if 'loguniform' in spec:
        low, high = spec['loguniform']
        return np.exp(rng.uniform(math.log(low), math.log(high), shape))
    if 'normal' in spec:
        mean, sd = spec['normal']
        return rng.normal(mean, sd, shape)
    return rng.integers(0, len(spec['choice']), samples)


def _drawn(axis, draws, sample):
    """Return sample `sample` of a random axis's `draws` (`_draw`) as plain Python."""
    if 'choice' in axis.spec:
        return _clean(axis.spec['choice'][draws[sample]])
    value = draws[sample]
    return value.tolist() if isinstance(value, np.ndarray) else float(value)


def iter_points(study):
    """
    Yield the points of the parameter space in order, each a {varied name: value}.

    The order is the grid's product (in declaration order, the last axis fastest), times the
    random samples. Lazy: a point is made when it is asked for; only the random draws (one
    array per random axis, drawn at once so that the draws do not depend on how many points
    are asked for) are held.
    """
    grid = [a for a in study.axes if a.kind == 'grid']
    random = [a for a in study.axes if a.kind == 'random']
    rng = np.random.default_rng(study.seed)
    draws = [(a, _draw(rng, a, study.samples)) for a in random]
    samples = range(study.samples) if random else [None]
    by_name = {a.name: a for a in study.axes}
    for combination in itertools.product(*(a.values for a in grid)):
        for sample in samples:
            point = {a.name: v for a, v in zip(grid, combination)}
            point.update({a.name: _drawn(a, values, sample) for a, values in draws})
            for axis in study.axes:
                if axis.kind == 'tied':
                    point[axis.name] = _tied_value(axis, by_name, point)
            yield {a.name: point[a.name] for a in study.axes}


def points(study):
    """Return every point of the parameter space in order, as a list (see `iter_points`)."""
    return list(iter_points(study))


def run_count(study):
    """Return the number of runs of a study: points times controllers, none expanded."""
    grid = math.prod(len(a.values) for a in study.axes if a.kind == 'grid')
    return grid * (study.samples or 1) * len(study.controllers)


def _tied_value(axis, by_name, point):
    target = by_name[axis.spec['same_as']]
    value = point[target.name] if target.name in point else _tied_value(target, by_name, point)
    scale, offset = axis.spec.get('scale', 1.0), axis.spec.get('offset', 0.0)
    if scale == 1 and offset == 0:
        return value
    if isinstance(value, list):
        return [_clean(scale * _number(v, f'vary: {axis.name}') + offset, 12) for v in value]
    return _clean(scale * _number(value, f'vary: {axis.name}') + offset, 12)


def _broadcast(given, model):
    """
    Give scalars the shape of their parameters.

    A scalar given for a per-joint (per-parameter) parameter becomes one entry per joint (per
    model parameter); an integral float given for an integer parameter becomes an int.
    """
    out = dict(given)
    for name, value in given.items():
        parameter = SCHEMA.get(name)
        if parameter is None:
            continue
        scalar = isinstance(value, (int, float)) and not isinstance(value, bool)
        if parameter.kind in ('per_joint', 'optional_per_joint') and scalar:
            out[name] = [float(value)] * model.n
        elif parameter.kind in ('per_parameter', 'gain_matrix') and scalar:
            out[name] = [float(value)] * model.p
        elif parameter.kind == 'integer' and isinstance(value, float) and value.is_integer():
            out[name] = int(value)
    return out


def apply_model_error(given, error, model=None):
    """
    Return theta^(0) = (1 + e) theta_true, the initial estimate with a relative model error.

    The controller's initial estimate is off the plant's true parameters by the relative error
    e (a scalar, or one entry per model parameter). `model`: the arm `given` names, if built.
    """
    model = make_run_model(given) if model is None else model
    e = np.asarray(error, dtype=float)
    if e.ndim > 1 or (e.ndim == 1 and len(e) != model.p):
        raise ConfigError(f'model_error = {error!r}: give one number or one per model parameter '
                          f"({model.p}: {', '.join(model.parameter_names)})")
    if np.any(e <= -1):
        raise ConfigError(
            f'model_error = {error!r}: must be > -1 (theta^(0) = (1 + e) theta_true)')
    return ((1.0 + e) * model.theta).tolist()


class Models:
    """
    The arm models of a study's runs, each built once (`make_run_model`) and shared.

    Runs that name the same arm (model and urdf.* options, as given) get the same model
    object, so the arm is read once and the checks made on it (`parameters.defaults`) are
    reused across runs instead of made again for each.
    """

    NAMES = ('model',) + tuple(p.name for p in URDF_OPTIONS)

    def __init__(self):
        self.built = {}

    def of(self, given):
        """Return the model `given` names; raise ConfigError as make_run_model does."""
        key = json.dumps({name: _jsonable(given.get(name)) for name in self.NAMES},
                         sort_keys=True, default=str)
        if key not in self.built:
            self.built[key] = make_run_model(given)
        return self.built[key]


def run_key(params_yaml, band, start):
    """Return the hash of what determines a run's row: its parameters and the metric options."""
    text = json.dumps({'parameters': params_yaml, 'band': band, 'start': start}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def expand(study, only=None):
    """Return every run of the study (or those `only` names) as a list (see `iter_runs`)."""
    return list(iter_runs(study, only))


def iter_runs(study, only=None):
    """
    Yield every run of the study as a RunSpec, in run-index order; with `only`, those indices.

    The order is each point, each controller (controllers vary fastest). Invalid parameter sets
    come back with .error set, not raised. Lazy: a run's parameters are resolved and its file
    written when it is asked for, so a study holds the runs it has not released yet, not all of
    them. `only` (run indices) makes just those runs, a sample of a large study, without
    resolving the parameters of the others.
    """
    base = load_parameter_file(study.base)
    only = None if only is None else set(only)
    models = Models()
    index = -1
    for point in iter_points(study):
        for controller, (inherited, overrides) in study.controllers.items():
            index += 1
            if only is not None and index not in only:
                continue
            yield _run_spec(study, base, models, index, controller, inherited, overrides, point)


def _run_spec(study, base, models, index, controller, inherited, overrides, point):
    """Return run `index`: `controller` at `point`, resolved (or with its .error)."""
    given = dict(base)
    for layer in (inherited, overrides, study.fixed, point):
        given.update(layer)
    if study.duration is not None:
        given['duration'] = study.duration
    spec = RunSpec(index=index, controller=controller, point=dict(point), given={})
    try:
        error = given.pop(MODEL_ERROR, None)
        model = models.of(given)
        if error is not None:
            given['controller.initial_estimate'] = apply_model_error(given, error, model)
        given = _broadcast(given, model)
        spec.given = given
        config = resolve(given, model=models.of(given))
        spec.params_yaml = to_parameter_file(config)
        spec.warnings = list(config.warnings)
        spec.key = run_key(spec.params_yaml, study.band, study.start)
    except (ConfigError, ValueError) as problem:
        spec.given = spec.given or given
        spec.error = str(problem)
        given_text = json.dumps(_jsonable(spec.given), sort_keys=True)
        spec.key = run_key(given_text, study.band, study.start)
    return spec


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
