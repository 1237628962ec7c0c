"""Each use of rclpy's private API (arm_ftc.nodes.rclpy_private) still works with this rclpy."""
from arm_ftc.nodes import rclpy_private
from arm_ftc.nodes.spinning import make_executor
import pytest
import rclpy
from rclpy.serialization import serialize_message
from rclpy.task import Future
from std_msgs.msg import Float64MultiArray


@pytest.fixture
def context(monkeypatch):
    """Yield an rclpy context to init, isolated from other processes on this machine."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    context = rclpy.Context()
    yield context
    if context.ok():
        rclpy.shutdown(context=context)


def test_raw_publisher_sends_the_bytes_a_raw_subscription_receives(context):
    rclpy.init(args=[], context=context)
    node = rclpy.create_node('raw_publisher_probe', context=context)
    try:
        publisher = node.create_publisher(Float64MultiArray, 'raw_probe', 10)
        received, done = [], Future()

        def on_message(data):
            received.append(data)
            done.set_result(True)

        node.create_subscription(Float64MultiArray, 'raw_probe', on_message, 10, raw=True)
        data = serialize_message(Float64MultiArray(data=[1.5, -2.25]))
        executor, _ = make_executor(context)
        executor.add_node(node)
        send = rclpy_private.raw_publisher(publisher)
        for _ in range(100):  # until the subscription has matched: publish again every 0.1 s
            send(data)
            executor.spin_until_future_complete(done, timeout_sec=0.1)
            if done.done():
                break
        executor.shutdown()
    finally:
        node.destroy_node()
    assert received, 'nothing arrived in 10 s of publishing every 0.1 s'
    assert received[0] == data


def test_parameter_overrides_lists_every_name_given_on_the_command_line(context, tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    from_file: 1.0\n    nested:\n      name: x\n')
    rclpy.init(args=['probe', '--ros-args', '--params-file', str(params), '-p', 'given:=true'],
               context=context)
    node = rclpy.create_node('overrides_probe', context=context)
    try:
        names = rclpy_private.parameter_overrides(node)
    finally:
        node.destroy_node()
    assert sorted(names) == ['from_file', 'given', 'nested.name']


def test_rcl_error_is_what_rcl_raises_for_a_bad_argument(context):
    with pytest.raises(rclpy_private.RCLError, match='parameter override rule'):
        rclpy.init(args=['probe', '--ros-args', '-p', 'no_value'], context=context)


def test_parameter_values_reads_each_value_given(context, tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    number: 1.5\n    numbers: [1.0, 2.0]\n'
                      '    empty: []\n')
    rclpy.init(args=['probe', '--ros-args', '--params-file', str(params), '-p', 'flag:=true'],
               context=context)
    node = rclpy.create_node('values_probe', context=context)
    try:
        values = rclpy_private.parameter_values(node)
    finally:
        node.destroy_node()
    assert values == {'number': 1.5, 'numbers': [1.0, 2.0], 'empty': None, 'flag': True}
    assert type(values['numbers']) is list


def test_unknown_ros_args_error_is_what_rclpy_raises_for_an_unknown_flag(context):
    with pytest.raises(rclpy_private.UnknownROSArgsError, match='--bogus'):
        rclpy.init(args=['probe', '--ros-args', '--bogus'], context=context)
