"""What viewers read from a URDF run's bag: robot_description, joint_states, /tf, /tf_static."""
import json
from pathlib import Path

from arm_ftc.core.models import make_model
from arm_ftc.runner import run_graph
import numpy as np
import pinocchio as pin
import pytest
from urdf_arms import gripper
import yaml

ROOT = Path(__file__).resolve().parents[1]


def gripper_run(tmp_path, duration=0.03, bag='bag'):
    """Run the gripper (a mimic finger, joint 2 locked) through the graph; return the bag."""
    urdf = tmp_path / 'gripper.urdf'
    urdf.write_text(gripper())
    model = make_model('urdf', urdf=str(urdf), joints=['joint1', 'finger1'],
                       locked_positions=[0.3])
    document = yaml.safe_load((ROOT / 'config' / 'example2_urdf_proposed.yaml').read_text())
    run = document['/**']['ros__parameters']
    run['urdf'] = {'file': str(urdf), 'joints': ['joint1', 'finger1'], 'locked_positions': [0.3],
                   'armature': [0.1, 0.1], 'parameters': 'base'}
    run['plant']['initial_position'] = [0.0, 0.01]
    run['reference'].update(amplitude=[0.5, 0.01], offset=[0.0, 0.0], phase=[0.0, 0.0])
    run['controller']['adaptation_gain'] = [0.1] * model.p
    params = tmp_path / 'gripper.yaml'
    params.write_text(yaml.safe_dump(document))
    run_graph(str(params), {'duration': duration}, output=tmp_path / bag)
    return tmp_path / bag, model


@pytest.fixture(scope='module')
def gripper_bag(tmp_path_factory):
    """One graph run of the gripper, shared by the tests that read its bag."""
    folder = tmp_path_factory.mktemp('gripper')
    bag, model = gripper_run(folder, 0.03, 'a/bag')
    return folder, bag, model


def read_bag(bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return [(c.topic, t, reader.deserialize(data, c.msgtype))
                for c, t, data in reader.messages()]


def placement(transform):
    r = transform.rotation
    t = transform.translation
    return pin.SE3(pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix(),
                   np.array([t.x, t.y, t.z]))


def test_tf_is_the_models_forward_kinematics(gripper_bag):
    _, bag, model = gripper_bag
    messages = read_bag(bag)
    topics = [topic for topic, *_ in messages]
    assert topics[:2] == ['/robot_description', '/tf_static']
    assert topics.count('/tf') == topics.count('/joint_states') == 30
    full, data = model.full_model, model.full_model.createData()
    states = [m for topic, _, m in messages if topic == '/joint_states']
    tfs = [(t, m) for topic, t, m in messages if topic == '/tf']
    assert list(states[0].name) == ['joint1', 'finger1', 'joint2', 'finger2']
    for state, (log_time, tf) in zip(states, tfs):
        q = np.array(state.position[:2])
        np.testing.assert_array_equal(state.position, model.joint_state(q, q)[0])
        assert state.position[2] == 0.3 and state.position[3] == -state.position[1] + 0.01
        stamp = state.header.stamp.sec * 10 ** 9 + state.header.stamp.nanosec
        assert log_time == stamp
        pin.framesForwardKinematics(full, data, model.full_configuration(q))
        place = {f.name: data.oMf[k] for k, f in enumerate(full.frames)
                 if f.type == pin.FrameType.BODY}
        assert [(t.header.frame_id, t.child_frame_id) for t in tf.transforms] == [
            ('base', 'link1'), ('link1', 'link2'), ('hand', 'finger1'), ('hand', 'finger2')]
        for transform in tf.transforms:
            got = placement(transform.transform)
            expected = place[transform.header.frame_id].inverse() * place[
                transform.child_frame_id]
            assert (transform.header.stamp.sec, transform.header.stamp.nanosec) == (
                state.header.stamp.sec, state.header.stamp.nanosec)
            np.testing.assert_allclose(got.translation, expected.translation, atol=1e-12)
            np.testing.assert_allclose(got.rotation, expected.rotation, atol=1e-12)
    (static,) = [m for topic, _, m in messages if topic == '/tf_static']
    assert [(t.header.frame_id, t.child_frame_id) for t in static.transforms] == [
        ('link2', 'hand')]
    np.testing.assert_allclose(placement(static.transforms[0].transform).translation,
                               [0.0, 0.0, 0.3])


def test_the_same_run_writes_the_same_bag(gripper_bag):
    folder, first, _ = gripper_bag
    second, _ = gripper_run(folder, 0.03, 'b/bag')
    assert (first / 'bag_0.mcap').read_bytes() == (second / 'bag_0.mcap').read_bytes()


def test_a_closed_form_run_has_no_tf(config_path, tmp_path):
    run_graph(config_path('example1_proposed'), {'duration': 0.01}, output=tmp_path / 'bag')
    assert not {'/tf', '/tf_static'} & {topic for topic, *_ in read_bag(tmp_path / 'bag')}


@pytest.mark.parametrize('path', ['config/foxglove/arm_ftc_layout.json'])
def test_the_foxglove_layout_shows_the_arm_and_the_signals(path):
    layout = json.loads((ROOT / path).read_text())
    panels = layout['configById']
    kinds = {key.split('!')[0] for key in panels}
    assert {'3D', 'Plot'} <= kinds
    (three_d,) = [value for key, value in panels.items() if key.startswith('3D')]
    assert any(layer.get('sourceType') == 'topic' and layer.get('topic') == '/robot_description'
               for layer in three_d['layers'].values())
    paths = [series['value'] for key, value in panels.items() if key.startswith('Plot')
             for series in value['paths']]
    assert '/joint_states.position[0]' in paths and '/desired_joint_states.position[0]' in paths
    (script,) = layout['userNodes'].values()
    output = '/studio_script/arm_ftc'
    assert f'export const output = "{output}"' in script['sourceCode']
    for topic in ('/controller/state', '/effort_controller/commands',
                  '/controller/parameter_estimates'):
        assert f'"{topic}"' in script['sourceCode']
    for field in ('ote', 'tau', 'theta_hat'):
        assert f'{output}.{field}[0]' in paths


def test_a_mimic_arm_in_the_graph_is_the_loop_to_the_bit(gripper_bag):
    from arm_ftc.analysis.run import load_run
    from arm_ftc.blocks import simulate
    from arm_ftc.parameters import load_config
    folder, bag, _ = gripper_bag
    recorded = load_run(bag)
    loop = simulate(load_config(folder / 'gripper.yaml', {'duration': 0.03}))
    for name in ('q', 'qd', 'tau', 'theta_hat'):
        np.testing.assert_array_equal(recorded[name], loop[name][:len(recorded.t)], name)
