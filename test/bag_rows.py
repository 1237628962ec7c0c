"""
The steps of a recorder's bag, made by hand: for test_bag_recover.py and the children it kills.

It imports only arm_ftc.bag and arm_ftc.messages, so that a child that writes a bag and is
killed starts quickly.
"""
from arm_ftc.bag import BagWriter, CONFIG_RECORD
from arm_ftc.messages import clock_message, joint_state_bytes

TOPICS = ['/clock'] + [f'/arm{i}/joint_states' for i in range(4)]
LOCKSTEP = {'parameters_yaml': '/**:\n  ros__parameters:\n    lockstep: true\n    k1: 7.0\n'}


def step_rows(k):
    """Return the messages of step k in the recorder's order: one per topic, at t = k ms."""
    t = k * 1_000_000
    return [(topic, clock_message(t) if i == 0 else
             joint_state_bytes(t, ['a', 'b'], [k, i], [0.5 * k, -i]), t)
            for i, topic in enumerate(TOPICS)]


def open_bag(directory, **options):
    """Open a BagWriter with the lockstep parameter record and the topics of `step_rows`."""
    bag = BagWriter(directory, **options)
    bag.add_metadata(CONFIG_RECORD, LOCKSTEP)
    bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    for topic in TOPICS[1:]:
        bag.add_topic(topic, 'sensor_msgs/msg/JointState')
    return bag
