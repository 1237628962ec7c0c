"""
The middleware floor of `arm-ftc bench` carries the graph's own message pattern.

No timing is asserted: the bench prints the figures.
"""
from arm_ftc import topics
from arm_ftc.benchmark import split
from arm_ftc.messages import clock_ns, codecs, JointStateCodec
from arm_ftc.parameters import load_config
import pytest

CONFIGS = ('example1_proposed', 'example2_proposed')


def test_step_pattern_is_the_topic_table():
    """
    Each topic is published once a step by its publisher and awaited by the nodes that read it.

    The recorder's stand-in takes everything.
    """
    published = [(who, topic) for who, _wait, answer in split.STEP_PATTERN for topic in answer]
    assert sorted(t.name for _, t in published) == sorted(t.name for t in topics.TOPICS)
    for who, topic in published:
        assert who == topic.publisher, topic.name
    for topic in topics.TOPICS:
        waiting = {who for who, wait, _ in split.STEP_PATTERN if topic in wait}
        assert waiting == set(topic.subscribers), topic.name
    assert set(split.NODES) == {who for who, _, _ in split.STEP_PATTERN} | {split.SINK}


@pytest.mark.parametrize('config', CONFIGS)
def test_payloads_are_valid_graph_messages(config_path, config):
    model = load_config(config_path(config)).model
    data = split.payloads(model)
    assert set(data) == set(topics.TOPICS)
    assert clock_ns(data[topics.CLOCK]) == 0
    joint = JointStateCodec(model.joint_names)
    for topic in (topics.JOINT_STATES, topics.DESIRED_JOINT_STATES):
        stamp, position, velocity, _ = joint.decode(data[topic], topic.name)
        assert stamp == 0 and len(position) == len(velocity) == model.n
    for topic, codec in codecs(model).items():
        assert codec.decode(data[topic], topic.name).size == codec.size


def test_in_process_floor_carries_every_message_of_every_step(config_path):
    model = load_config(config_path(CONFIGS[0])).model
    steps = split.WARM_UP_STEPS + 100
    result = split.measure_in_process(model, steps, sink=True)
    assert result['messages'] == {t.name: steps for t in topics.TOPICS}
    assert result['steps_per_second'] > 0
    assert split.measure_in_process(model, steps)['steps_per_second'] > 0  # as the runner records


def test_direct_run_writes_the_graphs_bag(config_path, tmp_path):
    """
    Our nodes called with no middleware take the graph's path exactly.

    The same messages, in the same order, at the same times, as the one-process graph.
    """
    from arm_ftc.bag.reader import read_raw
    from arm_ftc.runner import run_graph
    config = config_path(CONFIGS[1])
    steps, seconds = split.measure_direct(config, 0.1, tmp_path / 'direct')
    assert steps == 100 and seconds > 0
    result = run_graph(config, {'duration': 0.1}, output=tmp_path / 'graph', overwrite=True)
    assert not result.fault
    direct, graph = list(read_raw(tmp_path / 'direct')), list(read_raw(tmp_path / 'graph'))
    assert len(direct) == 100 * len(topics.TOPICS)
    assert direct == graph
    # without the recorder (its share is the difference), the same steps and no bag
    assert split.measure_direct(config, 0.1, tmp_path / 'none', recorder=False)[0] == 100
    assert not (tmp_path / 'none').exists()


def test_direct_run_reports_a_fault(config_path, tmp_path):
    """A run that stops early is an error with its reason, not a figure."""
    import yaml
    given = yaml.safe_load(open(config_path(CONFIGS[0])))
    given['/**']['ros__parameters']['controller']['torque_bound'] = 1e-6
    tight = tmp_path / 'tight.yaml'
    tight.write_text(yaml.safe_dump(given))
    with pytest.raises(RuntimeError, match='direct run stopped at step 0: plant: .*torque'):
        split.measure_direct(tight, 0.3, tmp_path / 'bag')
