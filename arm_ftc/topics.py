"""
The graph's public interface: every topic, its type, who publishes it and who waits for it.

Names are relative so that a namespace or a remap moves the whole graph, as ROS users expect;
`/effort_controller/commands` and `/joint_states` follow ros2_control's forward effort command
controller and joint state broadcaster. The clock is relative too: in the root namespace it is
/clock, where nodes with use_sim_time listen, and a graph in a namespace keeps its time there
(/arm1/clock), so that several graphs on one ROS domain never hear each other's time. The
nodes resolve every name as rcl does, remap rules included (GraphNode.resolved), so `-r
/clock:=/arm1/clock` moves the clock of a graph in the root namespace.
"""
from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


@dataclass(frozen=True)
class Topic:
    """One topic: name, type, publisher, the nodes that wait for it, and what it carries."""

    name: str
    type_name: str  # as in a bag: pkg/msg/Type
    publisher: str
    subscribers: tuple  # nodes of the graph that need it (the recorder takes all)
    content: str


CLOCK = Topic(
    'clock', 'rosgraph_msgs/msg/Clock', 'plant', ('reference',),
    'Simulation time t_k = k h, one message per step (/clock in the root namespace).')
JOINT_STATES = Topic(
    'joint_states', 'sensor_msgs/msg/JointState', 'plant', ('controller',),
    "q, q', effort = psi (the torque after backlash applied over the last period); a URDF "
    "arm's locked and mimic joints follow, at their positions, effort NaN.")
DESIRED_JOINT_STATES = Topic(
    'desired_joint_states', 'sensor_msgs/msg/JointState', 'reference', ('controller',),
    "position xd, velocity xd' (step k+1's answers step k's clock).")
FILTER_INPUT = Topic(
    'command_filter/input', 'std_msgs/msg/Float64MultiArray', 'controller', ('command_filter',),
    'alpha1, the virtual control (n values).')
FILTER_OUTPUT = Topic(
    'command_filter/output', 'std_msgs/msg/Float64MultiArray', 'command_filter', (),
    "x2c then x2c' of the step (2n values).")
FILTER_STATE = Topic(
    'command_filter/state', 'std_msgs/msg/Float64MultiArray', 'command_filter', ('controller',),
    'phi1 then phi2 at t_k+1, integrated with alpha1_k held (2n values).')
EFFORT_COMMANDS = Topic(
    'effort_controller/commands', 'std_msgs/msg/Float64MultiArray', 'controller', ('plant',),
    'tau, the commanded joint torque (n values).')
PARAMETER_ESTIMATES = Topic(
    'controller/parameter_estimates', 'std_msgs/msg/Float64MultiArray', 'controller', (),
    "theta^ used for this step's torque (p values).")
CONTROLLER_STATE = Topic(
    'controller/state', 'std_msgs/msg/Float64MultiArray', 'controller', (),
    'x1~, v1, v2, xi1 (4n values).')

TOPICS = (CLOCK, JOINT_STATES, DESIRED_JOINT_STATES, FILTER_INPUT, FILTER_OUTPUT, FILTER_STATE,
          EFFORT_COMMANDS, PARAMETER_ESTIMATES, CONTROLLER_STATE)

# Each node's answer to its input, one message per message: free-running, the input messages a
# node did not answer are the steps it skipped (reported at the end of the run).
ANSWERS = {'reference': (CLOCK, DESIRED_JOINT_STATES),
           'controller': (JOINT_STATES, EFFORT_COMMANDS),
           'command_filter': (FILTER_INPUT, FILTER_STATE)}

# Published once, when the plant starts, not per step (so not in TOPICS, which every node and
# the recorder step through): the arm's URDF, as robot_state_publisher publishes it.
ROBOT_DESCRIPTION = Topic('robot_description', 'std_msgs/msg/String', 'plant', (),
                          'The URDF of a model urdf run, once, transient local (as '
                          'robot_state_publisher); the recorder writes it before step 0.')
LATCHED_TOPICS = (ROBOT_DESCRIPTION,)


# Written by the recorder beside joint_states for a URDF arm, not published by the graph: each
# movable joint's transform from the model's forward kinematics at every step, and the fixed
# joints' once, as robot_state_publisher would publish them (tf2's absolute names), so that a
# bag opens posed in a viewer.
TF = Topic('/tf', 'tf2_msgs/msg/TFMessage', 'recorder', (),
           "Each movable joint's transform (parent link to child link) at every step.")
TF_STATIC = Topic('/tf_static', 'tf2_msgs/msg/TFMessage', 'recorder', (),
                  "The fixed joints' transforms, once, before step 0.")


def latched_topics(model):
    """Return the topics published once in a run of `model`: robot_description for a URDF."""
    return (ROBOT_DESCRIPTION,) if getattr(model, 'description', None) else ()


# Reliable so no step is dropped; KEEP_ALL so a slow reader (the recorder) applies back-pressure
# instead of losing samples; volatile because the plant starts only once every reader is matched,
# and transient-local history would grow for the whole run. In lockstep at most one message per
# topic is in flight, so the queues stay short and order per topic is the publication order.
GRAPH_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# robot_state_publisher's: the last message kept for readers that join later (rviz).
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


# tf2_ros's: /tf keeps the last 100, /tf_static the last one for readers that join later.
TF_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = LATCHED_QOS


def markdown_table():
    """Return the README's topic table, generated from the topic tables so that it cannot drift."""
    lines = ['| topic | type | publisher | waits for it | content |',
             '| --- | --- | --- | --- | --- |']
    for t in TOPICS + LATCHED_TOPICS:
        waiting = ', '.join(t.subscribers) or '(recorder)'
        lines.append(f'| `{t.name}` | `{t.type_name}` | {t.publisher} | {waiting} | {t.content} |')
    return '\n'.join(lines)
