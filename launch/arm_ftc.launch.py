r"""
The arm_ftc graph as separate processes: `ros2 launch arm_ftc arm_ftc.launch.py`.

Starts the plant, reference, command filter and controller nodes and, unless record:=false, the
recorder; every node reads the same parameter file. While recording, the plant waits for the
recorder to subscribe to every topic before step 0, so the bag holds the whole run.

    ros2 launch arm_ftc arm_ftc.launch.py params_file:=/path/to/example2_proposed.yaml \
        output_dir:=output/example2_proposed
    ros2 launch arm_ftc arm_ftc.launch.py record:=false
    ros2 launch arm_ftc arm_ftc.launch.py namespace:=/arm1   # one graph of several on a domain
    ros2 launch arm_ftc arm_ftc.launch.py urdf:=/abs/my_arm.urdf   # any arm, defaults derived

With urdf:=FILE every node is given model urdf and that file instead of the parameter file, and
derives every other parameter from the arm (docs/urdf.md); to change them, write them with
`arm-ftc config --urdf FILE --output my_arm.yaml` and launch params_file:=my_arm.yaml.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = 'arm_ftc'
GRAPH_NODES = ('plant', 'reference', 'command_filter', 'controller')
STARTUP_TIMEOUT = 30.0  # s the nodes wait for their peers before the first step: five Python
# processes starting at once on a loaded machine take some seconds each


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory(PACKAGE), 'config',
                                  'example1_proposed.yaml')
    params_file = LaunchConfiguration('params_file')
    record = LaunchConfiguration('record')
    output_dir = LaunchConfiguration('output_dir')
    namespace = LaunchConfiguration('namespace')
    urdf = LaunchConfiguration('urdf')

    arguments = [
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='Parameter file read by every node of the graph.'),
        DeclareLaunchArgument('record', default_value='true',
                              description='Start the recorder and make the plant wait for it.'),
        DeclareLaunchArgument('output_dir', default_value=os.path.join('output', 'launch'),
                              description='Bag directory of the recorder (recorder.output).'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of every node and topic, the clock '
                                          'included: one per graph to run several on a domain.'),
        DeclareLaunchArgument('urdf', default_value='',
                              description='A URDF (or MJCF) file: run that arm (model urdf), '
                                          'every parameter derived from it, instead of '
                                          'params_file.'),
    ]

    # wait_for_recorder follows record, for every node as run_graph does when it records: the
    # plant then waits for the recorder before step 0 (and a parameter file that sets it cannot
    # make the plant wait for a recorder that was not started), and the bag's parameter record
    # is the one `arm-ftc sim` writes.
    run = {'wait_for_recorder': ParameterValue(record, value_type=bool)}
    # Launch starts every node, so a peer that never comes is a fault: a deadline before the
    # first step (nodes started by hand wait without one), which the parameter file may change.
    startup = {'startup_timeout': STARTUP_TIMEOUT}
    arm = {'model': 'urdf', 'urdf.file': ParameterValue(urdf, value_type=str)}
    bag = {'recorder.output': ParameterValue(output_dir, value_type=str)}
    # Each node twice: from params_file unless urdf is given, from the URDF alone if it is.
    by_urdf = PythonExpression(["'", urdf, "' != ''"])
    record_by_urdf = PythonExpression(["'", record, "'.lower() == 'true' and '", urdf, "' != ''"])
    record_by_file = PythonExpression(["'", record, "'.lower() == 'true' and '", urdf, "' == ''"])
    nodes = []
    for executable in GRAPH_NODES:
        nodes.append(Node(package=PACKAGE, executable=executable, parameters=[startup, arm, run],
                          namespace=namespace, output='screen', condition=IfCondition(by_urdf)))
        nodes.append(Node(package=PACKAGE, executable=executable,
                          parameters=[startup, params_file, run], namespace=namespace,
                          output='screen', condition=UnlessCondition(by_urdf)))
    nodes.append(Node(package=PACKAGE, executable='recorder', output='screen', namespace=namespace,
                      parameters=[startup, arm, run, bag], condition=IfCondition(record_by_urdf)))
    nodes.append(Node(package=PACKAGE, executable='recorder', output='screen', namespace=namespace,
                      parameters=[startup, params_file, run, bag],
                      condition=IfCondition(record_by_file)))

    return LaunchDescription(arguments + nodes)
