"""The middleware floor of `arm-ftc bench` carries the graph's own message pattern (no timing
is asserted: the bench prints the figures)."""
from arm_ftc import bench_split, topics
from arm_ftc.bench import _load
from arm_ftc.messages import clock_ns, codecs, JointStateCodec
import pytest

CONFIGS = ('example1_proposed', 'example2_proposed')


def test_step_pattern_is_the_topic_table():
    """Each topic is published once a step by its publisher and awaited by exactly the nodes the
    table says wait for it; the recorder's stand-in takes everything."""
    published = [(who, topic)
                  for who, _wait, answer in bench_split.STEP_PATTERN for topic in answer]
    assert sorted(t.name for _, t in published) == sorted(t.name for t in topics.TOPICS)
    for who, topic in published:
        assert who == topic.publisher, topic.name
    for topic in topics.TOPICS:
        waiting = {who for who, wait, _ in bench_split.STEP_PATTERN if topic in wait}
        assert waiting == set(topic.subscribers), topic.name
    assert set(
    bench_split.NODES) == {
        who for who,
        _,
        _ in bench_split.STEP_PATTERN} | {
            bench_split.SINK}


@pytest.mark.parametrize('config', CONFIGS)
def test_payloads_are_valid_graph_messages(config_path, config):
    model = _load(config_path(config), 1.0).model
    data = bench_split.payloads(model)
    assert set(data) == set(topics.TOPICS)
    assert clock_ns(data[topics.CLOCK]) == 0
    joint = JointStateCodec(model.joint_names)
    for topic in (topics.JOINT_STATES, topics.DESIRED_JOINT_STATES):
        stamp, position, velocity, _ = joint.decode(data[topic], topic.name)
        assert stamp == 0 and len(position) == len(velocity) == model.n
    for topic, codec in codecs(model).items():
        assert codec.decode(data[topic], topic.name).size == codec.size


def test_in_process_floor_carries_every_message_of_every_step(config_path):
    model = _load(config_path(CONFIGS[0]), 1.0).model
    steps = bench_split.WARM_UP_STEPS + 100
    result = bench_split.measure_in_process(model, steps, sink=True)
    assert result['messages'] == {t.name: steps for t in topics.TOPICS}
    assert result['steps_per_second'] > 0
    assert bench_split.measure_in_process(
    model, steps)['steps_per_second'] > 0  # as the runner records


def test_direct_run_writes_the_graphs_bag(config_path, tmp_path):
    """Our nodes called with no middleware take the graph's path exactly: the same messages,
    in the same order, at the same times, as the one-process graph over DDS."""
    from arm_ftc.bag.reader import read_raw
    from arm_ftc.runner import run_graph
    config = config_path(CONFIGS[1])
    steps, seconds = bench_split.measure_direct(config, 0.3, tmp_path / 'direct')
    assert steps == 300 and seconds > 0
    result = run_graph(config, {'duration': 0.3}, output=tmp_path / 'graph', overwrite=True)
    assert not result.fault
    direct, graph = list(read_raw(tmp_path / 'direct')), list(read_raw(tmp_path / 'graph'))
    assert len(direct) == 300 * len(topics.TOPICS)
    assert direct == graph


def test_direct_run_reports_a_fault(config_path, tmp_path):
    """A run that stops early is an error with its reason, not a figure."""
    import yaml
    given = yaml.safe_load(open(config_path(CONFIGS[0])))
    given['/**']['ros__parameters']['controller']['torque_bound'] = 1e-6
    tight = tmp_path / 'tight.yaml'
    tight.write_text(yaml.safe_dump(given))
    with pytest.raises(RuntimeError, match='direct run stopped at step 0: plant: .*torque'):
        bench_split.measure_direct(tight, 0.3, tmp_path / 'bag')
