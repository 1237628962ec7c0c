"""
Parameter studies: many runs of the node graph, one table, one report.

    arm-ftc study config/studies/backlash_example1.yaml [--engine local|dask|batch|dask-batch]
                  [--address ADDR] [--workers N] [--out DIR] [--keep-bags] [--duration S]
                  [--timeout S] [--batch-size N] [--check N]

A study file (YAML) names a base parameter file, the controllers to compare and the parameters
to vary::

    name: backlash_example1                  # default: the file's name
    description: ...
    base: ../example1_proposed.yaml          # relative to this file, else to the cwd
    controllers:                             # named overrides; default: the base file as it is
      proposed: {}
      baseline_case1: {controller.phi1: 0.0, controller.phi2: 0.0, controller.kappa1: 0.0}
      case3: {from: ../example1_baseline_case3.yaml}  # controller.*, command_filter.* of a file
    set: {duration: 20.0}                    # the same for every run
    vary:
      plant.backlash.right: {values: [0.01, 1.0, 2.0]}         # a scalar: every joint
      plant.backlash.left: {same_as: plant.backlash.right, scale: -1.0}    # Sl = -Sr
      controller.k1: {linspace: [5.0, 20.0, 4]}                # or geomspace: [a, b, count]
      control_period: {values: [0.0005, 0.001], log: true}     # log: plot on a log axis
      command_filter.r1: {uniform: [20.0, 40.0]}               # random; also loguniform: [a, b],
    random: {samples: 10, seed: 1}                             #  normal: [mean, sd], choice: [...]
    metrics: {band: 0.1, start: 5.0}         # settling band, rad; steady window t >= start, s
    timeout: 900                             # wall seconds per run (default none)

Any parameter of the schema (`arm-ftc params`) can be set, varied or overridden by a controller,
except the recorder's, which the study sets. Names are dotted or nested as in a parameter file.
A scalar given for a per-joint parameter is broadcast to every joint (to every model parameter
for controller.initial_estimate and adaptation_gain). Grid axes combine as a Cartesian product
(the last one fastest); the random axes are drawn together, `samples` times, from one
numpy Generator seeded with `seed` in declaration order, and that sample axis multiplies the
grid; `same_as` ties a parameter to another varied one, value = scale * other + offset. Each
point runs once per controller (controllers fastest), and the run index is that order.

**Model error.** The plant simulates the true arm (the model's `theta`, fixed in
`arm_ftc/core/models/`); the controller knows only its initial estimate theta^(0)
(`controller.initial_estimate`), which its adaptive law (17) then corrects. So the relative
error of the controller's model is the pseudo-parameter

    model_error: e      ->  controller.initial_estimate = (1 + e) * theta_true

with e a number (the same for every parameter) or one entry per model parameter; e = -0.5 is a
model at half the true values, 0 the exact one. It can be varied (`model_error: {values:
[-0.5, ..., 0.5]}`), set, or given by a controller, but not together with
controller.initial_estimate. The paper's own theta^(0) for Example 1 is (1.6, 1.2, 2.0) against
the true (12.114, 4.08, 2.858), errors of -87, -71 and -30 %.

**Determinism.** On the graph engines every run is one isolated lockstep node graph
(`runner.run_graph`, as `arm-ftc sim`) in a fresh process of its own (`execute`), so its
trajectory, hence its row, is the same bit for bit whatever the engine, the number of workers
or the order the runs finish in. The batch engines' rows depend only on the study and the
batch size (not on the workers or the engine) and agree with the graphs' within 1e-9 relative,
not to the bit (`batch`). The table is sorted by run index and holds no wall-clock field: on
the same software stack two runs of a study give byte-identical `results.csv` files. Wall
times go to `timings.csv`.

**Failures are rows.** A run that diverges (the plant or the torque leaves its bound,
RunResult.fault), exceeds the timeout, raises, crashes its process or has an invalid parameter
(a broken schema rule, found before anything runs) is a row with its `status` (fault, timeout,
error, invalid) and `reason`; the study goes on.

**Resume.** Each finished run is stored at once in OUT/runs/NNNN.json (beside NNNN.yaml, its
full parameter file). Started again with the same OUT, a study does only the runs not stored
yet; `--retry-failed` redoes the failed ones too. The table must be the one an uninterrupted
study writes: an OUT whose runs were made by an edited study file, or with another `--duration`,
by a graph engine instead of a batch engine (or the reverse) or with another `--batch-size`
(OUT/options.json), is refused in one line naming what changed, unless `--restart` deletes
them first. --workers, --address, --check, --keep-bags and --timeout change no stored row.

**Engines** (`engine`): `local` is a concurrent.futures.ProcessPoolExecutor ('spawn' context,
os.cpu_count() workers by default). `dask` runs the same tasks on Dask distributed: on the
cluster at `--address tcp://host:8786` (workers need this package installed, and with
--keep-bags OUT must be a path they can write), or on a LocalCluster of worker processes when
no address is given. Dask rather than Ray: see `engine`. `batch` makes the runs in batches,
each one vectorised core loop with the runs as a batch axis, on the local pool (`dask-batch`: on
Dask), and a sample of them (`--check`) also as graphs, compared with the batch's rows before
any is kept: see `batch`.

Outputs: see `run` (OUT/results.csv, timings.csv, report.md, figures/, runs/, bags/).
"""


def add_study_parser(subparsers):
    """Add `study` to arm-ftc's subparsers (its func is `cmd_study`)."""
    from arm_ftc.study.cli import add_study_parser as add
    return add(subparsers)


def cmd_study(args):
    """Run `arm-ftc study` with parsed `args`; return the exit status."""
    from arm_ftc.study.cli import cmd_study as command
    return command(args)


def load_study(path, *, duration=None):
    """Parse and check a study file; return a Study (see `spec.load_study`)."""
    from arm_ftc.study.spec import load_study as load
    return load(path, duration=duration)


def expand(study, only=None):
    """Return every run of a study (or those `only` names) as RunSpecs (see `spec.expand`)."""
    from arm_ftc.study.spec import expand as expand_
    return expand_(study, only)


def run_study(study, out=None, **options):
    """Run a study and write its table and report; return a StudyOutcome (see `run.run_study`)."""
    from arm_ftc.study.run import run_study as run
    return run(study, out, **options)


__all__ = ['add_study_parser', 'cmd_study', 'expand', 'load_study', 'run_study']
