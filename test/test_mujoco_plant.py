"""
The MuJoCo plant (core.mujoco_plant) against the model plant (core.plant): the same arm.

Open loop, one torque sequence for 2 s, RK4 with the same substeps, damping, friction loss and
armature zero: q agrees within 1e-6 rad (it agrees to ~1e-12) on the two-link arm and the
six-joint PUMA, from the shipped URDFs and against the closed forms. Then the drive (backlash,
effort limit, hard stops), the joint parameters MuJoCo adds, determinism and bad input.
"""
from pathlib import Path

from arm_ftc.core.backlash import Backlash
from arm_ftc.core.models import Puma560ShoulderElbow, TwoLinkArm
from arm_ftc.core.models.urdf import UrdfArm
from arm_ftc.core.mujoco_plant import from_mjcf, from_urdf, MujocoError, MujocoPlant
from arm_ftc.core.plant import Plant
import numpy as np
import pytest

URDF = Path(__file__).resolve().parent.parent / 'urdf'
PERIOD = 1e-3
STEPS = 2000  # 2 s
# The closed form's motor inertia G^2 Jm of the PUMA's six joints (config/puma560_six_*.yaml).
PUMA_ARMATURE = [0.784029968642, 2.324814845, 0.576873331938, 0.19079062612368,
                 0.170706291657, 0.194064505668]


def backlash(n, play=0.5):
    return Backlash(np.ones(n), np.full(n, play), np.full(n, -play))


def torques(n, scale, steps=STEPS, seed=7):
    """Return a smooth torque per joint: two sinusoids, amplitude up to `scale` N m."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None] * PERIOD
    a, f, phase = (rng.uniform(lo, hi, (2, n)) for lo, hi in ((0.3, 1.0), (0.5, 4.0), (0, 6)))
    return np.asarray(scale) * (a[0] * np.sin(f[0] * t + phase[0]) +
                                a[1] * np.sin(f[1] * t + phase[1])) / 2


def mujoco_of(arm, **options):
    """Compile the MuJoCo model of a UrdfArm, as the plant node builds it."""
    return from_urdf(arm.description, arm.joint_names, arm.locked_joints,
                     arm.model.gravity.linear, np.array(arm.model.armature), **options)


def run_both(model, physics, sequence, q0, substeps=1, **limits):
    n = model.n
    a = Plant(model, backlash(n), PERIOD, substeps, q0, **limits)
    b = MujocoPlant(model, backlash(n), PERIOD, substeps, q0, physics=physics, **limits)
    worst = 0.0
    for tau in sequence:
        psi_a, psi_b = a.step(tau), b.step(tau)
        assert np.array_equal(psi_a, psi_b)
        assert np.all(np.isfinite(b.q)) and np.all(np.isfinite(b.qd))
        worst = max(worst, float(np.abs(a.q - b.q).max()))
    return worst, a, b


def test_two_link_from_its_urdf_matches_the_model_plant():
    arm = UrdfArm(URDF / 'two_link.urdf')
    worst, a, b = run_both(arm, mujoco_of(arm), torques(2, [20.0, 8.0]), [1.35, -1.63])
    assert worst < 1e-9
    assert np.abs(a.q - [1.35, -1.63]).max() > 0.5  # it moved


def test_two_link_matches_the_closed_form():
    arm = UrdfArm(URDF / 'two_link.urdf')
    worst, _, _ = run_both(TwoLinkArm(), mujoco_of(arm), torques(2, [20.0, 8.0]), [1.35, -1.63])
    assert worst < 1e-9


@pytest.mark.parametrize('armature', [[], PUMA_ARMATURE], ids=['no armature', 'motor inertia'])
def test_six_joint_puma_matches_the_model_plant(armature):
    arm = UrdfArm(URDF / 'puma560.urdf', armature=armature)
    # Without the motors' inertia the wrist is ~1e-4 kg m^2: a tenth of a newton metre moves it.
    scale = [20.0, 40.0, 10.0, 1.0, 1.0, 1.0] if armature else [2.0, 4.0, 1.0, 0.01, 0.01, 0.01]
    q0 = [0.0, 0.3, 0.8, 1.0, 0.5, 1.0]
    worst, a, b = run_both(arm, mujoco_of(arm), torques(6, scale), q0, substeps=2)
    assert worst < 1e-6
    assert np.abs(a.q - q0).max() > 0.5


def test_puma_shoulder_elbow_matches_the_closed_form():
    # The closed form locks joints 1 and 4-6 at 0 and puts G^2 Jm on M's diagonal: MuJoCo's
    # armature on joints 2 and 3.
    arm = UrdfArm(URDF / 'puma560.urdf', joints=['joint2', 'joint3'],
                  armature=PUMA_ARMATURE[1:3])
    worst, _, _ = run_both(Puma560ShoulderElbow(), mujoco_of(arm), torques(2, [60.0, 20.0]),
                           [0.0, 2.0])
    assert worst < 1e-9


def test_locked_joints_are_welded_at_their_positions():
    locked = [0.4, -0.7, 1.1, 0.3]
    arm = UrdfArm(URDF / 'puma560.urdf', joints=['joint2', 'joint3'], locked_positions=locked,
                  armature=PUMA_ARMATURE[1:3])
    physics = mujoco_of(arm)
    assert physics.nv == 2
    worst, _, _ = run_both(arm, physics, torques(2, [60.0, 20.0]), [0.0, 2.0])
    assert worst < 1e-9


def test_the_drive_is_the_model_plants():
    """Effort limit before the backlash, psi applied, hard stops after every substep."""
    arm = UrdfArm(URDF / 'two_link.urdf')
    limits = {'effort_limit': [6.0, 3.0], 'position_lower': [1.3, -1.7],
              'position_upper': [1.4, -1.55]}
    sequence = torques(2, [20.0, 8.0], steps=1000)
    n = arm.n
    a = Plant(arm, backlash(n), PERIOD, 2, [1.35, -1.63], **limits)
    b = MujocoPlant(arm, backlash(n), PERIOD, 2, [1.35, -1.63], physics=mujoco_of(arm),
                    **limits)
    clipped = stopped = 0
    for tau in sequence:
        assert np.array_equal(a.step(tau), b.step(tau))
        assert np.array_equal(a.tau_applied, b.tau_applied)
        assert np.array_equal(a.saturated, b.saturated)
        assert np.all(b.q >= limits['position_lower']) and np.all(b.q <= limits['position_upper'])
        np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-9)
        clipped += bool(b.saturated.any())
        stopped += bool(np.any(b.q == limits['position_lower']) or
                        np.any(b.q == limits['position_upper']))
    assert clipped > 100 and stopped > 100


def test_armature_parameter_is_the_model_plants_armature():
    armature = [0.3, 0.2]
    arm = UrdfArm(URDF / 'two_link.urdf', armature=armature)
    bare = UrdfArm(URDF / 'two_link.urdf')
    sequence = torques(2, [20.0, 8.0])
    a = Plant(arm, backlash(2), PERIOD, 1, [1.35, -1.63])
    b = MujocoPlant(bare, backlash(2), PERIOD, 1, [1.35, -1.63], physics=mujoco_of(bare),
                    armature=armature)
    for tau in sequence:
        a.step(tau)
        b.step(tau)
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b.joint_parameters['armature'], armature)


def test_damping_takes_energy_and_friction_loss_holds_a_small_torque():
    arm = UrdfArm(URDF / 'two_link.urdf')  # G = 0: the energy is kinetic
    free = MujocoPlant(arm, backlash(2, 1e-9), PERIOD, 1, [0.0, 0.0], [2.0, -1.0],
                       physics=mujoco_of(arm))
    damped = MujocoPlant(arm, backlash(2, 1e-9), PERIOD, 1, [0.0, 0.0], [2.0, -1.0],
                         physics=mujoco_of(arm), damping=[5.0, 5.0])
    for _ in range(1000):
        free.step(np.zeros(2))
        damped.step(np.zeros(2))
    energy = [arm.kinetic_energy(p.q, p.qd) for p in (free, damped)]
    start = arm.kinetic_energy(np.zeros(2), np.array([2.0, -1.0]))
    assert energy[0] == pytest.approx(start, rel=1e-9)
    assert energy[1] < 0.9 * start
    held = MujocoPlant(arm, backlash(2, 1e-9), PERIOD, 1, [0.0, 0.0], physics=mujoco_of(arm),
                       frictionloss=[5.0, 5.0], integrator='implicitfast')
    for _ in range(1000):
        held.step(np.array([2.0, 1.0]))  # below the friction loss of 5 N m
    # MuJoCo's friction loss is a soft constraint: the arm creeps, by far less than it would
    # move without it (~0.5 rad in 1 s).
    assert np.abs(held.q).max() < 1e-2


@pytest.mark.parametrize('integrator', ['implicitfast', 'implicit', 'Euler'])
def test_other_integrators_converge_to_rk4(integrator):
    arm = UrdfArm(URDF / 'two_link.urdf')
    sequence = torques(2, [20.0, 8.0], steps=500)
    errors = []
    for substeps in (1, 4):
        _, a, b = run_both(arm, mujoco_of(arm), sequence, [1.35, -1.63], substeps=substeps)
        b2 = MujocoPlant(arm, backlash(2), PERIOD, substeps, [1.35, -1.63],
                         physics=mujoco_of(arm), integrator=integrator)
        for tau in sequence:
            b2.step(tau)
        errors.append(np.abs(b2.q - a.q).max())
    assert errors[0] < 1e-2 and errors[1] < errors[0] / 2  # first order: about 4 times


def test_same_inputs_same_bits():
    arm = UrdfArm(URDF / 'puma560.urdf', armature=PUMA_ARMATURE)
    runs = []
    for _ in range(2):
        plant = MujocoPlant(arm, backlash(6), PERIOD, 1, np.zeros(6), physics=mujoco_of(arm),
                            damping=np.full(6, 0.2), frictionloss=np.full(6, 0.1))
        runs.append(np.array([plant.step(tau) is not None and plant.q.copy()
                              for tau in torques(6, 10.0, steps=300)]))
    assert runs[0].tobytes() == runs[1].tobytes()


def test_an_mjcf_arm():
    mjcf = """<mujoco><worldbody><body name="link"><joint name="hinge" axis="0 0 1"
        damping="0.1" armature="0.05"/><inertial pos="0.5 0 0" mass="2" diaginertia="0.1 0.1 0.1"/>
        </body></worldbody></mujoco>"""

    class OneJoint:
        joint_names = ('hinge',)
        n, p = 1, 1

    plant = MujocoPlant(OneJoint(), backlash(1, 0.1), PERIOD, 1, [0.0], physics=from_mjcf(mjcf))
    assert {k: v.tolist() for k, v in plant.joint_parameters.items()} == {
        'damping': [0.1], 'frictionloss': [0.0], 'armature': [0.05]}
    for _ in range(100):
        plant.step(np.array([1.1]))  # psi = 1 N m on I = 0.1 + 2 * 0.25 + 0.05 = 0.65 kg m^2
    assert plant.qd[0] == pytest.approx(1.0 / 0.1 * (1 - np.exp(-0.1 / 0.65 * 0.1)), rel=1e-6)


def test_bad_input_is_named():
    arm = UrdfArm(URDF / 'two_link.urdf')
    physics = mujoco_of(arm)
    with pytest.raises(MujocoError, match='RK4, implicitfast'):
        MujocoPlant(arm, backlash(2), PERIOD, 1, [0, 0], physics=physics, integrator='rk4')
    with pytest.raises(MujocoError, match='one entry per joint'):
        MujocoPlant(arm, backlash(2), PERIOD, 1, [0, 0], physics=physics, damping=[1.0])
    with pytest.raises(MujocoError, match='>= 0'):
        MujocoPlant(arm, backlash(2), PERIOD, 1, [0, 0], physics=physics,
                    frictionloss=[1.0, -1.0])
    with pytest.raises(MujocoError, match="no joint 'elbow'"):
        MujocoPlant(TwoLinkArm(joint_names=('joint1', 'elbow')), backlash(2), PERIOD, 1,
                    [0, 0], physics=physics)
    with pytest.raises(MujocoError, match='does not control.*joint2'):
        MujocoPlant(UrdfArm(URDF / 'two_link.urdf', joints=['joint1']), backlash(1), PERIOD, 1,
                    [0], physics=physics)
    with pytest.raises(MujocoError, match='not valid XML'):
        from_urdf('<robot', ['joint1'])
    with pytest.raises(MujocoError, match='MuJoCo cannot read it'):
        from_mjcf('/nonexistent/arm.xml')


def test_a_blow_up_stops_the_run_and_leaves_no_log_file(tmp_path, monkeypatch):
    """Turn MuJoCo's instability warning into Python's; the divergence check names the joint."""
    monkeypatch.chdir(tmp_path)
    arm = UrdfArm(URDF / 'puma560.urdf')  # no armature: a wrist of ~1e-4 kg m^2
    plant = MujocoPlant(arm, backlash(6), PERIOD, 1, np.zeros(6), physics=mujoco_of(arm))
    reason = ''
    with pytest.warns(RuntimeWarning, match='MuJoCo: .*unstable'):
        for k in range(100):
            psi, reason = plant.guarded_step(k, np.full(6, 1e12), k * PERIOD, (k + 1) * PERIOD,
                                             state_bound=1e3)
            if reason:
                break
    assert reason.startswith('out-of-bounds plant state after step 0') or 'non-finite' in reason
    assert not list(tmp_path.iterdir())


def test_a_mimic_joint_is_refused_by_name():
    """Refuse a mimic joint: MuJoCo's URDF import makes it a degree of freedom of its own."""
    urdf = (URDF / 'two_link.urdf').read_text().replace(
        '<limit lower="-6.283185307179586" upper="6.283185307179586" effort="10000" '
        'velocity="100"/>\n  </joint>\n\n  <link name="link2">',
        '<limit lower="-6.283185307179586" upper="6.283185307179586" effort="10000" '
        'velocity="100"/>\n    <mimic joint="joint1"/>\n  </joint>\n\n  <link name="link2">')
    assert '<mimic' in urdf
    with pytest.raises(MujocoError, match=r'does not control \(joint2\)'):
        from_urdf(urdf, ['joint1'])
