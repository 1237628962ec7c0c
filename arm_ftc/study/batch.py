"""
The batch engine: many runs of a study in one vectorised core loop, the runs as a batch axis.

`plan(specs, batch_size)` splits a study's pending runs into batches: runs whose structure
differs (model, number of steps, substeps, discretisation, which limits are set: everything but
the numbers in BATCHED) go to separate batches, and a batch holds at most `batch_size` runs, in
run-index order (`iter_plan`: the same batches, each as soon as it fills). The split depends
only on the study and the batch size, never on the number of workers, so the same batches --
hence the same rows -- come out of every engine.

`run_batch(task)` runs one batch where an engine puts it (a local pool worker, a Dask worker).
It builds each run's blocks exactly as the graph's nodes and the ROS-free loop do
(`blocks.make_closed_loop` on the run's resolved parameter file), stacks them into one block of
each kind whose parameters and state carry a leading run axis (`stack`), and steps them through
`ClosedLoop.control` and `Plant.step`: the same code, the same equations, on (runs, n) arrays.
The closed-form models (two-link, PUMA shoulder-elbow) evaluate a batch of states at once; a
URDF model (Pinocchio) is evaluated run by run inside the batched step (`PerRun`).

Each run is checked on its own, as `Plant.guarded_step` checks one (tau_k against
controller.torque_bound before the plant applies it, the state reached against
plant.state_bound, with the one `plant.divergence` for the reason): a run that faults ends
there, alone, with its reason, and leaves the batch (its blocks' rows are dropped, `take`); the
others go on. An exception ends the whole batch, each of its runs an `error` row.

No trajectory is kept: the figures of merit are accumulated step by step (`Figures`), with the
definitions of `analysis.metrics.run_metrics` on what a graph's bag holds (psi of a run's last
row is NaN there: the plant publishes no state after its last step), plus the run's mean OTE in
`BINS` equal time bins, which the Monte Carlo report's percentile bands are drawn from. Memory
is a few arrays of (runs, n) per batch, whatever the duration, and the tracking error of the
rows before the steady window's start (a run that ends before it has its steady figures over
its second half).

Not bit-equal to the graph: a batch's matrix-vector products (Y theta^, a full Gamma's estimate
update) go through numpy's stacked matmul instead of one product per run, and the closed forms'
regressor takes cos/sin from numpy's vectorised ufuncs instead of libm's scalar ones; both may
round the last bit differently (the compiled kernels do the same operations either way). Those
differences stay at the rounding level over a run (the closed loop is stable); the study
checks a sample of its runs against their graphs within CHECK_RTOL (`study.run`).
"""
import copy
import math
import socket
import time
import types

from arm_ftc.blocks import make_closed_loop
from arm_ftc.core.models.base import ArmModel
from arm_ftc.core.plant import divergence
from arm_ftc.parameters import from_parameter_file, resolve
from arm_ftc.study.execute import flat_metrics, one_line
from arm_ftc.study.figures import BINS, Figures
import numpy as np

DEFAULT_BATCH_SIZE = 128
CHECK_RTOL = 1e-9   # batch against graph, relative
CHECK_ATOL = 1e-12  # and absolute, for figures that are zero up to rounding
# The parameters that may differ between the runs of one batch: numbers the blocks hold per
# run. Any other parameter that differs puts runs into separate batches.
BATCHED = frozenset((
    'plant.initial_position', 'plant.initial_velocity', 'plant.backlash.slope',
    'plant.backlash.right', 'plant.backlash.left', 'plant.backlash.initial_output',
    'plant.state_bound', 'controller.k1', 'controller.k2', 'controller.phi1', 'controller.phi2',
    'controller.kappa1', 'controller.adaptation_gain', 'controller.rho',
    'controller.initial_estimate', 'controller.torque_bound', 'command_filter.r1',
    'command_filter.r2', 'reference.amplitude', 'reference.frequency', 'reference.phase',
    'reference.offset'))


# ------------------------------------------------------------------------------ planning
def structure(given):
    """Return what must be equal between the runs of one batch: every unbatched parameter."""
    import json
    return json.dumps({k: v for k, v in given.items() if k not in BATCHED}, sort_keys=True,
                      default=lambda v: np.asarray(v).tolist())


def plan(runs, batch_size=DEFAULT_BATCH_SIZE):
    """
    Split `runs` ([(spec, task)], in run-index order) into batches; return [[(spec, task)]].

    Runs of one structure, in index order, are cut into batches of at most `batch_size`; the
    batches are sorted by their first run (`iter_plan` makes the same batches as they fill).
    """
    return sorted(iter_plan(runs, batch_size), key=lambda batch: batch[0][0].index)


def iter_plan(runs, batch_size=DEFAULT_BATCH_SIZE):
    """
    Yield the batches of `runs` (an iterable of tuples whose first item is a RunSpec).

    The batches are plan's, each yielded as soon as it is full, the unfilled ones at the end:
    runs are taken from `runs` only as the batches need them, and a run is held until its
    batch is yielded (at most `batch_size` runs for each structure seen).
    """
    if batch_size < 1:
        raise ValueError(f'batch size must be at least 1, got {batch_size}')
    filling = {}
    for run in runs:
        spec = run[0]
        if spec.given.get('plant.engine') == 'mujoco':
            from arm_ftc.study.spec import StudyError
            raise StudyError(f'run {spec.index}: plant.engine mujoco: the batch engine steps the '
                             "core's plant only; run this study with --engine local or dask")
        key = structure(spec.given)
        members = filling.setdefault(key, [])
        members.append(run)
        if len(members) == batch_size:
            yield filling.pop(key)
    yield from sorted(filling.values(), key=lambda batch: batch[0][0].index)


# ------------------------------------------------------------------------------ stacking
class PerRun:
    """A model without batched closed forms (a URDF's, Pinocchio), evaluated run by run."""

    batched = True

    def __init__(self, model):
        self.model = model

    def __getattr__(self, name):
        return getattr(self.model, name)

    def _each(self, method, *arrays):
        arrays = [np.asarray(a, dtype=float) for a in arrays]
        if arrays[0].ndim == 1:
            return getattr(self.model, method)(*arrays)
        lead = arrays[0].shape[:-1]
        flat = [a.reshape(-1, a.shape[-1]) for a in arrays]
        out = [getattr(self.model, method)(*(f[i] for f in flat)) for i in range(len(flat[0]))]
        return np.stack(out).reshape(lead + np.shape(out[0]))

    def forward_dynamics(self, q, qd, torque):
        return self._each('forward_dynamics', q, qd, torque)

    def integrate(self, q, qd, torque, h, steps):
        """Integrate each run on its own with the model's `integrate`, as a single run is."""
        q, qd, torque = (np.asarray(a, dtype=float) for a in (q, qd, torque))
        if q.ndim == 1:
            return self.model.integrate(q, qd, torque, h, steps)
        out = [self.model.integrate(a, b, c, h, steps) for a, b, c in zip(q, qd, torque)]
        return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])

    def regressor(self, q, qd, v, a):
        return self._each('regressor', q, qd, v, a)

    def mass_matrix(self, q):
        return self._each('mass_matrix', q)


def stack(blocks, model):
    """
    Return one block of `blocks`' kind holding their parameters and states along a leading axis.

    Arrays become (runs, ...). A float that differs between the runs becomes a (runs, n) array,
    one value per element of the joints' states, which broadcasts against (runs, n) and is what
    the core's elementwise kernels read per element (`core.compiled`); so does a one-element
    array in a tuple (a kernel's gains). Equal floats and everything else stay as they are (and
    must be equal). An attribute that is None for some runs and set for others (an optional
    shortcut, such as the controller's diagonal adaptation update) is None for the batch, whose
    runs then all take the general path. The arm model is `model`; sub-blocks (the plant's
    backlash) are stacked too.
    """
    first = blocks[0]
    out = copy.copy(first)
    size, n = len(blocks), model.n

    def per_run(values):
        return np.repeat(np.asarray(values, dtype=float).reshape(size, 1), n, axis=1)

    for name, value in vars(first).items():
        values = [vars(block)[name] for block in blocks]
        if isinstance(value, ArmModel):
            new = model
        elif isinstance(value, np.ndarray):
            new = np.stack(values)
        elif isinstance(value, float):
            new = value if all(v == value for v in values) else per_run(values)
        elif any(v is None for v in values) and not all(v is None for v in values):
            new = None  # an optional shortcut some runs lack: all take the general path
        elif isinstance(value, tuple) and all(isinstance(v, np.ndarray) for v in value):
            new = tuple(_stack_column(list(column), per_run) for column in zip(*values))
        elif isinstance(value, types.MethodType) and value.__self__ is first:
            new = types.MethodType(value.__func__, out)
        elif hasattr(value, '__dict__') and not isinstance(value, type):
            new = stack(values, model)
        else:
            if any(v != value for v in values):
                raise ValueError(f'{type(first).__name__}.{name} differs between the runs of a '
                                 'batch (a parameter missing from batch.BATCHED?)')
            new = value
        setattr(out, name, new)
    return out


def _stack_column(column, per_run):
    """Stack one entry of a tuple of arrays: a kernel's one-element gains as stack() does."""
    if all(c.size == 1 for c in column):
        if all(np.array_equal(c, column[0]) for c in column):
            return column[0]
        return per_run([c.item() for c in column])
    return np.stack(column)


def take(block, keep, size):
    """Keep the runs `keep` (a boolean mask of `size`) of a stacked block, in place."""
    for name, value in vars(block).items():
        if isinstance(value, np.ndarray) and value.ndim and value.shape[0] == size:
            setattr(block, name, value[keep])
        elif isinstance(value, tuple) and all(isinstance(v, np.ndarray) for v in value):
            setattr(block, name, tuple(v[keep] if v.ndim and v.shape[0] == size else v
                                       for v in value))
        elif hasattr(value, '__dict__') and not isinstance(
                value, (type, types.MethodType, ArmModel, PerRun)):
            take(value, keep, size)


# ------------------------------------------------------------------------------ the batch
def run_batch(task):
    """
    Run one batch; return {'rows': [a row per run, as execute.run_task returns], 'bins': ...}.

    `task`: runs ([{index, key, params_yaml, name}]), band, start, bins.
    """
    started = time.perf_counter()
    runs = task['runs']
    try:
        rows = _run(task, started)
    except Exception as error:  # a bug, or a model that cannot take these states: every run
        reason = one_line(f'batch engine: {type(error).__name__}: {error}')
        rows = [{'index': r['index'], 'key': r['key'], 'status': 'error', 'reason': reason,
                 'metrics': {}} for r in runs]
    wall = round(time.perf_counter() - started, 3)
    for row in rows:
        timing = row.setdefault('timing', {})
        timing.update(total_wall_s=wall, host=socket.gethostname(), batch_runs=len(runs))
    return {'rows': rows, 'wall_s': wall}


def _run(task, started):
    runs, band, start = task['runs'], task['band'], task['start']
    configs, model = [], None
    for run in runs:
        config = resolve(from_parameter_file(run['params_yaml']), model=model)
        model = config.model
        configs.append(config)
    batched = model if model.batched else PerRun(model)
    loops = [make_closed_loop(config) for config in configs]
    plant = stack([loop.plant for loop in loops], batched)
    reference = stack([loop.reference for loop in loops], batched)
    command_filter = stack([loop.command_filter for loop in loops], batched)
    controller = stack([loop.controller for loop in loops], batched)
    loop = copy.copy(loops[0])
    loop.plant, loop.reference = plant, reference
    loop.command_filter, loop.controller = command_filter, controller

    size = len(runs)
    steps, period_ns = configs[0].steps, loop.period_ns
    names = model.joint_names
    torque_bound = np.array([loop_.torque_bound for loop_ in loops])
    state_bound = np.array([loop_.state_bound for loop_ in loops])
    figures = Figures(size, model.n, model.p, steps, period_ns, band, start,
                      task.get('bins', BINS))
    figures.start_buffer(model.n)
    alive = np.arange(size)     # the batch's runs still running, by position in `runs`
    rows = [None] * size
    loop_started = time.perf_counter()

    def end(i, status, reason=''):
        run = runs[alive[i]]
        metrics, bins = figures.metrics(
            i, name=run['name'], joint_names=names, parameter_names=model.parameter_names,
            model=configs[alive[i]]['model'], stop_reason=reason)
        rows[alive[i]] = {'index': run['index'], 'key': run['key'], 'status': status,
                          'reason': one_line(reason) if reason else '',
                          'metrics': flat_metrics(metrics), 'ote_bins': bins.tolist()}

    def drop(keep):
        nonlocal alive, torque_bound, state_bound
        current = len(alive)
        for block in (plant, reference, command_filter, controller):
            take(block, keep, current)
        figures.take(keep)
        alive, torque_bound, state_bound = alive[keep], torque_bound[keep], state_bound[keep]

    with np.errstate(all='ignore'):  # a diverging run's NaN and inf are checked, not warned
        for k in range(steps):
            q, _, xd, _, theta_hat, _, _, _, _, tau = loop.control(k)
            figures.row(k, q, xd, tau, theta_hat, plant.effort if k else None)
            within = np.all(np.abs(tau) <= torque_bound[:, None], axis=-1)
            if not within.all():
                for i in np.flatnonzero(~within):
                    reason = divergence(k, k * period_ns / 1e9, names, tau=tau[i],
                                        torque_bound=torque_bound[i])
                    end(i, 'fault', f'plant: {reason}')
                drop(within)
                tau = tau[within]
                if not len(alive):
                    break
            plant.step(tau)
            within = (np.all(np.abs(plant.q) <= state_bound[:, None], axis=-1)
                      & np.all(np.abs(plant.qd) <= state_bound[:, None], axis=-1))
            if not within.all():
                for i in np.flatnonzero(~within):
                    reason = divergence(k, (k + 1) * period_ns / 1e9, names, q=plant.q[i],
                                        qd=plant.qd[i], state_bound=state_bound[i])
                    end(i, 'fault', f'plant: {reason}')
                drop(within)
                if not len(alive):
                    break
        for i in range(len(alive)):
            end(i, 'ok')
    wall = time.perf_counter() - loop_started
    rate = round(steps * size / wall, 1) if wall > 0 else None
    for row in rows:
        row['timing'] = {'wall_time_s': round(wall, 3), 'steps_per_second': rate,
                         'setup_s': round(loop_started - started, 3)}
    return rows


# ------------------------------------------------------------------------------ the check
def compare(batch, graph, *, index, controller, rtol=CHECK_RTOL, atol=CHECK_ATOL):
    """
    Compare a run's row from a batch with its row from its graph; return the comparison.

    Status and reason must be equal; every metric within `atol` + `rtol` max(|a|, |b|) (NaN
    and None, a stored non-finite value, equal to each other; infinities equal only to
    themselves; flags and counts exactly). Returns a dict: run, controller, ok, the statuses,
    worst_relative and worst_metric, and `detail`, the first disagreement ("" if none).
    """
    out = {'run': index, 'controller': controller, 'status_batch': batch.get('status'),
           'status_graph': graph.get('status'), 'worst_relative': 0.0, 'worst_metric': '',
           'detail': ''}
    problems = []
    if batch.get('status') != graph.get('status'):
        problems.append(f"status {batch.get('status')} (batch) against {graph.get('status')} "
                        f"(graph: {graph.get('reason', '')})")
    elif batch.get('reason', '') != graph.get('reason', ''):
        problems.append(f"reason {batch.get('reason')!r} (batch) against "
                        f"{graph.get('reason')!r} (graph)")
    mine, theirs = batch.get('metrics') or {}, graph.get('metrics') or {}
    for name in sorted(set(mine) | set(theirs)):
        a, b = mine.get(name), theirs.get(name)
        if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, int) and isinstance(b, int):
            if a != b:
                problems.append(f'{name} = {a!r} (batch) against {b!r} (graph)')
            continue
        a = math.nan if a is None else float(a)
        b = math.nan if b is None else float(b)
        if (math.isnan(a) and math.isnan(b)) or a == b:
            continue
        if not (math.isfinite(a) and math.isfinite(b)):
            problems.append(f'{name} = {a!r} (batch) against {b!r} (graph)')
            continue
        scale = max(abs(a), abs(b))
        relative = abs(a - b) / scale
        if relative > out['worst_relative']:
            out['worst_relative'], out['worst_metric'] = relative, name
        if abs(a - b) > atol + rtol * scale:
            problems.append(f'{name} = {a!r} (batch) against {b!r} (graph), relative '
                            f'difference {relative:.3g} > {rtol:g}')
    out['ok'] = not problems
    out['detail'] = problems[0] if problems else ''
    return out
