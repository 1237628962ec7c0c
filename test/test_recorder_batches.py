"""
The recorder in lockstep: steps taken whole, handed to the bag many at a time, in step order.

The recorder is fed in-process (RecorderNode(subscribe=False), as the one-process runner feeds
it) with made-up bytes in the graph's publication order, the reference a step ahead.
"""
from arm_ftc import topics
from arm_ftc.bag import read_raw
from arm_ftc.nodes.recorder import HAND_OVER_STEPS, RecorderNode
from arm_ftc.runner import graph_context, ros_arguments
from conftest import CONFIG
import pytest

PERIOD_NS = 1_000_000  # example1_proposed's control period
STEPS = 2 * HAND_OVER_STEPS + 10
# One step as the graph publishes it: the plant, the reference (the next step's), the
# controller, the filter.
ORDER = (topics.CLOCK, topics.JOINT_STATES, topics.DESIRED_JOINT_STATES, topics.FILTER_INPUT,
         topics.EFFORT_COMMANDS, topics.PARAMETER_ESTIMATES, topics.CONTROLLER_STATE,
         topics.FILTER_STATE, topics.FILTER_OUTPUT)


def message(topic, step):
    return f'{topic.name} {step}'.encode()


def publications(steps):
    """Yield (topic, step) in publication order: desired_joint_states 0 and 1 at step 0."""
    for k in range(steps):
        for topic in ORDER:
            if topic is topics.DESIRED_JOINT_STATES:
                for ahead in ((0, 1) if k == 0 else (k + 1,)):
                    if ahead < steps:
                        yield topic, ahead
            else:
                yield topic, k


@pytest.fixture
def recorder(tmp_path):
    overrides = {'duration': STEPS * PERIOD_NS / 1e9, 'recorder.output': str(tmp_path / 'bag'),
                 'wait_for_recorder': True, 'lockstep': True}
    with graph_context(ros_arguments(CONFIG / 'example1_proposed.yaml', overrides)) as context:
        node = RecorderNode(context=context, subscribe=False)
        yield node
        node.destroy_node()


def recorded(bag):
    return [(m.topic, m.log_time_ns, m.data) for m in read_raw(bag)]


def row(topic, step):
    return '/' + topic.name, step * PERIOD_NS, message(topic, step)


def test_a_whole_run_is_written_step_by_step_in_topic_order(recorder, tmp_path):
    sent = list(publications(STEPS))
    for i, (topic, step) in enumerate(sent):
        recorder.intake[topic](message(topic, step))
        if i == len(sent) - 2:
            assert not recorder.done and recorder.steps_made() == STEPS - 1
        if (topic, step) == (ORDER[-1], HAND_OVER_STEPS - 2):
            # a batch under way: whole steps are counted before they reach the bag
            assert recorder.steps_made() == HAND_OVER_STEPS - 1 and not recorder.incomplete()
    assert recorder.done and recorder.steps_made() == STEPS and not recorder.incomplete()
    recorder.finish()
    assert recorded(tmp_path / 'bag') == [row(topic, k) for k in range(STEPS)
                                          for topic in topics.TOPICS]


def test_a_run_stopped_mid_step_keeps_its_whole_steps_then_what_came_of_the_next(
        recorder, tmp_path):
    """As before the batches: the whole steps in order, then each topic's part of the rest."""
    stop = HAND_OVER_STEPS + 20  # in the second batch: the plant's messages of it came
    sent = list(publications(STEPS))
    sent = sent[:sent.index((topics.JOINT_STATES, stop)) + 1]
    for topic, step in sent:
        recorder.intake[topic](message(topic, step))
    assert recorder.incomplete() and recorder.steps_made() == stop
    assert 'nothing came on step %d on' % stop in recorder.incomplete_note()
    recorder.finish()
    rest = [(topics.CLOCK, stop), (topics.JOINT_STATES, stop),
            (topics.DESIRED_JOINT_STATES, stop)]  # sent a step ahead
    assert recorded(tmp_path / 'bag') == (
        [row(topic, k) for k in range(stop) for topic in topics.TOPICS] +
        [row(topic, k) for topic, k in rest])
