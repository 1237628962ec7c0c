"""An arm given as MJCF: Pinocchio's reading is MuJoCo's arm, `--mjcf` runs it as `--urdf` does."""
import re

from arm_ftc.cli import main
from arm_ftc.core.models.mjcf import read_mjcf
from arm_ftc.parameters import make_run_model, make_run_physics, resolve
import mujoco
import numpy as np
import pinocchio as pin
import pytest

# Four hinges in a chain: yaw about z, pitch about y, an elbow about (0, 0.6, 0.8) with its
# anchor off the body's origin and the body turned (euler), a wrist about x; inertials off
# their principal axes (quat, fullinertia), armature, damping, ranges and force ranges.
ARM = """<mujoco model="test_arm">
  <compiler angle="radian"/>
  <option gravity="0.3 0 -9.7"/>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <inertial pos="0 0 0.05" mass="2.0" diaginertia="0.02 0.02 0.01"/>
      <joint name="yaw" axis="0 0 1" range="-2.5 2.5" actuatorfrcrange="-80 80"
             armature="0.1" damping="0.5"/>
      <geom type="cylinder" size="0.05 0.05" pos="0 0 0.05"/>
      <body name="upper" pos="0 0 0.1">
        <inertial pos="0.15 0 0" quat="0.9 0.1 0.2 0.1" mass="1.5"
                  diaginertia="0.004 0.015 0.014"/>
        <joint name="pitch" axis="0 1 0" range="-1.5 1.5" actuatorfrcrange="-60 60"
               armature="0.1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
        <body name="fore" pos="0.3 0 0" euler="0.3 0 0.2">
          <inertial pos="0.12 0.01 0" mass="0.8"
                    fullinertia="0.002 0.006 0.0055 0.0001 0.0002 -0.0001"/>
          <joint name="elbow" axis="0 0.6 0.8" pos="0.01 0 0" range="-2 2"
                 actuatorfrcrange="-40 40" armature="0.05"/>
          <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.025"/>
          <body name="hand" pos="0.25 0 0">
            <inertial pos="0.03 0 0.01" mass="0.3" diaginertia="0.0004 0.0005 0.0006"/>
            <joint name="wrist" axis="1 0 0" range="-3 3" actuatorfrcrange="-10 10"
                   armature="0.02"/>
            <geom type="box" size="0.03 0.02 0.02" pos="0.03 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="pitch" kp="100"/>
  </actuator>
</mujoco>
"""
JOINTS = ('yaw', 'pitch', 'elbow', 'wrist')
RANGES = np.array([[-2.5, 2.5], [-1.5, 1.5], [-2.0, 2.0], [-3.0, 3.0]])
EFFORTS = [80.0, 60.0, 40.0, 10.0]
ARMATURE = [0.1, 0.1, 0.05, 0.02]


@pytest.fixture
def arm(tmp_path):
    path = tmp_path / 'arm.xml'
    path.write_text(ARM)
    return str(path)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def mujoco_terms(physics, q, v):
    """Return MuJoCo's M(q) and bias forces C(q, q') q' + G(q)."""
    data = mujoco.MjData(physics)
    data.qpos[:], data.qvel[:] = q, v
    mujoco.mj_forward(physics, data)
    mass = np.zeros((physics.nv, physics.nv))
    mujoco.mj_fullM(physics, data, mass)
    return mass, data.qfrc_bias.copy()


def relative(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def test_pinocchio_reads_the_arm_mujoco_steps(arm):
    """pin.buildModelFromMJCF and MuJoCo: the same M and bias forces at random states."""
    physics = mujoco.MjModel.from_xml_path(arm)
    model = pin.buildModelFromMJCF(arm)
    model.gravity = pin.Motion(np.array([0.3, 0.0, -9.7]), np.zeros(3))  # <option gravity>
    data = model.createData()
    assert tuple(model.names)[1:] == JOINTS
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(8):
        q, v = rng.uniform(RANGES[:, 0], RANGES[:, 1]), rng.uniform(-2, 2, 4)
        mass, bias = mujoco_terms(physics, q, v)
        ours = pin.crba(model, data, q)
        ours = np.triu(ours) + np.triu(ours, 1).T
        worst = max(worst, relative(ours, mass),
                    relative(pin.rnea(model, data, q, v, np.zeros(4)), bias))
    assert worst < 1e-9, worst


def test_the_controllers_model_is_mujocos_arm(arm):
    """The run's model (the URDF of Pinocchio's reading): M, C q' + G and gravity as MuJoCo's."""
    model = make_run_model({'urdf.file': arm})
    physics = mujoco.MjModel.from_xml_path(arm)
    assert model.joint_names == JOINTS and model.mjcf == arm
    np.testing.assert_array_equal(np.array(model.model.armature), ARMATURE)
    np.testing.assert_array_equal(model.model.gravity.linear, [0.3, 0.0, -9.7])
    rng = np.random.default_rng(8)
    for _ in range(8):
        q, v = rng.uniform(RANGES[:, 0], RANGES[:, 1]), rng.uniform(-2, 2, 4)
        mass, bias = mujoco_terms(physics, q, v)
        assert relative(model.mass_matrix(q), mass) < 1e-9
        ours = model.coriolis_matrix(q, v) @ v + model.gravity_torque(q)
        assert relative(ours, bias) < 1e-9
        # the regressor carries it: Y theta = M a + C v + G
        a = rng.uniform(-1, 1, 4)
        np.testing.assert_allclose(model.regressor(q, v, v, a) @ model.theta,
                                   mass @ a + bias, rtol=0, atol=1e-9 * np.abs(bias).max())
    assert "<robot name='test_arm'>" in model.description.replace('"', "'")  # a URDF


def test_defaults_come_from_the_mjcf(arm):
    """Hard stops and reference from the ranges, drive limits from actuatorfrcrange, MuJoCo."""
    config = resolve({'urdf.file': arm})
    np.testing.assert_array_equal(config['plant.position_limit_lower'], RANGES[:, 0])
    np.testing.assert_array_equal(config['plant.position_limit_upper'], RANGES[:, 1])
    np.testing.assert_array_equal(config['plant.effort_limit'], EFFORTS)
    np.testing.assert_array_equal(config['controller.effort_limit'], EFFORTS)
    np.testing.assert_allclose(config['reference.offset'], RANGES.mean(axis=1), atol=0)
    np.testing.assert_allclose(config['reference.amplitude'],
                               0.25 * 0.5 * (RANGES[:, 1] - RANGES[:, 0]))
    assert config['plant.engine'] == 'mujoco' and 'plant.engine' in config.derived
    np.testing.assert_array_equal(config['urdf.armature'], ARMATURE)  # the file's, on record
    np.testing.assert_array_equal(config['urdf.gravity'], [0.3, 0.0, -9.7])
    assert resolve({'urdf.file': arm, 'plant.engine': 'model'})['plant.engine'] == 'model'


ACTUATED = """<mujoco><compiler angle="radian"/><worldbody>
<body name="a">{body}<joint name="j1" axis="0 0 1" range="-1 1"/>
<body name="b" pos="0.3 0 0">{body}<joint name="j2" axis="0 1 0" range="-1 1"/>
<body name="c" pos="0.3 0 0">{body}<joint name="j3" axis="0 1 0" range="-1 1"
 actuatorfrcrange="-7 5"/></body></body></body></worldbody><actuator>
<motor joint="j1" gear="50" ctrlrange="-1 1"/><motor joint="j1" gear="10" forcerange="-1 1"/>
<position joint="j2" kp="100" gear="2" forcerange="-30 30"/>{more}</actuator></mujoco>"""


@pytest.mark.parametrize('more, efforts', [
    ('', [60.0, 60.0, 7.0]),  # gear * ctrlrange, summed; gear * forcerange; actuatorfrcrange
    ('<position joint="j2" kp="10"/>', None),  # a servo bounded by nothing: no drive limit
])
def test_drive_limits_from_the_actuators(more, efforts, tmp_path):
    body = '<inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.02 0.03"/>'
    path = write(tmp_path, 'arm.xml', ACTUATED.format(body=body, more=more))
    config = resolve({'urdf.file': path})
    if efforts is None:
        assert len(config['plant.effort_limit']) == 0 and 'plant.effort_limit' not in \
            config.derived
    else:
        np.testing.assert_array_equal(config['plant.effort_limit'], efforts)


def test_the_plant_steps_the_same_file(arm):
    """The MuJoCo plant: the file's damping, the model's armature and gravity, no actuators."""
    config = resolve({'urdf.file': arm, 'urdf.armature': [0.2, 0.2, 0.1, 0.1]})
    physics = make_run_physics(config, config.model)
    np.testing.assert_array_equal(physics.dof_damping, [0.5, 0, 0, 0])
    np.testing.assert_array_equal(physics.dof_armature, [0.2, 0.2, 0.1, 0.1])
    np.testing.assert_array_equal(physics.opt.gravity, [0.3, 0.0, -9.7])
    assert physics.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_ACTUATION
    # a locked joint is welded where urdf.locked_positions puts it, in both models
    locked = resolve({'urdf.file': arm, 'urdf.joints': ['yaw', 'pitch', 'elbow'],
                      'urdf.locked_positions': [0.4]})
    physics = make_run_physics(locked, locked.model)
    q, v = np.array([0.3, -0.5, 1.1]), np.array([0.2, 0.1, -0.3])
    mass, bias = mujoco_terms(physics, q, v)
    assert relative(locked.model.mass_matrix(q), mass) < 1e-9
    assert relative(locked.model.coriolis_matrix(q, v) @ v + locked.model.gravity_torque(q),
                    bias) < 1e-9


def test_loop_tracks_an_mjcf_arm(arm, capsys):
    """`arm-ftc loop --mjcf FILE`: every default derived, on the MuJoCo plant; it tracks."""
    assert main(['loop', '--mjcf', arm, '--duration', '3']) == 0
    line = capsys.readouterr().out
    final = float(re.search(r'final OTE (\S+) rad', line).group(1))
    steady = float(re.search(r'RMS OTE after \S+ s (\S+) rad', line).group(1))
    assert final < 1e-4 and steady < 1e-4, line  # about 1e-5 rad


BODY = '<inertial pos="0 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>'


def one_body(inside):
    return f'<mujoco><worldbody><body name="b">{BODY}{inside}</body></worldbody></mujoco>'


@pytest.mark.parametrize('argv, message', [
    (lambda tmp: ['--mjcf', str(tmp / 'missing.xml')], "missing.xml': no such file"),
    (lambda tmp: ['--mjcf', write(tmp, 'a.xml', 'not <xml')], 'not XML'),
    (lambda tmp: ['--mjcf', write(tmp, 'a.xml', '<robot name="r"/>')],
     'not an MJCF file (its root element is <robot>'),
    (lambda tmp: ['--mjcf', write(tmp, 'a.xml', one_body('<freejoint name="f"/>'))],
     "joint 'f' is a free joint: only hinge and slide joints can be controlled"),
    (lambda tmp: ['--mjcf', write(tmp, 'a.xml', one_body('<joint type="ball"/>'))],
     "the joint of body 'b' is a ball joint"),
    (lambda tmp: ['--mjcf', write(tmp, 'a.xml', one_body(''))], 'it has no movable joint'),
    (lambda tmp: ['--mjcf', write(tmp, 'a.xml', one_body(
        '<joint name="j1"/><joint name="j2" axis="1 0 0"/>'))],
     "body 'b' has 2 joints (j1, j2)"),
    (lambda tmp: ['--mjcf', write(tmp, 'a.xml', '<mujoco><worldbody/></mujoco>')],
     'it has no movable joint'),
    (lambda tmp: ['--mjcf', write(tmp, 'a.xml', '<mujoco><worldbody><bad/></worldbody></mujoco>')],
     'MuJoCo cannot read it'),
    (lambda tmp: ['--mjcf', write(tmp, 'a.xml', one_body('<joint name="j"/>').replace(
        '<worldbody>', '<asset><hfield name="h" nrow="2" ncol="2" size="1 1 1 0.1"/></asset>'
        '<worldbody>'))], "Pinocchio's MJCF reader cannot read it (hfields are not supported"),
])
def test_bad_mjcf_is_one_line(argv, message, tmp_path, capfd):
    """What MuJoCo or Pinocchio would print from C++ is in capfd's lines too."""
    assert main(['loop', *argv(tmp_path), '--duration', '0.01']) == 2
    out, err = capfd.readouterr()
    assert out == '', out
    assert len(err.strip().splitlines()) == 1 and message in err and 'Traceback' not in err, err


def test_urdf_and_mjcf_exclude_each_other(arm, capsys):
    with pytest.raises(SystemExit) as stop:
        main(['loop', '--mjcf', arm, '--urdf', arm])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1
    assert 'not allowed with argument --mjcf' in err


def test_config_writes_what_an_mjcf_run_derived(arm, tmp_path, capsys):
    """`config --mjcf` writes the armature, gravity and engine it derived; the file runs alike."""
    out = tmp_path / 'arm.yaml'
    assert main(['config', '--mjcf', arm, '--output', str(out)]) == 0
    text = out.read_text()
    assert 'engine: "mujoco"' in text and 'armature: [0.1, 0.1, 0.05, 0.02]' in text
    assert 'gravity: [0.3, 0.0, -9.7]' in text
    from arm_ftc.parameters import load_config
    again = load_config(str(out))
    direct = resolve({'urdf.file': arm})
    for name in ('plant.engine', 'controller.k2', 'plant.effort_limit', 'urdf.armature'):
        np.testing.assert_array_equal(again[name], direct[name])


def test_read_mjcf_refuses_readings_that_differ(arm, monkeypatch):
    """A file Pinocchio's reader takes otherwise than MuJoCo is refused, not run."""
    from arm_ftc.core.models import mjcf
    real = mjcf._pinocchio_model

    def heavier(path):
        model = real(path)
        model.inertias[2] = pin.Inertia(2.0 * model.inertias[2].mass, model.inertias[2].lever,
                                        model.inertias[2].inertia)
        return model
    monkeypatch.setattr(mjcf, '_pinocchio_model', heavier)
    with pytest.raises(mjcf.MjcfError, match='readings are not the same arm'):
        read_mjcf(arm)


def test_the_graph_runs_an_mjcf_arm_as_the_loop_does(arm, tmp_path):
    """The node graph, to the bit; its bag carries the URDF of the arm and re-runs it alone."""
    from arm_ftc.analysis.report import format_run, load
    from arm_ftc.analysis.run import load_run, run_parameters
    from arm_ftc.blocks import simulate
    from arm_ftc.core.closed_loop import SIGNALS
    from arm_ftc.runner import run_graph
    from rosbags.highlevel import AnyReader
    result = run_graph(None, {'model': 'urdf', 'urdf.file': arm, 'duration': 0.2},
                       output=tmp_path / 'bag')
    assert not result.fault and result.steps == 200
    parameters = run_parameters(tmp_path / 'bag')
    assert parameters['plant.engine'] == 'mujoco'
    assert list(parameters['urdf.armature']) == ARMATURE  # on record, as the run took it
    metrics = load(tmp_path / 'bag').metrics
    assert 'plant engine mujoco RK4,' in format_run(metrics).splitlines()[0]
    recorded, oracle = load_run(tmp_path / 'bag'), simulate(resolve(parameters))
    for signal, _ in SIGNALS:
        graph, loop = recorded[signal], oracle[signal]
        if signal == 'psi':  # the bag holds psi_k in the next step's joint_states
            graph, loop = graph[:-1], loop[:-1]
        np.testing.assert_array_equal(graph, loop, err_msg=signal)
    with AnyReader([tmp_path / 'bag']) as reader:
        (connection,) = [c for c in reader.connections if c.topic == '/robot_description']
        (_, _, raw), = reader.messages(connections=[connection])
        description = reader.deserialize(raw, connection.msgtype).data
    assert description == make_run_model({'urdf.file': arm}).description
