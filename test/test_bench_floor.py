"""The middleware floor of `arm-ftc bench` carries the graph's own message pattern (no timing
is asserted: the bench prints the figures)."""
import pytest

from arm_ftc import bench_floor, topics
from arm_ftc.bench import _load
from arm_ftc.messages import JointStateCodec, clock_ns, codecs

CONFIGS = ("example1_proposed", "example2_proposed")


def test_step_pattern_is_the_topic_table():
    """Each topic is published once a step by its publisher and awaited by exactly the nodes the
    table says wait for it; the recorder's stand-in takes everything."""
    published = [(who, topic) for who, _wait, answer in bench_floor.STEP_PATTERN for topic in answer]
    assert sorted(t.name for _, t in published) == sorted(t.name for t in topics.TOPICS)
    for who, topic in published:
        assert who == topic.publisher, topic.name
    for topic in topics.TOPICS:
        waiting = {who for who, wait, _ in bench_floor.STEP_PATTERN if topic in wait}
        assert waiting == set(topic.subscribers), topic.name
    assert set(bench_floor.NODES) == {who for who, _, _ in bench_floor.STEP_PATTERN} | {bench_floor.SINK}


@pytest.mark.parametrize("config", CONFIGS)
def test_payloads_are_valid_graph_messages(config_path, config):
    model = _load(config_path(config), 1.0).model
    data = bench_floor.payloads(model)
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
    steps = bench_floor.WARM_UP_STEPS + 100
    result = bench_floor.measure_in_process(model, steps)
    assert result["messages"] == {t.name: steps for t in topics.TOPICS}
    assert result["steps_per_second"] > 0
