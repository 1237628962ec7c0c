"""The URDF model (Pinocchio) against the closed-form models and against its own properties."""
import math
from pathlib import Path

from arm_ftc.benchmark.core import chain_urdf
from arm_ftc.core.models import make_model, Puma560ShoulderElbow, TwoLinkArm
from arm_ftc.core.models.urdf import pivoted_qr_basis, UrdfError
import numpy as np
import pinocchio as pin
import pytest

URDF = Path(__file__).resolve().parents[1] / 'urdf'
TWO_LINK = str(URDF / 'two_link.urdf')
PUMA = str(URDF / 'puma560.urdf')
# The closed form's reflected motor inertia G^2 Jm of joints 2 and 3.
PUMA_ARMATURE = (107.815 ** 2 * 200e-6, (-53.7063) ** 2 * 200e-6)
PUMA_SIX_ARMATURE = tuple(g * g * jm for g, jm in zip(
    (-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686), (200e-6,) * 3 + (33e-6,) * 3))


def two_link(parameters='base'):
    return make_model('urdf', urdf=TWO_LINK, parameters=parameters)


def puma_shoulder_elbow(parameters='base', **options):
    options.setdefault('armature', PUMA_ARMATURE)
    return make_model('urdf', urdf=PUMA, joints=['joint2', 'joint3'], parameters=parameters,
                      **options)


def puma_six(parameters='base'):
    return make_model('urdf', urdf=PUMA, armature=PUMA_SIX_ARMATURE, parameters=parameters)


def random_states(n, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-math.pi, math.pi, n), rng.uniform(-3.0, 3.0, n),
               rng.uniform(-3.0, 3.0, n), rng.uniform(-10.0, 10.0, n))


CASES = [
    ('two_link', lambda p: two_link(p), TwoLinkArm),
    ('puma560', lambda p: puma_shoulder_elbow(p), Puma560ShoulderElbow),
]


@pytest.mark.parametrize('parameters', ['base', 'full', 'closed'])
@pytest.mark.parametrize('name, urdf_model, closed_form', CASES, ids=[c[0] for c in CASES])
def test_urdf_model_equals_the_closed_form(name, urdf_model, closed_form, parameters):
    """M, C, C(q, q') q', G, Y theta and q'' agree to 1e-9 on 100 random states."""
    model = urdf_model(name if parameters == 'closed' else parameters)
    closed = closed_form()
    assert model.joint_names == closed.joint_names
    worst = 0.0
    for q, qd, v, a in random_states(2, 100, seed=11):
        pairs = [
            (model.mass_matrix(q), closed.mass_matrix(q)),
            (model.coriolis_matrix(q, qd), closed.coriolis_matrix(q, qd)),
            (model.coriolis_matrix(q, qd) @ qd, closed.coriolis_matrix(q, qd) @ qd),
            (model.gravity_torque(q), closed.gravity_torque(q)),
            (model.regressor(q, qd, v, a) @ model.theta,
             closed.regressor(q, qd, v, a) @ closed.theta),
            (model.forward_dynamics(q, qd, a), closed.forward_dynamics(q, qd, a)),
        ]
        worst = max(worst, *(np.abs(x - y).max() for x, y in pairs))
    assert worst < 1e-9


@pytest.mark.parametrize('name, urdf_model, closed_form', CASES, ids=[c[0] for c in CASES])
def test_the_closed_forms_basis_gives_its_regressor_and_theta(name, urdf_model, closed_form):
    model, closed = urdf_model(name), closed_form()
    assert model.parameter_names == closed.parameter_names
    np.testing.assert_allclose(model.theta, closed.theta, rtol=1e-12, atol=1e-12)
    for q, qd, v, a in random_states(2, 20, seed=12):
        np.testing.assert_allclose(model.regressor(q, qd, v, a), closed.regressor(q, qd, v, a),
                                   rtol=0, atol=1e-10)


MODELS = {'two_link': two_link, 'puma560 joints 2-3': puma_shoulder_elbow,
          'puma560 six joints': puma_six}


@pytest.mark.parametrize('parameters', ['base', 'full'])
@pytest.mark.parametrize('build', MODELS.values(), ids=list(MODELS))
def test_regressor_reproduces_the_dynamics(build, parameters):
    """Y(q, q', v, a) theta = M(q) a + C(q, q') v + G(q), with C the Christoffel form."""
    model = build(parameters)
    for q, qd, v, a in random_states(model.n, 50, seed=13):
        tau = model.mass_matrix(q) @ a + model.coriolis_matrix(q, qd) @ v + model.gravity_torque(q)
        np.testing.assert_allclose(model.regressor(q, qd, v, a) @ model.theta, tau,
                                   rtol=0, atol=1e-10 * (1.0 + np.abs(tau).max()))


def test_two_call_regressor_equals_the_three_call_form():
    """2 Y1(q, (q'+v)/(2 sqrt 2), a/2) - Y1(q, (q'-v)/2, 0) = Y1(q,0,a) + (Y1(q+) - Y1(q-))/4."""
    model = puma_six('full')
    m, d = model.model, model.data

    def y1(q, u, a):
        return pin.computeJointTorqueRegressor(m, d, q, u, a)

    zero = np.zeros(model.n)
    for q, qd, v, a in random_states(model.n, 30, seed=14):
        three = y1(q, zero, a) + (y1(q, qd + v, zero) - y1(q, qd - v, zero)) / 4.0
        np.testing.assert_allclose(model.link_regressor(q, qd, v, a), three, rtol=0, atol=1e-11)


# Each arm with the parameter sets whose A picks columns and, where it has one, a closed form's.
PARAMETER_SETS = [(name, parameters) for name in MODELS for parameters in ('base', 'full')]
PARAMETER_SETS += [('two_link', 'two_link'), ('puma560 joints 2-3', 'puma560')]
PARAMETER_SETS += [('one joint', 'base'), ('one joint', 'full')]  # Pinocchio's Y arrives flat


def one_joint(parameters):
    return make_model('urdf', urdf=chain_urdf(1), armature=[0.2], parameters=parameters)


@pytest.mark.parametrize('name, parameters', PARAMETER_SETS,
                         ids=[f'{n}-{p}' for n, p in PARAMETER_SETS])
def test_the_regressor_is_its_product_form_to_the_bit(name, parameters):
    """Y = Y_links A + diag(a) B exactly, whether A picks (base, full) or combines columns."""
    model = {**MODELS, 'one joint': one_joint}[name](parameters)
    for q, qd, v, a in random_states(model.n, 20, seed=17):
        product = (model.link_regressor(q, qd, v, a) @ model._links_to_theta
                   + a[:, None] * model._armature_to_theta)
        assert np.array_equal(model.regressor(q, qd, v, a), product)


def test_the_integrator_is_classical_rk4_on_aba_to_the_bit():
    """Three RK4 steps by `integrate` are the textbook formula on Pinocchio's ABA, bitwise."""
    model = puma_six()

    def aba(q, qd, tau):
        return pin.aba(model.model, model.data, q, qd, tau)

    h = 1e-3
    for q, qd, _, tau in random_states(model.n, 5, seed=18):
        given = q.copy(), qd.copy()
        x, xd = q, qd
        for _ in range(3):
            a1 = aba(x, xd, tau)
            x2, xd2 = x + 0.5 * h * xd, xd + 0.5 * h * a1
            a2 = aba(x2, xd2, tau)
            x3, xd3 = x + 0.5 * h * xd2, xd + 0.5 * h * a2
            a3 = aba(x3, xd3, tau)
            x4, xd4 = x + h * xd3, xd + h * a3
            a4 = aba(x4, xd4, tau)
            x, xd = (x + h / 6.0 * (xd + 2.0 * xd2 + 2.0 * xd3 + xd4),
                     xd + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))
        q_out, qd_out = model.integrate(q, qd, tau, h, 3)
        assert np.array_equal(q_out, x) and np.array_equal(qd_out, xd)
        assert np.array_equal(q, given[0]) and np.array_equal(qd, given[1])


def test_coriolis_matrix_is_the_christoffel_form_in_six_joints():
    """C(q, x) y = C(q, y) x, so C(q, q') e_j = (h(q' + e_j) - h(q' - e_j)) / 4, h = C(q, u) u."""
    model = puma_six()

    def h(q, u):
        return model.coriolis_matrix(q, u) @ u

    for q, qd, _, _ in random_states(model.n, 20, seed=15):
        polar = np.column_stack([(h(q, qd + e) - h(q, qd - e)) / 4.0 for e in np.eye(model.n)])
        np.testing.assert_allclose(model.coriolis_matrix(q, qd), polar, rtol=0, atol=1e-11)


@pytest.mark.parametrize('build', MODELS.values(), ids=list(MODELS))
def test_property3_skew_symmetry(build):
    """x^T (dM/dt - 2 C) x = 0, dM/dt by central differences along q'."""
    model, eps = build(), 1e-6
    for q, qd, x, _ in random_states(model.n, 50, seed=16):
        mdot = (model.mass_matrix(q + eps * qd) - model.mass_matrix(q - eps * qd)) / (2 * eps)
        skew = mdot - 2.0 * model.coriolis_matrix(q, qd)
        tolerance = 1e-7 * (1.0 + np.abs(qd).max() ** 3)
        assert abs(x @ skew @ x) < tolerance * (x @ x)
        np.testing.assert_allclose(skew + skew.T, 0.0, atol=tolerance)


@pytest.mark.parametrize('build', MODELS.values(), ids=list(MODELS))
def test_mass_matrix_symmetric_positive_definite(build):
    model = build()
    for q, _, _, _ in random_states(model.n, 50, seed=17):
        mass = model.mass_matrix(q)
        np.testing.assert_array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass).min() > 0.0


@pytest.mark.parametrize('build, rank', [(two_link, 5), (puma_shoulder_elbow, 7),
                                         (puma_six, 40)], ids=list(MODELS))
def test_base_parameters_are_identifiable_and_complete(build, rank):
    """The base regressor has full column rank; Y_base theta_base = Y_full theta_full."""
    base, full = build('base'), build('full')
    assert base.p == rank and full.p == 11 * base.n
    stack = np.vstack([base.regressor(q, qd, v, a)
                       for q, qd, v, a in random_states(base.n, 3 * rank, seed=18)])
    singular = np.linalg.svd(stack, compute_uv=False)
    assert singular[-1] > 1e-6 * singular[0]
    for q, qd, v, a in random_states(base.n, 20, seed=19):
        np.testing.assert_allclose(base.regressor(q, qd, v, a) @ base.theta,
                                   full.regressor(q, qd, v, a) @ full.theta, rtol=0, atol=1e-10)


def test_base_parameters_are_the_same_in_every_build():
    first, second = puma_six(), puma_six()
    assert first.parameter_names == second.parameter_names
    np.testing.assert_array_equal(first.theta, second.theta)


def test_the_closed_forms_seven_parameters_are_the_urdfs_base():
    model = puma_shoulder_elbow()
    assert model.parameter_names == ('link2_mxR', 'link2_my', 'link2_IzzR', 'link3_mx',
                                     'link3_my', 'link3_Izz', 'joint3_armature')


def test_armature_adds_to_the_diagonal_of_m():
    with_motors, bare = puma_shoulder_elbow(), puma_shoulder_elbow(armature=())
    for q, _, _, _ in random_states(2, 10, seed=20):
        np.testing.assert_allclose(with_motors.mass_matrix(q) - bare.mass_matrix(q),
                                   np.diag(PUMA_ARMATURE), rtol=0, atol=1e-12)


def test_joint1_locked_anywhere_leaves_shoulder_and_elbow_alone():
    """Joint 1 turns about gravity's axis, so where it is locked does not matter to 2-3."""
    at_zero = puma_shoulder_elbow()
    turned = puma_shoulder_elbow(locked_positions=[1.2, 0.0, 0.0, 0.0])
    bent = puma_shoulder_elbow(locked_positions=[0.0, 0.0, 1.0, 0.0])  # joint 5 bent
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(turned.mass_matrix(q), at_zero.mass_matrix(q), atol=1e-12)
    np.testing.assert_allclose(turned.gravity_torque(q), at_zero.gravity_torque(q), atol=1e-12)
    assert np.abs(bent.gravity_torque(q) - at_zero.gravity_torque(q)).max() > 1e-3


def test_gravity_vector_is_the_parameter():
    upright, none = puma_shoulder_elbow(), puma_shoulder_elbow(gravity=(0.0, 0.0, 0.0))
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(none.gravity_torque(q), 0.0, atol=1e-15)
    flipped = puma_shoulder_elbow(gravity=(0.0, 0.0, 9.81))
    np.testing.assert_allclose(flipped.gravity_torque(q), -upright.gravity_torque(q), atol=1e-12)


def test_skeleton_follows_forward_kinematics():
    model = two_link()
    segments = model.skeleton(np.array([math.pi / 2, -math.pi / 2]))
    ends = segments[:, 1]
    # joint1 at the base, joint2 at L1 = 2 along y, the tip L2 = 1.8 further along x
    np.testing.assert_allclose(ends, [[0, 0, 0], [0, 2.0, 0], [1.8, 2.0, 0]], atol=1e-12)


def test_full_configuration_puts_locked_joints_at_their_positions():
    model = puma_shoulder_elbow(locked_positions=[0.1, 0.4, 0.5, 0.6])
    np.testing.assert_allclose(model.full_configuration([0.2, 0.3]),
                               [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])


def test_pivoted_qr_finds_the_dependent_columns():
    rng = np.random.default_rng(21)
    a = rng.normal(size=(30, 3))
    matrix = np.column_stack([a[:, 0], 2 * a[:, 0] - a[:, 1], a[:, 1], a[:, 2], np.zeros(30)])
    independent, dependent, combination = pivoted_qr_basis(matrix, 1e-9)
    assert len(independent) == 3 and len(dependent) == 2
    np.testing.assert_allclose(matrix[:, independent] @ combination, matrix[:, dependent],
                               atol=1e-12)


@pytest.mark.parametrize('options, option, words', [
    ({'joints': ['joint9']}, 'joints', "'joint9' is not a movable joint"),
    ({'joints': ['joint3', 'joint2']}, 'joints', "URDF's order"),
    ({'joints': ['joint2', 'joint3'], 'locked_positions': [0.0]}, 'locked_positions',
     'one entry per locked joint (4: joint1, joint4, joint5, joint6)'),
    ({'armature': [1.0]}, 'armature', 'one entry per controlled joint (6'),
    ({'armature': [-1.0] * 6}, 'armature', '>= 0'),
    ({'parameters': 'two_link'}, 'parameters', 'has 2 joints'),
    ({'joints': ['joint2', 'joint3'], 'parameters': 'two_link'}, 'parameters', 'not that of'),
    ({'parameters': 'nonsense'}, 'parameters', 'must be one of'),
])
def test_bad_options_name_the_option(options, option, words):
    with pytest.raises(UrdfError) as error:
        make_model('urdf', urdf=PUMA, **options)
    assert error.value.option == option and words in str(error.value)
    assert '\n' not in str(error.value)


def test_a_centre_of_mass_off_the_closed_forms_axis_is_refused():
    text = Path(TWO_LINK).read_text().replace('<origin xyz="1.2 0 0"', '<origin xyz="1.2 0.1 0"')
    with pytest.raises(UrdfError, match='not expressible'):
        make_model('urdf', urdf=text, parameters='two_link')


def test_a_broken_urdf_is_one_line():
    text = Path(TWO_LINK).read_text().replace(
        '<limit lower="-6.283185307179586" upper="6.283185307179586" effort="10000" '
        'velocity="100"/>', '', 1)
    with pytest.raises(UrdfError) as error:
        make_model('urdf', urdf=text)
    assert error.value.option == 'file' and 'does not specify limits' in str(error.value)
    assert '\n' not in str(error.value)


def test_a_continuous_joint_is_a_revolute_one_without_limits():
    text = Path(TWO_LINK).read_text().replace('type="revolute"', 'type="continuous"', 1)
    continuous, revolute = make_model('urdf', urdf=text), two_link()
    assert continuous.joint_names == revolute.joint_names
    np.testing.assert_array_equal(continuous.theta, revolute.theta)
    for q, qd, v, a in random_states(2, 5, seed=3):
        np.testing.assert_array_equal(continuous.mass_matrix(q), revolute.mass_matrix(q))
        np.testing.assert_array_equal(continuous.regressor(q, qd, v, a),
                                      revolute.regressor(q, qd, v, a))
    assert continuous.description == text  # robot_description is the URDF as written
    locked = make_model('urdf', urdf=text, joints=['joint2'], locked_positions=[0.5])
    assert locked.joint_names == ('joint2',)
