"""The graph with model urdf: the closed loop to the bit, the URDF in the bag, the arm drawn."""
from pathlib import Path
import time

from arm_ftc import topics
from arm_ftc.analysis.report import report
from arm_ftc.analysis.run import load_run, run_parameters
from arm_ftc.bag.reader import bag_topics, read_raw
from arm_ftc.blocks import simulate
from arm_ftc.parameters import load_parameter_file, resolve
from arm_ftc.runner import run_graph
from conftest import assert_signals_equal, mcap_bytes
import numpy as np
from PIL import Image
import pytest

ROOT = Path(__file__).resolve().parents[1]
DESCRIPTION = '/' + topics.ROBOT_DESCRIPTION.name


@pytest.mark.parametrize('name, duration', [('example1_urdf_proposed', 1.0),
                                            ('example2_urdf_baseline_case3', 1.0),
                                            ('puma560_six_proposed', 0.5)])
def test_urdf_graph_equals_closed_loop_to_the_bit(name, duration, config_path, tmp_path):
    result = run_graph(config_path(name), {'duration': duration}, output=tmp_path / 'bag')
    steps = round(duration * 1000)
    assert not result.fault and result.steps == steps
    recorded = load_run(tmp_path / 'bag')
    oracle = simulate(resolve(run_parameters(tmp_path / 'bag')))
    assert len(recorded.t) == len(oracle.t) == steps
    assert_signals_equal(recorded, oracle)


def test_the_bag_holds_the_urdf_before_step_0(config_path, tmp_path):
    run_graph(config_path('example2_urdf_proposed'), {'duration': 0.05}, output=tmp_path / 'bag')
    first = next(read_raw(tmp_path / 'bag'))
    assert (first.topic, first.type_name, first.log_time_ns) == (
        DESCRIPTION, 'std_msgs/msg/String', 0)
    messages = [m for m in read_raw(tmp_path / 'bag') if m.topic == DESCRIPTION]
    assert len(messages) == 1
    urdf = (ROOT / 'urdf' / 'puma560.urdf').read_text()
    from arm_ftc.bag.reader import read_bag
    assert next(read_bag(tmp_path / 'bag', [DESCRIPTION])).message.data == urdf
    counts = {name: info['message_count'] for name, info in bag_topics(tmp_path / 'bag').items()}
    assert counts == {DESCRIPTION: 1, **{'/' + t.name.lstrip('/'): 50 for t in topics.TOPICS},
                      '/tf': 50, '/tf_static': 1}


def test_a_closed_form_run_has_no_robot_description(config_path, tmp_path):
    run_graph(config_path('example1_proposed'), {'duration': 0.02}, output=tmp_path / 'bag')
    assert DESCRIPTION not in bag_topics(tmp_path / 'bag')


PLACEMENTS = (('in_process', 'in_process'), ('dds', 'in_process'), ('dds', 'dds'))


def test_every_placement_writes_the_same_urdf_bag(config_path, tmp_path):
    for transport, recording in PLACEMENTS:
        result = run_graph(config_path('puma560_six_proposed'), {'duration': 0.05},
                           output=tmp_path / f'{transport}_{recording}' / 'bag',
                           transport=transport, recording=recording)
        assert not result.fault and result.steps == 50
    assert len({mcap_bytes(tmp_path / f'{t}_{r}' / 'bag') for t, r in PLACEMENTS}) == 1


def test_a_late_reader_gets_the_urdf(config_path):
    """
    Deliver robot_description to a reader that subscribes after it was published.

    The topic is transient local, as robot_state_publisher's: the plant serves it from start-up,
    before any peer, so a reader made after the plant gets it (here, with the plant waiting
    for its peers, no step run: the delivery does not race the run's end).
    """
    from arm_ftc.nodes.plant import PlantNode
    from arm_ftc.runner import graph_context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String
    got = []
    with graph_context(['--params-file', config_path('example1_urdf_proposed')]) as context:
        plant = PlantNode(context=context)
        reader = Node('late_reader', context=context)
        reader.create_subscription(String, topics.ROBOT_DESCRIPTION.name,
                                   lambda message: got.append(message.data), topics.LATCHED_QOS)
        executor = SingleThreadedExecutor(context=context)
        for node in (plant, reader):
            executor.add_node(node)
        deadline = time.monotonic() + 60.0  # generous: ends as soon as it came
        try:
            while not got and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.shutdown()
            reader.destroy_node()
            plant.destroy_node()
    assert got == [(ROOT / 'urdf' / 'two_link.urdf').read_text()]


def test_report_draws_the_arm(config_path, tmp_path):
    run_graph(config_path('example1_urdf_proposed'), {'duration': 0.02}, output=tmp_path / 'bag')
    run, paths = report(tmp_path / 'bag', tmp_path / 'figures')
    assert run.model.joint_names == ('joint1', 'joint2')
    assert paths['arm'].is_file() and paths['arm_animation'].is_file()
    with Image.open(paths['arm_animation']) as gif:
        assert gif.format == 'GIF' and gif.n_frames == 20  # one a step, up to 100
    with Image.open(paths['arm']) as snapshots:
        assert snapshots.size[0] > 600


def test_a_spatial_arm_is_drawn_in_3d(tmp_path):
    """The six-joint PUMA moves out of every plane: its view is 3D, its frames differ."""
    from arm_ftc.analysis.arm import animation, ArmView, snapshot_figure
    from arm_ftc.core.closed_loop import Trajectory
    model = resolve(load_parameter_file(ROOT / 'config' / 'puma560_six_proposed.yaml')).model
    t = np.linspace(0.0, 1.0, 11)
    q = np.outer(np.sin(t), np.ones(6))
    trajectory = Trajectory(t, {'q': q, 'xd': q + 0.05})
    assert not ArmView(model, q, q + 0.05).planar
    snapshot_figure(trajectory, model, tmp_path / 'arm.png', snapshots=2)
    animation(trajectory, model, tmp_path / 'arm.gif', frames=5)
    with Image.open(tmp_path / 'arm.gif') as gif:
        frames = []
        for index in range(gif.n_frames):
            gif.seek(index)
            frames.append(np.asarray(gif.convert('RGB')))
    assert len(frames) == 5 and not np.array_equal(frames[0], frames[-1])


def test_robot_description_is_served_from_start_up(config_path):
    """A plant waiting for its peers already serves the URDF, as robot_state_publisher does."""
    from arm_ftc.nodes.plant import PlantNode
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String
    params = config_path('example1_urdf_proposed')
    context = rclpy.Context()
    rclpy.init(args=['plant', '--ros-args', '--params-file', params,
                     '-r', '__ns:=/startup_probe'], context=context)
    got = []
    try:
        plant = PlantNode(context=context)
        reader = Node('reader', namespace='/startup_probe', context=context)
        reader.create_subscription(String, topics.ROBOT_DESCRIPTION.name,
                                   lambda message: got.append(message.data), topics.LATCHED_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(reader)
        for _ in range(100):
            executor.spin_once(timeout_sec=0.05)
            if got:
                break
        assert not plant.started  # no peer yet: step 0 is not published
        assert got == [(ROOT / 'urdf' / 'two_link.urdf').read_text()]
        executor.shutdown()
        reader.destroy_node()
        plant.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_a_node_given_no_urdf_file_takes_the_plants_robot_description(config_path, tmp_path):
    """As ros2_control's controller manager: the arm is set in one place, the plant's file."""
    from arm_ftc.nodes.controller import ControllerNode
    from arm_ftc.nodes.plant import PlantNode
    import rclpy
    import yaml
    document = yaml.safe_load(Path(config_path('example1_urdf_proposed')).read_text())
    del document['/**']['ros__parameters']['urdf']['file']
    bare = tmp_path / 'no_urdf_file.yaml'
    bare.write_text(yaml.safe_dump(document))
    contexts = [rclpy.Context(), rclpy.Context()]
    rclpy.init(args=['plant', '--ros-args', '--params-file', config_path('example1_urdf_proposed'),
                     '-r', '__ns:=/description_probe'], context=contexts[0])
    rclpy.init(args=['controller', '--ros-args', '--params-file', str(bare),
                     '-r', '__ns:=/description_probe'], context=contexts[1])
    try:
        plant = PlantNode(context=contexts[0])
        controller = ControllerNode(context=contexts[1])
        assert controller.config.model.description == plant.config.model.description
        assert controller.config.model.joint_names == ('joint1', 'joint2')
        controller.destroy_node()
        plant.destroy_node()
    finally:
        for context in contexts:
            rclpy.shutdown(context=context)


def test_no_urdf_file_and_no_plant_is_one_line(config_path, tmp_path):
    from arm_ftc.nodes.controller import ControllerNode
    from arm_ftc.parameters import ConfigError
    import rclpy
    import yaml
    document = yaml.safe_load(Path(config_path('example1_urdf_proposed')).read_text())
    del document['/**']['ros__parameters']['urdf']['file']
    document['/**']['ros__parameters']['peer_timeout'] = 0.2
    bare = tmp_path / 'no_urdf_file.yaml'
    bare.write_text(yaml.safe_dump(document))
    context = rclpy.Context()
    rclpy.init(args=['controller', '--ros-args', '--params-file', str(bare),
                     '-r', '__ns:=/no_plant_probe'], context=context)
    try:
        with pytest.raises(ConfigError) as error:
            ControllerNode(context=context)
        assert str(error.value) == (
            "parameter 'urdf.file' = '': not given, and no robot_description came in 0.4 s "
            '(start the plant with urdf.file, or give this node urdf.file)')
    finally:
        rclpy.shutdown(context=context)
