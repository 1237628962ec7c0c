"""Revolute, continuous, prismatic and mimic joints; joint_states' names; /tf's transforms."""
from arm_ftc.core.models import make_model
from arm_ftc.messages import joint_state_bytes, joint_states_codec, MessageError
import numpy as np
import pinocchio as pin
import pytest
from urdf_arms import gripper, random_chain


def states(model, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-1.0, 1.0, model.n), rng.uniform(-2.0, 2.0, model.n),
               rng.uniform(-2.0, 2.0, model.n), rng.uniform(-5.0, 5.0, model.n))


def full_velocity(model, qd):
    """Return the whole URDF's velocity for the controlled q' (locked: 0; mimic: driven)."""
    full = model.full_model
    v = np.zeros(full.nv)
    for name, value in zip(model.state_names, model.joint_state(np.zeros(model.n), qd)[1]):
        v[full.joints[full.getJointId(name)].idx_v] = value
    return v


def check_dynamics(model, seed):
    """Y theta = M a + C v + G, q'', Property 3, and the energies of the whole URDF."""
    full, data = model.full_model, model.full_model.createData()
    full.gravity = model.model.gravity
    for q, qd, v, a in states(model, 5, seed):
        mass, coriolis = model.mass_matrix(q), model.coriolis_matrix(q, qd)
        torque = mass @ a + coriolis @ v + model.gravity_torque(q)
        np.testing.assert_allclose(model.regressor(q, qd, v, a) @ model.theta, torque,
                                   rtol=1e-9, atol=1e-9)
        # with v = q' the torque is the inverse dynamics of a: the forward dynamics returns a
        torque = mass @ a + coriolis @ qd + model.gravity_torque(q)
        np.testing.assert_allclose(model.forward_dynamics(q, qd, torque), a, rtol=1e-8,
                                   atol=1e-8)
        step = 1e-6
        dmass = (model.mass_matrix(q + step * qd) - model.mass_matrix(q - step * qd)) / (2 * step)
        skew = dmass - 2 * coriolis
        np.testing.assert_allclose(skew, -skew.T, atol=1e-6)
        # the whole URDF's kinetic and potential energy with the locked and mimic joints posed
        q_full, v_full = model.full_configuration(q), full_velocity(model, qd)
        kinetic = pin.computeKineticEnergy(full, data, q_full, v_full)
        np.testing.assert_allclose(0.5 * qd @ mass @ qd, kinetic, rtol=1e-10)  # no armature
        potential = pin.computePotentialEnergy(full, data, q_full)
        np.testing.assert_allclose(model.potential_energy(q), potential, rtol=1e-12, atol=1e-12)
        gradient = [(model.potential_energy(q + step * e) - model.potential_energy(q - step * e))
                    / (2 * step) for e in np.eye(model.n)]
        np.testing.assert_allclose(model.gravity_torque(q), gradient, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize('seed', range(6))
def test_random_chains_with_prismatic_and_continuous_joints(seed):
    model = make_model('urdf', urdf=random_chain(seed))
    assert 2 <= model.n <= 7
    assert model.state_names == model.joint_names
    check_dynamics(model, seed)


def test_a_mimic_joint_is_driven_by_its_leader():
    model = make_model('urdf', urdf=gripper(multiplier=-1.0, offset=0.01))
    assert model.joint_names == ('joint1', 'joint2', 'finger1')
    assert model.state_names == ('joint1', 'joint2', 'finger1', 'finger2')
    q, qd = np.array([0.1, 0.2, 0.03]), np.array([1.0, -1.0, 0.5])
    position, velocity = model.joint_state(q, qd)
    np.testing.assert_array_equal(position, [0.1, 0.2, 0.03, -0.03 + 0.01])
    np.testing.assert_array_equal(velocity, [1.0, -1.0, 0.5, -0.5])
    check_dynamics(model, 7)
    # both fingers' masses move with finger 1: M_33 is their sum (the axes are parallel)
    assert model.mass_matrix(q)[2, 2] == pytest.approx(0.2)


def test_a_mimic_of_a_locked_leader_is_locked_where_the_leader_puts_it():
    model = make_model('urdf', urdf=gripper(multiplier=2.0, offset=0.001),
                       joints=['joint1', 'joint2'], locked_positions=[0.02])
    assert model.state_names == ('joint1', 'joint2', 'finger1', 'finger2')
    position, velocity = model.joint_state(np.zeros(2), np.ones(2))
    np.testing.assert_allclose(position[2:], [0.02, 0.041])
    np.testing.assert_array_equal(velocity[2:], [0.0, 0.0])
    check_dynamics(model, 8)


def test_armature_with_a_mimic_joint_is_on_the_controlled_joints_only():
    plain = make_model('urdf', urdf=gripper())
    geared = make_model('urdf', urdf=gripper(), armature=[0.1, 0.2, 0.3])
    q = np.array([0.3, -0.2, 0.01])
    np.testing.assert_allclose(geared.mass_matrix(q) - plain.mass_matrix(q),
                               np.diag([0.1, 0.2, 0.3]), atol=1e-15)
    assert 'finger1_armature' in geared.full_names
    assert 'finger2_armature' not in geared.full_names


@pytest.mark.parametrize('urdf', [random_chain(3), random_chain(4), gripper()],
                         ids=['chain3', 'chain4', 'gripper'])
def test_transforms_are_pinocchios_forward_kinematics(urdf):
    model = make_model('urdf', urdf=urdf)
    full, data = model.full_model, model.full_model.createData()
    for q, *_ in states(model, 4, 5):
        values = np.array(model.transforms(model.joint_state(q, q)[0]))
        pin.framesForwardKinematics(full, data, model.full_configuration(q))
        place = {f.name: data.oMf[k] for k, f in enumerate(full.frames)
                 if f.type == pin.FrameType.BODY}
        for (parent, child), row in zip(model.tf_moving, values):
            expected = place[parent].inverse() * place[child]
            np.testing.assert_allclose(row[:3], expected.translation, atol=1e-12)
            rotation = pin.Quaternion(*row[[6, 3, 4, 5]]).toRotationMatrix()
            np.testing.assert_allclose(rotation, expected.rotation, atol=1e-12)
            assert np.linalg.norm(row[3:]) == pytest.approx(1.0, abs=1e-14)
        for parent, child, xyz, quaternion in model.tf_static:
            expected = place[parent].inverse() * place[child]
            np.testing.assert_allclose(xyz, expected.translation, atol=1e-12)
            rotation = pin.Quaternion(*quaternion[[3, 0, 1, 2]]).toRotationMatrix()
            np.testing.assert_allclose(rotation, expected.rotation, atol=1e-12)


def test_joint_states_carry_every_joint_and_the_controller_reads_its_own():
    model = make_model('urdf', urdf=gripper(), joints=['joint1', 'joint2'],
                       locked_positions=[0.02])
    codec = joint_states_codec(model)
    assert codec.names == ['joint1', 'joint2', 'finger1', 'finger2']
    q, qd = np.array([0.5, -0.5]), np.array([1.0, 2.0])
    position, velocity = model.joint_state(q, qd)
    data = codec.encode(7, position, velocity, [3.0, 4.0, np.nan, np.nan])
    stamp, q_read, qd_read, effort = codec.decode(data, 'joint_states')
    assert stamp == 7
    np.testing.assert_array_equal(q_read, q)
    np.testing.assert_array_equal(qd_read, qd)
    np.testing.assert_array_equal(effort, [3.0, 4.0])
    np.testing.assert_allclose(codec.positions(data), [0.5, -0.5, 0.02, 0.01 - 0.02])
    # another publisher's order and names (joint_state_broadcaster): taken by name
    other = joint_state_bytes(9, ['finger1', 'joint2', 'camera', 'joint1'], [0.0, 2.0, 5.0, 1.0],
                              [0.0, 4.0, 5.0, 3.0], [0.0, 6.0, 5.0, 5.0])
    stamp, q_read, qd_read, effort = codec.decode(other, 'joint_states')
    assert stamp == 9
    np.testing.assert_array_equal(q_read, [1.0, 2.0])
    np.testing.assert_array_equal(qd_read, [3.0, 4.0])
    np.testing.assert_array_equal(effort, [5.0, 6.0])
    with pytest.raises(MessageError, match='do not match'):
        codec.decode(joint_state_bytes(9, ['joint2'], [0.0], [0.0]), 'joint_states')
