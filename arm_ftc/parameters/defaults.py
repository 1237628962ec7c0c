"""
The defaults of a run derived from the arm (model urdf), each with the reason a user reads.

A run of a URDF arm needs no parameter beyond `urdf.file`: every parameter that it does not set
gets a value from the arm's model, its URDF limits and the control period h, here. Each value
comes with a note (`Derived.note`): where it came from and what to change, which
`arm-ftc config --urdf` writes beside it. docs/urdf.md explains the choices; in short:

* reference: a sinusoid per joint around the middle of its range, a quarter of the half range
  in amplitude, periods of 4, 5 and 6 s in turn, slowed so that its peak speed is at most half
  the URDF's velocity limit; a joint without a range (continuous, or lower >= upper) swings
  0.5 rad (0.05 m) around 0; phase pi/2, a cosine, so that the arm starts at rest, at the end
  of its swing. It starts on the reference: q(0) = xd(0), q'(0) = xd'(0) (= 0, where the
  command filter starts).
* limits (urdf.limits true): the URDF's effort limits clip the torque, in the plant's drive and
  in the controller (its anti-windup), and its position limits are the plant's hard stops;
* backlash: D = 1, Sr = -Sl = 0.01 N m (N), a small play, as the URDF has no field for it;
* gains per joint, so that the discrete-time loop is stable at h with a margin of 4
  (core.stability, docs/urdf.md): K = diag(k2 + phi2) in proportion to each joint's smallest
  free inertia 1 / (M^-1)_jj over the reference's range, scaled so that the largest eigenvalue
  of h M^-1 K there is 2 / 4; phi2 = 0.2 k2; k1 = min(k2 / max M_jj, 0.05 / h), at least 3;
  phi1 = kappa1 = 0.2 k1; command filter r1 = r2 = 80 (Example 2's);
* adaptation: Gamma = 0.1 I, rho = 0.01, theta^(0) = the URDF's theta;
* an arm given as MJCF (core.models.mjcf) derives the same from its joints' range and
  actuatorfrcrange, and the plant is MuJoCo's (plant.engine mujoco) on the same file.
"""
from dataclasses import dataclass
import math
import weakref

from arm_ftc.core import stability
import numpy as np

ARMATURE = 0.1            # kg m^2 (kg for a prismatic joint): reflected rotor inertia G^2 Jm
AMPLITUDE_FRACTION = 0.25  # of the half range
PERIODS = (4.0, 5.0, 6.0)  # s, joint by joint in turn
SPEED_FRACTION = 0.5       # of the URDF's velocity limit, at the reference's peak speed
UNLIMITED_AMPLITUDE = {'revolute': 0.5, 'prismatic': 0.05}
BACKLASH = 0.01            # Sr = -Sl, N m (N): a small play, as the URDF has no field for it
MARGIN = 4.0               # on the rule's bound 2: lambda_max(h M^-1 K) = 0.5
FINITE_TIME_RATIO = 0.2    # phi2 / k2, phi1 / k1, kappa1 / k1
DAMPING = 1.0              # k1 = k2 / (DAMPING max M_jj): damping ratio 1/2 at the heaviest
POSITION_STEP = 0.05       # k1 h at most
K1_MIN, K2_MIN = 3.0, 1.0  # Remark 3 asks k1 > 1, k2 > 1/2, kappa1 = 0.2 k1 > 1/2
FILTER_GAIN = 80.0
ADAPTATION_GAIN = 0.1
RHO = 0.01
INITIAL_FACTOR = 1.0
INERTIA_SEED = 20261221    # the sampled states of the reference's range: the same in every node
INERTIA_SAMPLES = 64

# The parameters derived here; urdf.armature is applied where the model is built.
DERIVED = ('reference.amplitude', 'reference.frequency', 'reference.phase', 'reference.offset',
           'plant.initial_position', 'plant.initial_velocity', 'plant.backlash.slope',
           'plant.backlash.right', 'plant.backlash.left', 'plant.effort_limit',
           'plant.position_limit_lower', 'plant.position_limit_upper', 'command_filter.r1',
           'command_filter.r2', 'controller.k1', 'controller.k2', 'controller.phi1',
           'controller.phi2', 'controller.kappa1', 'controller.adaptation_gain', 'controller.rho',
           'controller.initial_estimate', 'controller.effort_limit', 'plant.engine')


@dataclass(frozen=True)
class Derived:
    """A derived value and its note: where it came from, what to change."""

    value: object
    note: str


@dataclass(frozen=True)
class JointLimits:
    """The URDF's limits of the controlled joints; NaN where it gives none."""

    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    velocity: np.ndarray
    types: tuple  # 'revolute' or 'prismatic' per joint

    def ranged(self, j):
        return bool(np.isfinite(self.lower[j]) and np.isfinite(self.upper[j]))


def has_limits(model):
    """Whether `model` is a URDF arm, whose limits and defaults this module derives."""
    return hasattr(model, 'full_model') and hasattr(model, 'model')


def joint_limits(model):
    """
    Read the URDF's limits of each controlled joint from the Pinocchio model.

    A range with lower >= upper (URDF's default 0, 0 where they are not written) or not finite
    is no range; an effort or velocity limit <= 0 or not finite is none.
    """
    pin_model = model.model
    n = model.n
    lower, upper = np.full(n, np.nan), np.full(n, np.nan)
    effort, velocity = np.full(n, np.nan), np.full(n, np.nan)
    types = []
    for j, name in enumerate(model.joint_names):
        joint = pin_model.joints[pin_model.getJointId(name)]
        kind = joint.shortname()  # JointModelPX, ...PrismaticUnaligned; RX, RUBZ, ...
        types.append('prismatic' if kind.startswith('JointModelP')
                     and not kind.startswith('JointModelPlanar') else 'revolute')
        iv = joint.idx_v
        e, v = float(pin_model.effortLimit[iv]), float(pin_model.velocityLimit[iv])
        effort[j] = e if math.isfinite(e) and e > 0 else math.nan
        velocity[j] = v if math.isfinite(v) and v > 0 else math.nan
        if joint.nq == 1:
            lo = float(pin_model.lowerPositionLimit[joint.idx_q])
            hi = float(pin_model.upperPositionLimit[joint.idx_q])
            if math.isfinite(lo) and math.isfinite(hi) and lo < hi and hi - lo < 1e6:
                lower[j], upper[j] = lo, hi
    return JointLimits(lower, upper, effort, velocity, tuple(types))


def unit(limits, j):
    return 'm' if limits.types[j] == 'prismatic' else 'rad'


def reference_box(values, n):
    """Return (low, high) of xd over a run: offset -+ |amplitude| (the offset for a set-point)."""
    offset = _joint_vector(values.get('reference.offset'), n)
    if values.get('reference.type', 'sinusoid') == 'setpoint':
        return offset, offset
    amplitude = np.abs(_joint_vector(values.get('reference.amplitude'), n))
    return offset - amplitude, offset + amplitude


# model -> {exact arguments: result} of the rule's checks below. A study checks the same arm at
# the same gains for each of thousands of runs; the check is pure, so it is made once. Keyed on
# the model object (weakly: it goes with the model) and the arguments' exact bits.
_CHECKED = weakref.WeakKeyDictionary()
CHECKED_ENTRIES = 256  # per model and kind, then the table starts again


def _once(model, kind, arguments, compute):
    """Return compute(), made once per `model`, `kind` and exact `arguments` (arrays, floats)."""
    key = (kind,) + tuple((np.shape(a), np.asarray(a, dtype=float).tobytes()) for a in arguments)
    try:
        table = _CHECKED.setdefault(model, {})
    except TypeError:  # a model that cannot be weakly referenced: no table
        return compute()
    if key not in table:
        if sum(1 for k in table if k[0] == kind) >= CHECKED_ENTRIES:
            for k in [k for k in table if k[0] == kind]:
                del table[k]
        table[key] = compute()
    return table[key]


def mass_matrices(model, low, high):
    """
    Return M(q) at sampled q of the box [low, high] of joint positions (a tuple; do not edit).

    The samples are the box's centre, its corners (up to 2^7) and INERTIA_SAMPLES seeded
    points, the same in every process.
    """
    return _once(model, 'mass', (low, high), lambda: _mass_matrices(model, low, high))


def _mass_matrices(model, low, high):
    n = model.n
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    points = [(low + high) / 2]
    if n <= 7:
        for corner in range(2 ** n):
            pick = np.array([(corner >> j) & 1 for j in range(n)], dtype=bool)
            points.append(np.where(pick, high, low))
    rng = np.random.default_rng(INERTIA_SEED)
    points += list(low + (high - low) * rng.random((INERTIA_SAMPLES, n)))
    matrices = tuple(np.array(model.mass_matrix(q), dtype=float) for q in points)
    for matrix in matrices:
        matrix.setflags(write=False)  # shared by every caller of the same arm and box
    return matrices


def free_inertia(matrices):
    """Return each joint's smallest 1 / (M^-1)_jj over `matrices`: its inertia, others free."""
    return 1.0 / np.array([np.diag(np.linalg.inv(m)) for m in matrices]).max(axis=0)


def inertia_range(matrices):
    """Return (min, max) of each M_jj over `matrices`."""
    diagonals = np.array([np.diag(m) for m in matrices])
    return diagonals.min(axis=0), diagonals.max(axis=0)


def derive(model, explicit, period, limits_on=True):
    """
    Return {name: Derived} for each parameter of DERIVED that `explicit` does not set.

    `explicit` holds the checked values ({full name: value}) of the parameters the user set;
    the derived ones follow from them where they depend on each other (q(0) on the reference,
    the gains on the reference's range), so an override of one carries through.
    """
    n = model.n
    limits = joint_limits(model)
    out = {}
    values = dict(explicit)

    def put(name, value, note):
        if name not in explicit:
            out[name] = Derived(value, note)
            values[name] = value

    if getattr(model, 'mjcf', None):
        put('plant.engine', 'mujoco', 'the arm was modelled for MuJoCo: the plant steps its '
            "MJCF, the controller's model is Pinocchio's reading of it; model: the Pinocchio "
            'model as the plant')
    _derive_reference(limits, n, put)
    reference = _reference_at_zero(values, n)
    put('plant.initial_position', reference[0].tolist(), 'xd(0): the arm starts on the reference')
    put('plant.initial_velocity', reference[1].tolist(), "xd'(0): the arm starts on the "
        'reference')
    effort_note = ("the URDF's <limit effort>. urdf.limits: false turns the URDF's limits "
                   'off')
    effort = limits.effort
    if limits_on and np.all(np.isfinite(effort)):
        put('plant.effort_limit', effort.tolist(), 'drive saturation: ' + effort_note)
        put('controller.effort_limit', effort.tolist(), 'the controller clips to it and holds '
            'theta^ while it clips (anti-windup): ' + effort_note)
    ranged = [limits.ranged(j) for j in range(n)]
    if limits_on and all(ranged):
        put('plant.position_limit_lower', limits.lower.tolist(), "hard stops: the URDF's "
            '<limit lower>. urdf.limits: false turns them off')
        put('plant.position_limit_upper', limits.upper.tolist(), "hard stops: the URDF's "
            '<limit upper>. urdf.limits: false turns them off')
    put('plant.backlash.slope', [1.0] * n, 'D = 1: no gain in the gear')
    put('plant.backlash.right', [BACKLASH] * n, f'Sr: a small play of {BACKLASH:g} N m (N), '
        "as the URDF has no field for it; your gear's play here")
    put('plant.backlash.left', [-BACKLASH] * n, 'Sl = -Sr')
    put('command_filter.r1', [FILTER_GAIN] * n, "Levant's r1, Example 2's; raise it for a "
        'faster reference')
    put('command_filter.r2', [FILTER_GAIN] * n, "Levant's r2 > |alpha1''|, Example 2's")
    _derive_gains(model, values, period, put)
    put('controller.adaptation_gain', ADAPTATION_GAIN, 'Gamma = 0.1 I (one number: every '
        'parameter), as in the examples')
    put('controller.rho', RHO, 'leakage of (17), small: it pulls theta^ towards 0')
    put('controller.initial_estimate', INITIAL_FACTOR, "theta^(0) = the URDF's theta (one "
        'number: that factor of it); 0.5 starts from half of it, as the examples do')
    return out


def _derive_reference(limits, n, put):
    offset, amplitude, frequency = np.zeros(n), np.zeros(n), np.zeros(n)
    for j in range(n):
        period = PERIODS[j % len(PERIODS)]
        if limits.ranged(j):
            offset[j] = 0.5 * (limits.lower[j] + limits.upper[j])
            amplitude[j] = AMPLITUDE_FRACTION * 0.5 * (limits.upper[j] - limits.lower[j])
        else:
            amplitude[j] = UNLIMITED_AMPLITUDE[limits.types[j]]
        frequency[j] = 2 * math.pi / period
        if np.isfinite(limits.velocity[j]):
            frequency[j] = min(frequency[j], SPEED_FRACTION * limits.velocity[j] / amplitude[j])
    put('reference.offset', offset.tolist(), "the middle of each joint's URDF range (0 without "
        'one)')
    put('reference.amplitude', amplitude.tolist(), f'{AMPLITUDE_FRACTION:g} of the half range '
        f"({UNLIMITED_AMPLITUDE['revolute']} rad, {UNLIMITED_AMPLITUDE['prismatic']} m without "
        'one)')
    put('reference.frequency', frequency.tolist(), 'periods of ' +
        ', '.join(f'{p:g}' for p in PERIODS) + f' s in turn, slower where the peak speed would '
        f"pass {SPEED_FRACTION:g} of the URDF's velocity limit; rad/s")
    put('reference.phase', [math.pi / 2] * n, 'pi/2, a cosine: the arm starts at rest at the end '
        'of its swing, where the command filter starts (x2c(0) = 0), so the run has no start-up '
        'transient')


def _reference_at_zero(values, n):
    offset = _joint_vector(values.get('reference.offset'), n)
    if values.get('reference.type', 'sinusoid') == 'setpoint':
        return offset, np.zeros(n)
    amplitude = _joint_vector(values.get('reference.amplitude'), n)
    frequency = _joint_vector(values.get('reference.frequency'), n)
    phase = _joint_vector(values.get('reference.phase'), n)
    return offset + amplitude * np.sin(phase), amplitude * frequency * np.cos(phase)


def _derive_gains(model, values, period, put):
    n = model.n
    box = reference_box(values, n)
    matrices = mass_matrices(model, *box)
    smallest, largest = inertia_range(matrices)
    # k2 + phi2 in proportion to each joint's smallest free inertia 1 / (M^-1)_jj (what it
    # feels with the other joints free), scaled so that the largest eigenvalue of h M^-1 K over
    # the samples is VELOCITY_BOUND / MARGIN: the coupling of M counted (core.stability).
    free, radius = _once(model, 'radius', (*box, period),
                         lambda: _free_radius(matrices, period))
    budget = stability.VELOCITY_BOUND / MARGIN * free / radius  # k2 + phi2
    k2 = np.maximum(budget / (1.0 + FINITE_TIME_RATIO), K2_MIN)
    k1 = np.maximum(np.minimum(k2 / (DAMPING * largest), POSITION_STEP / period), K1_MIN)
    rule = ('in proportion to the smallest 1 / (M^-1)_jj, so that every eigenvalue of '
            f'h M^-1 diag(k2 + phi2) is at most {stability.VELOCITY_BOUND / MARGIN:g} over the '
            "reference's range (docs/urdf.md)")
    put('controller.k2', _rounded(k2), rule)
    put('controller.phi2', _rounded(FINITE_TIME_RATIO * k2), f'{FINITE_TIME_RATIO:g} k2')
    put('controller.k1', _rounded(k1), f'min(k2 / ({DAMPING:g} max M_jj), {POSITION_STEP:g} / '
        f'h), at least {K1_MIN:g}')
    put('controller.phi1', _rounded(FINITE_TIME_RATIO * k1), f'{FINITE_TIME_RATIO:g} k1')
    put('controller.kappa1', _rounded(FINITE_TIME_RATIO * k1), f'{FINITE_TIME_RATIO:g} k1')


def _free_radius(matrices, period):
    free = free_inertia(matrices)
    free.setflags(write=False)  # shared, as the matrices are
    return free, stability.velocity_loop_radius(free, matrices, period)[0]


def _rounded(values):
    """Four significant digits: a file a user reads, and the same value in every process."""
    return [float(f'{v:.4g}') for v in np.asarray(values, dtype=float)]


def _joint_vector(value, n):
    if value is None:
        return np.zeros(n)
    array = np.asarray(value, dtype=float).ravel()
    if array.size == 0:
        return np.zeros(n)
    return np.broadcast_to(array, (n,)).astype(float)


def light_joints(model, values, period):
    """
    Return [(joint, min M_jj)] of the joints whose inertia breaks the rule at the gain floors.

    The derived k2 never falls below K2_MIN; a joint lighter than that allows is one whose
    default gains break the rule (raise urdf.armature).
    """
    matrices = mass_matrices(model, *reference_box(values, model.n))
    smallest, _ = inertia_range(matrices)
    floor = period * K2_MIN * (1 + FINITE_TIME_RATIO) / stability.VELOCITY_BOUND
    return [(model.joint_names[j], float(smallest[j])) for j in range(model.n)
            if smallest[j] <= floor]


def stability_warnings(model, values, period):
    """
    Return one line per joint and loop that breaks the discrete-time rule, for these gains.

    `values` holds the resolved controller gains (a number or one per joint) and the reference.
    """
    box = reference_box(values, model.n)
    gains = [values[f'controller.{name}'] for name in ('k1', 'k2', 'phi1', 'phi2')]
    return list(_once(model, 'warnings', (*box, *gains, period),
                      lambda: _stability_warnings(model, box, *gains, period)))


def _stability_warnings(model, box, k1, k2, phi1, phi2, period):
    matrices = mass_matrices(model, *box)
    smallest, _ = inertia_range(matrices)
    gain = np.broadcast_to(k2 + phi2, (model.n,))
    out = []
    for j, loop, number, bound in stability.broken_loops(k1, k2, phi1, phi2, matrices, period):
        name = model.joint_names[j]
        if loop == 'velocity':
            limit = gain[j] * bound / number
            out.append(f'joint {name}: h M^-1 (k2 + phi2) reaches {number:.3g} >= {bound:g} '
                       f"over the reference's range (M_jj >= {smallest[j]:.4g}): the discrete "
                       f'velocity loop diverges; lower controller.k2 + controller.phi2 below '
                       f'{limit:.4g} on this joint (or shorten control_period, or raise '
                       'urdf.armature)')
        else:
            out.append(f'joint {name}: h (k1 + phi1) = {number:.3g} >= {bound:g}: the discrete '
                       f'position loop diverges; lower controller.k1 + controller.phi1 below '
                       f'{bound / period:.4g}')
    return tuple(out)
