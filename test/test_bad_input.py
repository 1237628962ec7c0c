"""
Bad input, one test per class of failure: each is refused with exit status 2 and one exact line.

The corpus test at the end runs every entry point (arm-ftc and its subcommands, sim, report and
each node executable) over a corpus of bad inputs, through the console scripts' own wrapper
(arm_ftc.entry) in this process, with file descriptors 1 and 2 captured, and checks exit status
2, one line on stderr, no traceback, nothing written and nothing left behind (threads, signal
handlers, a ROS context, the environment). The node cases fail before ROS starts, so no case
waits for a peer. test_cli runs console scripts as processes of their own.
"""
import json
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import textwrap
import tracemalloc

from arm_ftc.nodes.rclpy_private import parameter_values
from arm_ftc.parameters import (
    ConfigError,
    GraphParameters,
    load_config,
    load_parameter_file,
    MAX_SUBSTEPS,
    scalar_value,
    to_parameter_file,
)
from conftest import CONFIG, subprocess_env
import pytest
from run_entry_points import run_script as main_of  # (status, stdout, stderr lines)

EXAMPLE = CONFIG / 'example1_proposed.yaml'
GOOD = EXAMPLE.read_text()
Q0_LINE = ('      initial_position: [1.350884841043611, -1.6336281798666925]   '
           "# (0.43 pi, -0.52 pi), the paper's\n")


def write(folder, name, data):
    path = Path(folder) / name
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data)
    return str(path)


def variant(folder, old, new, name='variant.yaml'):
    assert GOOD.count(old) == 1, old
    return write(folder, name, GOOD.replace(old, new))


def refused(path, overrides=None):
    """Return the one line load_config refuses `path` with."""
    with pytest.raises(ConfigError) as info:
        load_config(path, overrides)
    return str(info.value)


def alias_bomb():
    """Return the billion laughs: nine levels of nine aliases, 9^9 strings once expanded."""
    lines = ['a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for previous, name in zip('abcdefgh', 'bcdefghi'):
        lines.append(f'{name}: &{name} [' + ', '.join([f'*{previous}'] * 9) + ']')
    return '\n'.join(lines) + '\n'


# -- files that cannot be read -----------------------------------------------------------------

def test_missing_file_and_directory(tmp_path):
    assert refused(tmp_path / 'no.yaml') == f"parameter file '{tmp_path}/no.yaml' does not exist"
    assert refused(tmp_path) == f"parameter file '{tmp_path}' is a directory, not a file"


@pytest.mark.skipif(os.geteuid() == 0, reason='root reads a file without read permission')
def test_file_without_read_permission(tmp_path):
    path = write(tmp_path, 'secret.yaml', GOOD)
    os.chmod(path, 0)
    assert refused(path) == f"parameter file '{path}' cannot be read: permission denied"


@pytest.mark.skipif(not Path('/proc/self/mem').exists(), reason='needs Linux /proc')
def test_file_that_fails_to_read():
    assert refused('/proc/self/mem') == (
        "parameter file '/proc/self/mem' cannot be read: Input/output error")


def test_random_bytes_and_other_encodings(tmp_path):
    noise = write(tmp_path, 'noise.yaml', random.Random(0).randbytes(4096))
    assert refused(noise) == f"parameter file '{noise}' is not UTF-8 text (byte 0xcd at offset 0)"
    latin = write(tmp_path, 'latin.yaml', GOOD.replace('two_link', 'two_link  # caf\xe9')
                  .encode('latin-1'))
    offset = GOOD.index('two_link') + len('two_link  # caf')
    assert refused(latin) == (
        f"parameter file '{latin}' is not UTF-8 text (byte 0xe9 at offset {offset})")
    control = write(tmp_path, 'control.yaml', '/**:\n  ros__parameters:\n    model: two\x07\n')
    assert refused(control) == (f"parameter file '{control}' is not valid YAML: a character "
                                'YAML does not allow (#x7)')


def test_file_larger_than_a_parameter_file(tmp_path):
    path = write(tmp_path, 'large.yaml', '#' * (2 << 20))
    assert refused(path) == f"parameter file '{path}' is larger than 1 MiB: not a parameter file"


# -- YAML that would exhaust the loader --------------------------------------------------------

@pytest.mark.parametrize('value', ['[' * 3000 + ']' * 3000, '{a: ' * 3000 + '1' + '}' * 3000])
def test_yaml_nested_3000_deep(tmp_path, value):
    path = write(tmp_path, 'deep.yaml', f'/**:\n  ros__parameters:\n    x: {value}\n')
    assert refused(path) == f"parameter file '{path}' nests deeper than 32 levels at line 3"


def test_alias_bomb_is_refused_before_it_is_expanded(tmp_path):
    path = write(tmp_path, 'bomb.yaml', alias_bomb())
    tracemalloc.start()
    try:
        message = refused(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert message == (f"parameter file '{path}' uses a YAML anchor or alias (&name, *name) at "
                       'line 1: ROS does not read them; write the values out')
    assert peak < 5e6, peak  # what reading the file takes; expanded it would be gigabytes


def test_anchor_in_a_parameter_file(tmp_path):
    path = variant(tmp_path, '      r1: [30.0, 30.0]\n      r2: [30.0, 30.0]\n',
                   '      r1: &gain [30.0, 30.0]\n      r2: *gain\n')
    line = GOOD[:GOOD.index('      r1:')].count('\n') + 1
    assert refused(path) == (f"parameter file '{path}' uses a YAML anchor or alias "
                             f'(&name, *name) at line {line}: ROS does not read them; write '
                             'the values out')


# -- wrong acceptances -------------------------------------------------------------------------

def test_duplicate_key_is_refused(tmp_path):
    path = variant(tmp_path, '      k1: 10.0\n', '      k1: -5.0\n      k1: 10.0\n')
    line = GOOD[:GOOD.index('      k1:')].count('\n') + 1
    assert refused(path) == (f"parameter file '{path}' gives 'k1' twice, at lines {line} and "
                             f'{line + 1}: ROS would keep only the last; remove one')


def test_duplicate_name_through_nesting_is_refused(tmp_path):
    path = write(tmp_path, 'dotted.yaml', GOOD + '    controller.k1: 12.0\n')
    assert refused(path) == (f"parameter file '{path}': section '/**' gives 'controller.k1' "
                             'twice')


def test_duration_that_is_not_a_whole_number_of_periods(tmp_path):
    assert refused(EXAMPLE, {'duration': 0.2005}) == (
        "parameter 'duration' = 0.2005: must be a whole number of control periods (0.001 s): "
        '0.2 s (200 steps) or 0.201 s (201 steps)')
    assert load_config(EXAMPLE, {'duration': 0.201}).steps == 201


@pytest.mark.parametrize('name', ['plant.substeps', 'command_filter.substeps',
                                  'controller.substeps'])
def test_every_count_has_an_upper_bound(name):
    assert refused(EXAMPLE, {name: 1_000_000_000}) == (
        f"parameter '{name}' = 1000000000: must be at most {MAX_SUBSTEPS}")
    assert load_config(EXAMPLE, {name: MAX_SUBSTEPS})[name] == MAX_SUBSTEPS


def test_absurd_durations_are_refused_before_anything_is_allocated():
    assert refused(EXAMPLE, {'duration': 1e12}) == (
        "parameter 'duration' = 1000000000000.0: 1e+15 steps of 0.001 s; a run has at most "
        '1e+09 steps (duration <= 1e+06 s)')
    status, _, err = main_of('arm-ftc', 'loop', '--params-file', str(EXAMPLE),
                             '--duration', '100000')
    assert (status, err) == (2, [
        "arm-ftc loop: parameter 'duration' = 100000.0: the loop keeps every step in memory, "
        '23.8 GiB for 100000000 steps, at most 2 GiB (duration <= 8388.61 s); sim streams a '
        'longer run to a bag'])


def test_rcl_drops_a_string_override_of_a_number_and_the_node_refuses_it():
    """
    Refuse `-p controller.k1:=abc` over the file's `k1: 10.0`, which rcl drops.

    rcl's parser keeps 10.0 silently (rcl_yaml_param_parser does not replace a double with a
    string); the graph model reads the rule as rcl's arguments give it and refuses it before ROS
    starts.
    """
    status, _, err = main_of('controller', '--ros-args', '--params-file', str(EXAMPLE),
                             '-p', 'controller.k1:=abc')
    assert (status, err) == (2, ["controller: parameter 'controller.k1' = 'abc': must be a "
                                 'number'])


def test_rcl_keeps_an_earlier_value_of_another_type(tmp_path, monkeypatch):
    """
    Refuse `-p duration:=0.5` over a file's `duration: 20`, which rcl ignores.

    rcl keeps one variant per parameter that a later value of another type does not clear, and
    rclpy reads its first field set: an integer before a double, a double before a string.
    """
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    import rclpy
    from rclpy.node import Node
    path = variant(tmp_path, 'duration: 20.0', 'duration: 20')
    context = rclpy.Context()
    rclpy.init(args=['test', '--ros-args', '--params-file', path, '-p', 'duration:=0.5'],
               context=context)
    try:
        node = Node('plant', context=context)
        assert parameter_values(node)['duration'] == 20  # what rcl gives the node
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    for script, prefix in (('plant', 'plant'), ('sim', 'arm-ftc sim')):
        status, _, err = main_of(script, '--ros-args', '--params-file', path,
                                 '-p', 'duration:=0.5')
        assert (status, err) == (2, [
            f"{prefix}: -p duration:=0.5 does not replace duration = 20 of section '/**' of "
            f'{path!r} for rcl, which keeps the earlier integer over a later double: write both '
            'as doubles'])


def test_a_value_rcl_changed_is_refused_by_the_node(monkeypatch):
    """The last guard: what rcl gave a node must be what the graph model says it reads."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    import rclpy
    from arm_ftc.nodes.controller import ControllerNode
    from rclpy.parameter import Parameter
    context = rclpy.Context()
    rclpy.init(args=['test', '--ros-args', '--params-file', str(EXAMPLE)], context=context)
    try:
        graph = GraphParameters(['--params-file', str(EXAMPLE), '-p', 'controller.k1:=12.0'])
        with pytest.raises(ConfigError) as info:
            ControllerNode(context=context, graph=graph,
                           parameter_overrides=[Parameter('controller.k1', value=10.0)])
    finally:
        rclpy.shutdown(context=context)
    assert str(info.value) == ("parameter 'controller.k1': rcl gave the node 10.0, but "
                               '-p controller.k1:=12.0 sets 12.0')


# -- ROS parameter files as ROS users write them -----------------------------------------------

def sections_file(folder, move=None):
    """example1 with each node's parameters in its own section; `move` = (name, to node)."""
    from copy import deepcopy
    import yaml
    shared = yaml.safe_load(GOOD)['/**']['ros__parameters']
    document = {'/**': {'ros__parameters': {
        k: shared[k] for k in ('model', 'control_period', 'duration')}}}
    for node in ('plant', 'reference', 'command_filter', 'controller'):
        document[node] = {'ros__parameters': {node: deepcopy(shared[node])}}
    document['controller']['ros__parameters']['command_filter'] = deepcopy(
        shared['command_filter'])
    if move is not None:
        name, node = move
        section, leaf = name.split('.', 1)
        value = document[section]['ros__parameters'][section].pop(leaf)
        document[node]['ros__parameters'].setdefault(section, {})[leaf] = value
    return write(folder, 'sections.yaml', yaml.safe_dump(document, sort_keys=False))


def test_node_sections_are_read_as_rcl_reads_them(tmp_path):
    path = sections_file(tmp_path)
    assert to_parameter_file(load_config(path)) == to_parameter_file(load_config(EXAMPLE))
    graph = GraphParameters(['--params-file', path])
    assert 'plant.initial_position' in graph.view('plant')
    assert 'plant.initial_position' not in graph.view('controller')
    assert 'controller.k1' not in graph.view('plant')


def test_each_node_reads_its_section_in_the_one_process_graph(tmp_path):
    """The runner's nodes read a sectioned file themselves (rcl), and run as the loop does."""
    from arm_ftc.blocks import simulate
    from arm_ftc.runner import run_graph
    import numpy as np
    result = run_graph(sections_file(tmp_path), {'duration': 0.05}, output=tmp_path / 'bag')
    assert result.fault == '' and result.steps == 50
    loop = simulate(load_config(EXAMPLE, {'duration': 0.05}))
    assert result.final_ote == float(np.linalg.norm(loop['x1_tilde'][-1]))


def test_a_required_parameter_in_another_nodes_section(tmp_path):
    path = sections_file(tmp_path, move=('plant.initial_position', 'controller'))
    assert refused(path) == (f"plant.initial_position is set for node 'controller' (section "
                             f"'controller' of {path!r}) but the plant reads it: move it to "
                             "section 'plant' or '/**'")


def test_a_shared_parameter_one_reader_lacks(tmp_path):
    import yaml
    document = yaml.safe_load(open(sections_file(tmp_path)))
    del document['controller']['ros__parameters']['command_filter']
    path = write(tmp_path, 'half.yaml', yaml.safe_dump(document))
    assert refused(path) == (f"command_filter.r1 is set for node 'command_filter' (section "
                             f"'command_filter' of {path!r}) but not for node 'controller', "
                             "which reads it too: set it in '/**' or in both nodes' sections")


def test_parameters_under_a_node_that_does_not_exist(tmp_path):
    path = write(tmp_path, 'other.yaml', GOOD + 'controller_node:\n  ros__parameters:\n'
                                                '    controller:\n      k1: 12.0\n')
    assert refused(path) == (f"section 'controller_node' of {path!r} is for no node of the graph "
                             '(plant, reference, command_filter, controller, recorder); did you '
                             "mean 'controller'?")


def test_a_namespaced_graph_reads_its_sections(tmp_path):
    text = GOOD.replace('/**:', '/arm1/**:') + 'arm2:\n  plant:\n    ros__parameters:\n' \
        '      plant:\n        substeps: 4\n'
    path = write(tmp_path, 'arms.yaml', text)
    graph = GraphParameters(['--params-file', path, '-r', '__ns:=/arm1'])
    assert graph.config('plant')['plant.substeps'] == 1  # arm2's section is not arm1's
    graph = GraphParameters(['--params-file', path, '-r', '__ns:=/arm2'])
    message = str(pytest.raises(ConfigError, graph.config, 'plant').value)
    assert message == (f"plant.initial_position is required by node 'plant', but only section "
                       f"'/arm1/**' of {path!r} sets it, which does not match /arm2/plant: set "
                       "it in section '/arm2/plant' or '/**'")


def test_a_section_a_namespace_hides_is_a_warning(tmp_path):
    """Under -r __ns:=/arm1 rcl reads no section 'controller': the node says so."""
    path = write(tmp_path, 'hidden.yaml', GOOD + 'controller:\n  ros__parameters:\n'
                                                 '    controller:\n      k1: 12.0\n')
    graph = GraphParameters(['--params-file', path, '-r', '__ns:=/arm1'])
    config = graph.config('controller')
    assert config['controller.k1'] == 10.0  # as rcl gives it: from '/**'
    assert f"section 'controller' of {path!r} is not read: it matches no node of this run, " \
        'whose controller is /arm1/controller (rcl matches sections against the full name: ' \
        "write '/arm1/controller' or '/**')" in config.warnings
    assert not [w for w in GraphParameters(['--params-file', path]).config('controller').warnings
                if 'is not read' in w]


def test_yaml_numbers_are_typed_as_rcl_types_them(tmp_path, monkeypatch):
    """Each scalar as our loader reads it equals what rcl gives a node (YAML 1.2's 1e1)."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    import rclpy
    from rclpy.node import Node
    texts = ['1e1', '1E+5', '5e-1', '1.', '.5', '+5', '-0x10', '010', '08', '1_000', '~', 'null',
             'y', 'n', 'ON', 'tRue', '.nan', '.Nan', 'INF', '-.inf', '1e1000', '12abc', '1:20',
             '99999999999999999999']
    body = ''.join(f'    p{i}: {text}\n' for i, text in enumerate(texts))
    path = write(tmp_path, 'scalars.yaml', f'/**:\n  ros__parameters:\n{body}')
    context = rclpy.Context()
    rclpy.init(args=['test', '--ros-args', '--params-file', path], context=context)
    try:
        node = Node('scalars', context=context)
        rcl = parameter_values(node)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    for i, text in enumerate(texts):
        ours, theirs = scalar_value(text), rcl[f'p{i}']
        assert type(ours) is type(theirs) and (ours == theirs or ours != ours), (text, ours)
    assert load_config(variant(tmp_path, 'k1: 10.0', 'k1: 1e1'))['controller.k1'] == 10.0


# -- the command line --------------------------------------------------------------------------

def fake_bag(folder):
    folder.mkdir(parents=True)
    (folder / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    return str(folder)


def test_sim_refuses_to_replace_a_bag(tmp_path):
    bag = fake_bag(tmp_path / 'bag')
    status, _, err = main_of('arm-ftc', 'sim', '--params-file', str(EXAMPLE), '--output', bag)
    assert (status, err) == (2, [f'arm-ftc sim: {bag!r} holds a bag already: replace it with '
                                 '--overwrite (recorder.overwrite: true), or record to another '
                                 'directory'])


@pytest.mark.parametrize('arguments, line', [
    (['--no-record', '--output', 'x'], '--no-record records nothing: not with --output'),
    (['--no-record', '--overwrite'], '--no-record records nothing: not with --overwrite'),
    (['--output', ''], '--output is empty: give the bag directory, or --no-record'),
    (['--output', ' '], '--output is empty: give the bag directory, or --no-record'),
    (['--duration', 'nan'], "argument --duration: 'nan' is not a number > 0 (see arm-ftc sim "
                            '--help)'),
])
def test_sim_options_that_contradict_or_are_empty(arguments, line):
    status, _, err = main_of('arm-ftc', 'sim', '--params-file', str(EXAMPLE), *arguments)
    assert (status, err) == (2, [f'arm-ftc sim: {line}'])


@pytest.mark.parametrize('band', ['nan', '-1', '0', 'inf', 'x'])
def test_report_band_must_be_a_positive_number(band, tmp_path):
    status, _, err = main_of('arm-ftc', 'report', str(tmp_path), '--band', band)
    assert (status, err) == (2, [f'arm-ftc report: argument --band: {band!r} is not a number > 0 '
                                 '(see arm-ftc report --help)'])


def test_output_directories_that_cannot_be_written(tmp_path):
    blocker = write(tmp_path, 'file', 'not a directory')
    status, _, err = main_of('arm-ftc', 'sim', '--params-file', str(EXAMPLE), '--output',
                             f'{blocker}/bag')
    assert (status, err) == (2, [f"arm-ftc sim: cannot write the bag to '{blocker}/bag': "
                                 f'{blocker!r} is a file, not a directory'])
    status, _, err = main_of('arm-ftc', 'report', str(tmp_path), '--out', blocker)
    assert (status, err) == (2, [f'arm-ftc report: --out {blocker!r}: cannot write there: '
                                 f'{blocker!r} is a file, not a directory'])


@pytest.mark.skipif(os.geteuid() == 0, reason='root writes into a read-only directory')
def test_output_under_a_read_only_directory(tmp_path):
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o555)
    status, _, err = main_of('arm-ftc', 'sim', '--params-file', str(EXAMPLE), '--output',
                             str(locked / 'bag'))
    assert (status, err) == (2, [f"arm-ftc sim: cannot write the bag to '{locked}/bag': "
                                 f"'{locked}' is not writable"])


def test_loop_and_sim_read_a_file_with_one_loader(tmp_path):
    """Every parameter file of the corpus, and a sectioned one, gives loop and sim one answer."""
    for path in list(corpus_files(tmp_path).values()) + [
            sections_file(tmp_path, move=('plant.initial_position', 'controller'))]:
        loop = main_of('arm-ftc', 'loop', '--params-file', path)
        sim = main_of('arm-ftc', 'sim', '--params-file', path, '--no-record')
        assert loop[0] == sim[0] == 2, path
        assert loop[2][0].replace('arm-ftc loop: ', '') == sim[2][0].replace('arm-ftc sim: ', '')


def test_a_study_too_large_to_expand(tmp_path):
    study = write(tmp_path, 'huge.yaml', f'base: {EXAMPLE}\nvary:\n  controller.k1: '
                                         '{linspace: [1.0, 20.0, 1000000000]}\n')
    status, _, err = main_of('arm-ftc', 'study', study, '--dry-run')
    assert (status, err) == (2, ['arm-ftc study: vary: controller.k1: the count of linspace is '
                                 '1000000000; a study has at most 100000 runs'])
    study = write(tmp_path, 'product.yaml', f'base: {EXAMPLE}\nvary:\n'
                  '  controller.k1: {linspace: [1.0, 20.0, 1000]}\n'
                  '  controller.k2: {linspace: [1.0, 20.0, 1000]}\n')
    status, _, err = main_of('arm-ftc', 'study', study, '--dry-run')
    assert (status, err) == (2, ['arm-ftc study: the study has 1000000 runs (1000000 grid '
                                 'points x 1 controllers); at most 100000'])


# -- ROS usage: --ros-args of sim, --help, descriptors -----------------------------------------

def test_sim_honours_p_overrides_and_remaps(tmp_path, monkeypatch):
    """`ros2 run arm_ftc sim --ros-args --params-file F -p ... -r ...`: the console script."""
    from arm_ftc.analysis.run import run_parameters
    from arm_ftc.bag.reader import bag_topics
    bag = tmp_path / 'bag'
    monkeypatch.chdir(tmp_path)
    status, out, err = main_of(
        'sim', '--ros-args', '--params-file', str(EXAMPLE), '-p', 'duration:=0.05',
        '-p', f'recorder.output:={bag}', '-p', 'controller:controller.k1:=12.0',
        '-r', 'joint_states:=arm_js')
    assert status == 0, err
    assert out[-1] == f'bag: {bag}'
    counts = {name: info['message_count'] for name, info in bag_topics(bag).items()}
    assert counts['/arm_js'] == 50 and '/joint_states' not in counts
    recorded = run_parameters(bag)
    assert (recorded['controller.k1'], recorded['duration']) == (12.0, 0.05)
    assert not (tmp_path / 'output').exists()


@pytest.mark.parametrize('arguments, line', [
    (['-r', '__node:=x'], "-r __node:=x: the graph's nodes keep their names (the others find "
                          'them by name); remap topics, or move the graph with '
                          '-r __ns:=/NAMESPACE'),
    (['--bogus'], 'unknown ROS arguments: --bogus'),
    (['-p', 'duration'], '-p duration: a parameter rule is NAME:=VALUE or NODE:NAME:=VALUE'),
    (['-r', '__ns:=bad-ns'], '-r __ns:=bad-ns: a namespace is /NAME[/NAME ...], of letters, '
                             'digits and _'),
])
def test_sim_refuses_what_it_cannot_honour(arguments, line, tmp_path):
    status, _, err = main_of('sim', '--no-record', '--ros-args', '--params-file', str(EXAMPLE),
                             *arguments)
    assert (status, err) == (2, [f'arm-ftc sim: {line}'])


def test_a_p_rule_that_a_node_section_overrides(tmp_path):
    path = sections_file(tmp_path)
    status, _, err = main_of('sim', '--no-record', '--ros-args', '--params-file', path,
                             '-p', 'controller.k1:=5.0')
    assert (status, err) == (2, [f'arm-ftc sim: -p controller.k1:=5.0 does not reach node '
                                 f"'controller': section 'controller' of {path!r} overrides it "
                                 'there; write -p controller:controller.k1:=5.0 instead'])


NODE_NAMES = ('plant', 'reference', 'command_filter', 'controller', 'recorder')


def test_every_executable_answers_help_without_starting_a_node():
    from arm_ftc import topics
    from arm_ftc.parameters import NODES, parameters_of
    for name in NODE_NAMES:
        for flag in ('-h', '--help'):
            status, out, err = main_of(name, flag)
            assert (status, err) == (0, []), name
            assert out[0].startswith(f'usage: ros2 run arm_ftc {name} --ros-args'), out
            text = '\n'.join(out)
            for topic in topics.TOPICS:
                if topic.publisher == name or name in topic.subscribers or name == 'recorder':
                    assert f'  {topic.name} ({topic.type_name})' in text, (name, topic.name)
            for parameter in parameters_of(*NODES[name]):
                assert f'  {parameter.name} ({parameter.kind}, ' in text, parameter.name
    for name, argv in (('sim', ['--help']), ('arm-ftc', ['sim', '-h']), ('report', ['-h'])):
        status, out, err = main_of(name, *argv)
        assert status == 0 and err == [] and out[0].startswith('usage: arm-ftc '), name
    assert '--ros-args' in '\n'.join(main_of('sim', '--help')[1])


def test_descriptors_carry_the_ranges_and_rules(monkeypatch):
    """`ros2 param describe`: read back through the node's describe_parameters service."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')  # this process's nodes only
    import rclpy
    from arm_ftc.nodes.controller import ControllerNode
    from rcl_interfaces.srv import DescribeParameters
    from rclpy.executors import SingleThreadedExecutor
    context = rclpy.Context()
    rclpy.init(args=['test', '--ros-args', '--params-file', str(EXAMPLE)], context=context)
    try:
        node = ControllerNode(context=context)
        client = node.create_client(DescribeParameters, '/controller/describe_parameters')
        names = ['controller.substeps', 'controller.gamma_numerator', 'controller.k1',
                 'duration', 'controller.leakage', 'controller.adaptation_gain']
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        assert client.wait_for_service(timeout_sec=60)
        future = client.call_async(DescribeParameters.Request(names=names))
        executor.spin_until_future_complete(future, timeout_sec=60)
        described = dict(zip(names, future.result().descriptors))
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    substeps = described['controller.substeps'].integer_range[0]
    assert (substeps.from_value, substeps.to_value, substeps.step) == (1, MAX_SUBSTEPS, 1)
    odd = described['controller.gamma_numerator'].integer_range[0]
    assert (odd.from_value, odd.to_value, odd.step) == (1, 999, 2)
    assert described['controller.k1'].floating_point_range[0].from_value == 0.0
    assert described['controller.k1'].additional_constraints == (
        'one number, or one per joint, each >= 0')
    assert described['duration'].additional_constraints == '> 0'
    assert described['controller.leakage'].additional_constraints == 'one of gamma, identity'
    assert not described['controller.leakage'].floating_point_range
    gain = described['controller.adaptation_gain']
    assert gain.additional_constraints == (
        'one number (times I), p diagonal or p*p entries, symmetric positive definite')
    assert not gain.floating_point_range and not gain.integer_range
    assert all(d.read_only and d.dynamic_typing for d in described.values())


def run_slow_entry(tmp_path, module):
    """Start console script 'slow' of arm_ftc.entry, whose module is the source `module`."""
    (tmp_path / 'slow_module.py').write_text(textwrap.dedent(module))
    script = ('import sys; from arm_ftc import entry; '
              "entry.TARGETS['slow'] = 'slow_module:main'; sys.exit(entry.launch('slow'))")
    env = subprocess_env()
    env['PYTHONPATH'] = f"{tmp_path}{os.pathsep}{env['PYTHONPATH']}"
    return subprocess.Popen([sys.executable, '-c', script], env=env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_ctrl_c_while_importing_is_one_line_and_130(tmp_path, signum):
    """
    The console scripts' wrapper, with a module whose import waits for its stdin to close.

    The signal, sent meanwhile, is held until the import is done; then it ends the program:
    one line, 128 + its number.
    """
    proc = run_slow_entry(tmp_path, """\
        import sys
        print('importing', flush=True)
        sys.stdin.readline()
        def main():
            return 0
    """)
    try:
        assert proc.stdout.readline() == 'importing\n'
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)  # closes stdin
    finally:
        proc.kill()
    how = 'interrupted' if signum == signal.SIGINT else f'interrupted by {signum.name}'
    assert (proc.returncode, err.splitlines()) == (128 + signum, [f'slow: {how} while starting'])


def test_any_error_that_ctrl_c_causes_as_a_program_starts_is_one_line(tmp_path):
    """A Ctrl-C that a C extension, imported once the program runs, turns into an ImportError."""
    proc = run_slow_entry(tmp_path, """\
        import os
        import signal
        def main():
            try:
                os.kill(os.getpid(), signal.SIGINT)
            except KeyboardInterrupt:
                raise ImportError('PyCapsule_Import could not import module "datetime"')
    """)
    _, err = proc.communicate(timeout=60)
    assert (proc.returncode, err.splitlines()) == (130, ['slow: interrupted while starting'])


def test_ctrl_c_at_start_up_of_a_real_entry_point(tmp_path):
    """
    Ctrl-C once `arm-ftc sim` is importing its modules: 130, one line, no traceback.

    `-X importtime` tells when arm_ftc.parameters has been imported: from there on the console
    script's guard (arm_ftc.entry) holds, whether the imports or the run are under way.
    """
    proc = subprocess.Popen(
        [sys.executable, '-X', 'importtime', '-m', 'arm_ftc.entry', 'arm-ftc', 'sim',
         '--params-file', str(EXAMPLE), '--no-record'], env=subprocess_env(),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        for line in proc.stderr:
            if line.rstrip().endswith('arm_ftc.parameters'):
                break
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    lines = [line for line in err.splitlines() if not line.startswith('import time:')]
    assert proc.returncode == 130 and 'Traceback' not in err, err
    assert lines in (['arm-ftc: interrupted while starting'], ['arm-ftc: interrupted'],
                     ['arm-ftc sim: interrupted'], []), lines


# -- round three: values rcl reads its own way, files that are not files ----------------------

def test_a_later_p_rule_of_a_name_wins_as_in_rcl():
    graph = GraphParameters(['--params-file', str(EXAMPLE), '-p', 'duration:=0.1',
                             '-p', 'duration:=0.2'])
    assert graph.config()['duration'] == 0.2


def test_a_wrong_p_value_is_named_before_any_advice(tmp_path):
    path = sections_file(tmp_path)
    for rule in ('controller.k1:=abc', 'controller:controller.k1:=abc'):
        status, _, err = main_of('sim', '--no-record', '--ros-args', '--params-file', path,
                                 '-p', rule)
        assert (status, err) == (2, ["arm-ftc sim: parameter 'controller.k1' = 'abc': must be a "
                                     'number']), rule


def test_use_sim_time_that_is_not_a_bool():
    status, _, err = main_of('sim', '--no-record', '--ros-args', '--params-file', str(EXAMPLE),
                             '-p', 'use_sim_time:=maybe')
    assert (status, err) == (2, ["arm-ftc sim: parameter 'use_sim_time' = 'maybe' (-p "
                                 'use_sim_time:=maybe): must be true or false (rclpy declares '
                                 'it a bool)'])


def test_params_files_given_twice_are_merged_as_rcl_merges_them(tmp_path):
    short = write(tmp_path, 'short.yaml', '/**:\n  ros__parameters:\n    duration: 0.02\n')
    status, out, err = main_of('arm-ftc', 'sim', '--no-record', '--params-file', str(EXAMPLE),
                               '--params-file', short)
    assert status == 0 and out[0].startswith('steps 20 '), (out, err)
    status, _, err = main_of('arm-ftc', 'loop', '--params-file', short, '--params-file', short)
    assert (status, err) == (2, ['arm-ftc loop: --params-file: the loop reads one file; give it '
                                 'once (sim merges several, as rcl does)'])


def test_a_period_that_overflows_and_a_list_too_long_to_echo(tmp_path):
    assert refused(EXAMPLE, {'control_period': 1e300}) == (
        "parameter 'control_period' = 1e+300: must be below 2^63 ns (9.223e+09 s)")
    assert refused(EXAMPLE, {'plant.initial_position': [0.5] * 150_000}) == (
        "parameter 'plant.initial_position' = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, ... (150000 "
        'entries)]: must have one entry per joint (2 for model TwoLinkArm)')


def test_a_gravity_that_overflows_is_named_not_the_dynamics_it_breaks():
    assert refused(CONFIG / 'example1_urdf_proposed.yaml', {'urdf.gravity': [0, -1e308, 0]}) == (
        "parameter 'urdf.gravity' = [0, -1e+308, 0]: each entry must be at most 10000 in "
        'magnitude')


def test_a_parameter_file_on_a_fifo_is_refused_before_it_is_opened(tmp_path):
    path = fifo(tmp_path / 'fifo.yaml')
    assert refused(path) == (f"parameter file '{path}' is a FIFO or pipe, not a regular file, "
                             'and is read more than once (a parameter file by each node and by '
                             'rcl): save it to a file and give that')


@pytest.mark.parametrize('variable, value, line', [
    ('ROS_DOMAIN_ID', '300', "ROS_DOMAIN_ID='300': must be an integer from 0 to 232 (0 to 101 "
                             'keeps clear of the ephemeral ports); set one, or unset it'),
    ('ROS_DOMAIN_ID', 'abc', "ROS_DOMAIN_ID='abc': must be an integer from 0 to 232 (0 to 101 "
                             'keeps clear of the ephemeral ports); set one, or unset it'),
    ('RMW_IMPLEMENTATION', 'rmw_bogus_cpp', "RMW_IMPLEMENTATION='rmw_bogus_cpp': no such "
                                            'middleware is installed (no librmw_bogus_cpp.so on '
                                            'the library path); use rmw_fastrtps_cpp, or unset '
                                            'it'),
    ('HOME', None, 'HOME is not set, nor ROS_HOME or ROS_LOG_DIR: rcl writes its logs under '
                   'HOME/.ros/log; set HOME, or ROS_LOG_DIR to a writable directory'),
    ('ROS_LOG_DIR', 'FILE', "ROS_LOG_DIR: the ROS log directory 'FILE' cannot be written "
                            "('FILE' is a file, not a directory); set ROS_LOG_DIR to a writable "
                            'directory'),
])
def test_an_environment_ros_cannot_start_in_is_one_line(tmp_path, monkeypatch, variable, value,
                                                        line):
    """Before ROS starts: rcl would exit 102 (RMW), 1 (a DDS line) or print a bare errno."""
    blocker = write(tmp_path, 'blocker', '')
    for name in ('ROS_HOME', 'ROS_LOG_DIR', 'ROS_DOMAIN_ID') if value is None else ():
        monkeypatch.delenv(name, raising=False)
    if value is None:
        monkeypatch.delenv(variable)
    else:
        monkeypatch.setenv(variable, value.replace('FILE', blocker))
    for script, prefix in (('sim', 'arm-ftc sim'), ('plant', 'plant')):
        status, _, err = main_of(script, *(['--no-record'] if script == 'sim' else []),
                                 '--ros-args', '--params-file', str(EXAMPLE))
        prefix = script if variable == 'RMW_IMPLEMENTATION' else prefix
        assert (status, err) == (2, [f"{prefix}: {line.replace('FILE', blocker)}"]), script


def test_bench_checks_its_output_before_the_timings(tmp_path):
    blocker = write(tmp_path, 'blocker', '')
    status, out, err = main_of('arm-ftc', 'bench', '--quick', '--json', f'{blocker}/bench.json')
    assert (status, out, err) == (2, [], [f'arm-ftc bench: --json {blocker!r}: cannot write '
                                          f'there: {blocker!r} is a file, not a directory'])


def test_two_isolated_sims_ignore_ros_localhost_only(tmp_path, monkeypatch):
    """
    ROS_LOCALHOST_ONLY=1 would widen the isolated graph's discovery to the machine.

    A sim in a process of its own, and once its nodes are up (its start line), a second one in
    this process, on the same domain: neither hears the other's steps.
    """
    monkeypatch.setenv('ROS_LOCALHOST_ONLY', '1')
    monkeypatch.setenv('ROS_DOMAIN_ID', '77')
    monkeypatch.chdir(tmp_path)
    command = ['sim', '--params-file', str(EXAMPLE), '--no-record', '--transport', 'dds']
    patient = ['--ros-args', '-p', 'peer_timeout:=60']  # a loaded machine delays DDS, not this
    first = subprocess.Popen([sys.executable, '-m', 'arm_ftc.entry', 'arm-ftc', *command,
                              '--duration', '1', *patient], env=subprocess_env(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        started = any(line.startswith('sim: ') for line in first.stderr)  # its nodes are up
        assert started, first.communicate(timeout=300)
        second = main_of('arm-ftc', *command, '--duration', '0.2', *patient)
        output, errors = first.communicate(timeout=300)
    finally:
        first.kill()
    assert first.returncode == 0 and output.rstrip().endswith('finished'), (output, errors)
    assert second[0] == 0 and second[1][0].rstrip().endswith('finished'), second
    assert list(tmp_path.iterdir()) == []


# -- one bag directory, one writer -------------------------------------------------------------

def test_a_bag_directory_is_claimed_by_one_writer_at_a_time(tmp_path):
    """A second writer (a second `sim --overwrite`, or one into the same new --output) refuses."""
    from arm_ftc.bag import BagWriter
    from arm_ftc.bag.writer import DirectoryTaken
    first = BagWriter(tmp_path / 'bag')
    first.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    with pytest.raises(DirectoryTaken) as info:
        BagWriter(tmp_path / 'bag', overwrite=True)
    assert str(info.value) == (f'another run (pid {os.getpid()}) is writing a bag into '
                               f"{tmp_path / 'bag'}: wait for it to end, or write elsewhere")
    assert (tmp_path / 'bag' / 'bag_0.mcap').exists()  # the second took nothing away
    status, _, err = main_of('arm-ftc', 'sim', '--params-file', str(EXAMPLE), '--duration',
                             '0.01', '--output', str(tmp_path / 'bag'), '--overwrite')
    assert (status, err) == (2, [f'arm-ftc sim: {info.value}'])
    first.close()
    BagWriter(tmp_path / 'bag', overwrite=True).close()  # let go at close


def test_the_claim_on_a_bag_directory_dies_with_its_process(tmp_path):
    from arm_ftc.bag.writer import claim
    holder = subprocess.Popen(
        [sys.executable, '-c', 'import sys, time; from arm_ftc.bag.writer import claim; '
         'lock = claim(sys.argv[1]); print("held", flush=True); time.sleep(60)',
         str(tmp_path / 'bag')], env=subprocess_env(), stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == 'held\n'
        with pytest.raises(FileExistsError):
            claim(tmp_path / 'bag')
    finally:
        holder.kill()
        holder.wait(timeout=60)
    claim(tmp_path / 'bag').close()  # SIGKILL left no stale claim


def test_overwrite_removes_what_the_old_bag_owned(tmp_path):
    """The old run's .mcap (of another name), run_info.yaml and report figures go with it."""
    from arm_ftc.bag import BagWriter
    bag = tmp_path / 'bag'
    (bag / 'report').mkdir(parents=True)
    for name in ('old_0.mcap', 'metadata.yaml', 'run_info.yaml', 'report/ote.png', 'notes.txt'):
        (bag / name).write_text('old')
    BagWriter(bag, overwrite=True).close()
    assert sorted(p.name for p in bag.iterdir()) == [
        '.arm_ftc.lock', 'bag_0.mcap', 'metadata.yaml', 'notes.txt']


# -- studies: a name is a name, an output folder is one study's -------------------------------

def study_file(folder, text='', name='study.yaml'):
    return write(folder, name, f'base: {EXAMPLE}\nvary:\n'
                 '  controller.k1: {values: [5.0, 10.0]}\n' + text)


@pytest.mark.parametrize('name', ['../../../../elsewhere/x', '/tmp/x', '..', '.hidden', 'a b'])
def test_a_study_name_is_never_a_path(tmp_path, name):
    from arm_ftc.study.spec import load_study, StudyError
    with pytest.raises(StudyError) as info:
        load_study(study_file(tmp_path, f'name: {json.dumps(name)}\n'))
    assert str(info.value) == (f'name: {name!r} is not a name (letters, digits, _ . -, not '
                               'starting with a dot; no /): it names the folder '
                               'output/studies/NAME; give --out DIR to write elsewhere')


def test_a_study_out_of_another_study_or_version_is_refused(tmp_path):
    from arm_ftc.study.run import check_out
    from arm_ftc.study.spec import load_study, StudyError
    study = load_study(study_file(tmp_path, 'name: mine\n'))
    out = tmp_path / 'out'
    (out / 'runs').mkdir(parents=True)
    (out / 'runs' / '0.json').write_text('{}')
    (out / 'study.yaml').write_text('name: theirs\nbase: x.yaml\n')
    with pytest.raises(StudyError) as info:
        check_out(out, study, restart=True)
    assert str(info.value) == (f"{out} holds the results of study 'theirs', not of 'mine': "
                               'give another --out')
    (out / 'study.yaml').write_text(study.text + '# edited\n')
    with pytest.raises(StudyError) as info:
        check_out(out, study)
    assert str(info.value) == (f"{out} holds the runs of another version of study 'mine' "
                               f"({out / 'study.yaml'} differs from {study.path}): give "
                               '--restart to delete them and start over, or another --out')
    (out / 'notes.txt').write_text('mine')
    check_out(out, study, restart=True)
    assert sorted(p.name for p in out.iterdir()) == ['notes.txt']
    (out / 'results.csv').write_text('')
    with pytest.raises(StudyError, match='left no study.yaml'):
        check_out(out, study)
    (out / 'study.yaml').write_text(study.text)
    check_out(out, study)  # the same study: resumed


@pytest.mark.parametrize('arguments, line', [
    (['--timeout', 'nan'], '--timeout nan: must be a number > 0'),
    (['--duration', 'nan'], '--duration nan: must be a number > 0'),
    (['--timeout', 'inf'], '--timeout inf: must be a number > 0'),
])
def test_study_options_that_are_not_numbers(tmp_path, arguments, line):
    status, _, err = main_of('arm-ftc', 'study', study_file(tmp_path), '--dry-run', *arguments)
    assert (status, err) == (2, [f'arm-ftc study: {line}'])


def test_study_metrics_that_are_not_numbers(tmp_path):
    from arm_ftc.study.spec import load_study, StudyError
    for text, line in (('{band: -1}', 'metrics: band -1.0: must be a number > 0 (rad)'),
                       ('{start: .nan}', 'metrics: start nan: must be a number >= 0 (s)')):
        with pytest.raises(StudyError) as info:
            load_study(study_file(tmp_path, f'metrics: {text}\n'))
        assert str(info.value) == line


def test_a_study_address_that_is_no_address(tmp_path):
    status, _, err = main_of('arm-ftc', 'study', study_file(tmp_path), '--address', 'garbage',
                             '--out', str(tmp_path / 'out'), '--quiet')
    assert (status, err) == (2, ['arm-ftc study: --address garbage: cannot reach a Dask '
                                 "scheduler (missing port number in address 'garbage'); give "
                                 'tcp://HOST:PORT'])
    assert not (tmp_path / 'out').exists()  # the folder it made for the study is gone again


def test_a_refused_study_keeps_a_folder_it_did_not_make(tmp_path):
    """Only a folder the refused call made (and that holds no stored run) is removed."""
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'mine.txt').write_text('kept')
    status, _, _ = main_of('arm-ftc', 'study', study_file(tmp_path), '--address', 'garbage',
                           '--out', str(out), '--quiet')
    assert status == 2 and (out / 'mine.txt').read_text() == 'kept'
    assert (out / 'study.yaml').is_file()  # the same command with a reachable address resumes


# -- reports of bags that hold part of a run, or two runs --------------------------------------

@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """Record a 0.1 s run of example 1 and one of example 1 from its URDF."""
    from arm_ftc.runner import run_graph
    folder = tmp_path_factory.mktemp('recorded')
    for name in ('example1_proposed', 'example1_urdf_proposed'):
        run_graph(str(CONFIG / f'{name}.yaml'), {'duration': 0.1}, output=folder / name)
    return folder


def copy_bag(source, target, keep=lambda topic, time_ns: True, change=lambda topic, data: data,
             drop=()):
    """Write bag `source` as `target`: the messages `keep` accepts, changed, without `drop`."""
    from arm_ftc.bag import bag_metadata, bag_topics, BagWriter, read_raw
    from arm_ftc.bag.reader import bag_files
    from mcap.reader import make_reader
    with open(bag_files(source)[0], 'rb') as file:
        channels = make_reader(file).get_summary().channels.values()
    qos = {c.topic: c.metadata['offered_qos_profiles'] for c in channels}
    with BagWriter(target) as bag:
        for name, data in bag_metadata(source).items():
            if name != 'rosbag2':
                bag.add_metadata(name, data)
        from arm_ftc.bag.rosbag2 import parse_qos_profiles
        for topic, info in bag_topics(source).items():
            if topic not in drop:
                bag.add_topic(topic, info['type'], parse_qos_profiles(qos[topic]))
        for message in read_raw(source):
            if message.topic not in drop and keep(message.topic, message.log_time_ns):
                bag.write(message.topic, change(message.topic, message.data),
                          message.log_time_ns)
    return target


def report_lines(bag):
    """Return the lines of the report of `bag`, each run of spaces made one."""
    from arm_ftc.analysis.report import format_run, load
    return [' '.join(line.split()) for line in format_run(load(bag).metrics).splitlines()]


def test_a_report_names_every_gap_and_starts_where_the_bag_starts(recorded, tmp_path):
    def keep(topic, time_ns):
        return not (10 <= time_ns // 1_000_000 < 20 or 50 <= time_ns // 1_000_000 < 60
                    or time_ns // 1_000_000 < 5)
    bag = copy_bag(recorded / 'example1_proposed', tmp_path / 'gaps', keep)
    lines = report_lines(bag)
    assert lines[0] == ('run gaps (model two_link, plant engine model, 75 steps, '
                        't = 0.005 .. 0.099 s)')
    assert lines[1] == ("PARTIAL the bag holds 75 of the run's 100 steps (t = 0.005 "
                        '.. 0.099 s of 0.1 s): a recovered or cut recording')
    assert lines[2] == ('MISSING STEPS t = 0 .. 0.004 s (5 steps); t = 0.01 .. 0.019 s (10 '
                        'steps); t = 0.05 .. 0.059 s (10 steps): the metrics cover the steps the '
                        'bag holds, not the steps in a gap')


def test_a_report_of_an_interrupted_run_says_so(recorded, tmp_path):
    import shutil
    import yaml
    bag = tmp_path / 'interrupted'
    shutil.copytree(recorded / 'example1_proposed', bag)
    info = yaml.safe_load((bag / 'run_info.yaml').read_text())
    (bag / 'run_info.yaml').write_text(yaml.safe_dump(dict(info, interrupted='SIGINT')))
    assert report_lines(bag)[1] == (
        'PARTIAL interrupted by SIGINT after 100 of 100 steps (0.1 s)')
    assert report_lines(recorded / 'example1_proposed')[1].startswith('settling time')


def test_a_robot_description_of_another_arm_is_refused(recorded, tmp_path):
    from arm_ftc.analysis.report import load, ReportError
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import String

    def change(topic, data):
        if topic != '/robot_description':
            return data
        text = deserialize_message(data, String).data
        return serialize_message(String(data=text.replace('joint1', 'shoulder')))
    bag = copy_bag(recorded / 'example1_urdf_proposed', tmp_path / 'mixed', change=change)
    with pytest.raises(ReportError) as info:
        load(bag)
    assert str(info.value) == (
        f"{bag}: its robot_description is not the arm of the run's parameters (parameter "
        "'urdf.joints' = ['joint1', 'joint2']: 'joint1' is not a movable joint of the URDF "
        '(movable: shoulder, joint2)): the bag holds two runs; record the run again')


def test_bags_that_lack_a_topic_or_a_file(recorded, tmp_path):
    from arm_ftc.analysis.report import load, ReportError
    cases = {
        'no_state': (['/controller/state'],
                     'it has no topic /controller/state, which every arm_ftc run records (it '
                     'holds /clock, /command_filter/input, /command_filter/output, '
                     '/command_filter/state, /controller/parameter_estimates, '
                     '/desired_joint_states)'),
        'no_steps': ([],
                     'no message on /joint_states: the bag holds no complete step'),
    }
    for name, (drop, says) in cases.items():
        bag = copy_bag(recorded / 'example1_proposed', tmp_path / name,
                       keep=lambda topic, time_ns: bool(drop), drop=drop)
        with pytest.raises(ReportError) as info:
            load(bag)
        assert str(info.value) == f'{bag}: {says}', name
    bag = tmp_path / 'no_steps'
    (bag / 'no_steps_0.mcap').rename(bag / 'renamed.mcap')
    with pytest.raises(ReportError) as info:
        load(bag)
    assert str(info.value) == (f"{bag / 'metadata.yaml'} names 'no_steps_0.mcap', which is not "
                               f"in {bag} (it holds 'renamed.mcap'): rename the file back, or "
                               'move metadata.yaml away to read the .mcap files there')
    (bag / 'metadata.yaml').write_text('{: [')
    with pytest.raises(ReportError) as info:
        load(bag)
    assert str(info.value) == (f"{bag / 'metadata.yaml'} is not rosbag2 metadata; move it away "
                               f'to read the .mcap files of {bag}')


def test_compare_into_one_parent_keeps_each_figure(recorded):
    from arm_ftc.analysis.report import compare
    one, two = recorded / 'example1_proposed', recorded / 'example1_urdf_proposed'
    first = compare([one, two])[1]
    second = compare([one])[1]
    assert (first.name, second.name) == ('ote_example1_proposed_vs_example1_urdf_proposed.png',
                                         'ote_example1_proposed.png')
    assert first.parent == second.parent == recorded / 'compare' and first.exists()


def test_report_out_empty_is_refused(recorded):
    status, _, err = main_of('arm-ftc', 'report', str(recorded / 'example1_proposed'),
                             '--out', '')
    assert (status, err) == (2, ["arm-ftc report: --out '': cannot write there: the path is "
                                 'empty'])


# -- every entry point over a corpus of bad inputs ---------------------------------------------

def corpus_files(folder):
    """Bad parameter files by name: each is refused by every command that reads one."""
    folder = Path(folder)
    files = {
        'missing': str(folder / 'missing.yaml'),
        'directory': str(folder),
        'random_bytes': write(folder, 'noise.yaml', random.Random(0).randbytes(4096)),
        'not_utf8': write(folder, 'latin.yaml', GOOD.replace('two_link', 'two_link  # caf\xe9')
                          .encode('latin-1')),
        # deeper than a file may nest (test_yaml_nested_3000_deep reads 3000 levels, which
        # would exhaust a recursive loader and which PyYAML's scanner is slow to refuse)
        'deep': write(folder, 'deep.yaml', '/**:\n  ros__parameters:\n    x: ' + '[' * 200
                      + ']' * 200 + '\n'),
        'alias_bomb': write(folder, 'bomb.yaml', alias_bomb()),
        'duplicate_key': write(folder, 'duplicate.yaml', GOOD.replace(
            '      k1: 10.0\n', '      k1: -5.0\n      k1: 10.0\n')),
        'unknown_node': write(folder, 'unknown_node.yaml', GOOD + 'controller_node:\n  '
                              'ros__parameters:\n    controller:\n      k1: 12.0\n'),
        'misplaced': write(folder, 'misplaced.yaml', GOOD.replace(Q0_LINE, '') + 'controller:\n'
                           '  ros__parameters:\n    plant:\n'
                           '      initial_position: [1.3, -1.6]\n'),
        'not_a_mapping': write(folder, 'list.yaml', '- 1\n- 2\n'),
        'empty': write(folder, 'empty.yaml', ''),
        'too_large': write(folder, 'large.yaml', '#' * (2 << 20)),
        'partial_periods': write(folder, 'periods.yaml', GOOD.replace('duration: 20.0',
                                                                      'duration: 0.2005')),
        'huge_duration': write(folder, 'huge.yaml', GOOD.replace('duration: 20.0',
                                                                 'duration: 1.0e+12')),
        'invalid_yaml': write(folder, 'invalid.yaml', '/**:\n  ros__parameters: [unclosed\n'),
        'huge_period': write(folder, 'period.yaml', GOOD.replace('control_period: 0.001',
                                                                 'control_period: 1.0e+300')),
        'fifo': fifo(folder / 'fifo.yaml'),
    }
    return files


def fifo(path):
    """Make a FIFO at `path` that nobody writes: open() would wait for ever."""
    if not path.exists():
        os.mkfifo(path)
    return str(path)


def node_cases(folder):
    """Per node: its command lines that must be refused (the corpus, and its own parameters)."""
    folder = Path(folder)
    files = corpus_files(folder)
    own = {
        'plant': ['plant.substeps', 'plant.backlash.left'],
        'reference': ['reference.type'],
        'command_filter': ['command_filter.substeps', 'command_filter.r1'],
        'controller': ['controller.substeps', 'controller.k1', 'controller.leakage'],
        'recorder': ['recorder.output'],
    }
    bad = {'plant.substeps': '1000000000', 'plant.backlash.left': '[-1.0, 1.0]',
           'reference.type': 'chirp', 'command_filter.substeps': '0',
           'command_filter.r1': '[30.0]', 'controller.substeps': '1000000000',
           'controller.k1': 'abc', 'controller.leakage': 'none', 'recorder.output': "''"}
    cases = {}
    for node in NODE_NAMES:
        lines = [['--ros-args', '--params-file', path] for path in files.values()]
        lines += [['--ros-args', '--params-file', str(EXAMPLE), '-p', f'{name}:={bad[name]}']
                  for name in own[node]]
        lines += [['--ros-args', '--params-file', str(EXAMPLE), '--bogus'],
                  ['--ros-args', '--params-file', str(EXAMPLE), '-p', 'x'],
                  ['--ros-args', '--params-file', str(EXAMPLE), '-r', '__ns:=bad-ns'],
                  ['extra', '--ros-args', '--params-file', str(EXAMPLE)]]
        cases[node] = lines
    blocker = write(folder, 'blocker', '')
    existing = fake_bag(folder / 'existing')
    cases['recorder'] += [
        ['--ros-args', '--params-file', str(EXAMPLE), '-p', f'recorder.output:={blocker}'],
        ['--ros-args', '--params-file', str(EXAMPLE), '-p', f'recorder.output:={existing}']]
    return cases


def cli_cases(folder):
    """`arm-ftc`, `sim` and `report` command lines that must be refused."""
    folder = Path(folder)
    files = corpus_files(folder)
    blocker = write(folder, 'blocker', '')
    existing = fake_bag(folder / 'existing_bag')
    study_files = {
        'huge': write(folder, 'huge_study.yaml', f'base: {EXAMPLE}\nvary:\n  controller.k1: '
                      '{linspace: [1.0, 20.0, 1000000000]}\n'),
        'bomb': write(folder, 'bomb_study.yaml', alias_bomb()),
        'base': write(folder, 'base_study.yaml', f"base: {files['alias_bomb']}\n"),
        'path_name': study_file(folder, 'name: ../../../../elsewhere/x\n', 'path_name.yaml'),
        'metrics': study_file(folder, 'metrics: {band: -1, start: .nan}\n', 'metrics.yaml'),
        'plain': study_file(folder, '', 'plain.yaml'),
    }
    arm_ftc = []
    for path in files.values():
        arm_ftc += [['loop', '--params-file', path], ['sim', '--params-file', path,
                                                      '--no-record']]
    arm_ftc += [
        [], ['bogus'], ['sim'], ['loop'], ['params', 'extra'],
        ['sim', '--params-file', str(EXAMPLE), '--output', ''],
        ['sim', '--params-file', str(EXAMPLE), '--no-record', '--output', 'x'],
        ['sim', '--params-file', str(EXAMPLE), '--output', existing],
        ['sim', '--params-file', str(EXAMPLE), '--output', f'{blocker}/bag'],
        ['sim', '--params-file', str(EXAMPLE), '--duration', '-1'],
        ['sim', '--params-file', str(EXAMPLE), '--no-record', '--ros-args',
         '-p', 'controller.k1:=abc'],
        ['loop', '--params-file', str(EXAMPLE), '--duration', '1e12'],
        ['report', str(folder / 'no_bag')], ['report', blocker],
        ['report', str(folder), '--band', 'nan'], ['report', str(folder), '--band', '-1'],
        ['report', str(folder), '--start', '-1'], ['report', str(folder), '--out', blocker],
        ['compare', str(folder / 'no_bag')], ['compare', str(folder), '--out', blocker],
        ['reproduce', '--duration', 'nan'], ['reproduce', '--out', blocker],
        ['bench', '--repeats', '0'], ['bench', '--example', 'example3_proposed'],
        ['study', str(folder / 'no_study.yaml')], ['study', str(folder)],
        ['study', files['random_bytes']], ['study', study_files['huge'], '--dry-run'],
        ['study', study_files['bomb'], '--dry-run'], ['study', study_files['base'], '--dry-run'],
        ['recover', str(folder / 'none.mcap'), str(folder / 'out')],
        ['recover', blocker, str(folder / 'out')],
        ['loop', '--params-file', str(EXAMPLE), '--ros-args', '-p', 'duration:=1.0'],
        ['loop', '--params-file', str(EXAMPLE), '--params-file', str(EXAMPLE)],
        # a refused list too long to echo; the test of a list of 150,000 entries gives it as an
        # override, which PyYAML is slow to read from a file
        ['sim', '--no-record', '--params-file', write(folder, 'long.yaml', GOOD.replace(
            Q0_LINE, '      initial_position: [' + ', '.join(['0.5'] * 300) + ']\n'))],
        ['sim', '--params-file', str(EXAMPLE), '--no-record', '--ros-args',
         '-p', 'use_sim_time:=maybe'],
        ['study', files['fifo']], ['study', study_files['path_name'], '--dry-run'],
        ['study', study_files['metrics'], '--dry-run'],
        ['study', study_files['plain'], '--dry-run', '--timeout', 'nan'],
        ['study', study_files['plain'], '--dry-run', '--duration', 'nan'],
        ['study', study_files['plain'], '--address', 'garbage', '--quiet'],
        ['report', str(folder), '--out', ''],
        ['bench', '--quick', '--json', f'{blocker}/bench.json'],
    ]
    sim = [['--ros-args', '--params-file', path] for path in files.values()]
    sim += [['--no-record'], ['--no-record', '--ros-args', '--params-file', str(EXAMPLE),
                              '-r', '__node:=x'],
            ['--ros-args', '--params-file', str(EXAMPLE), '-p', f'recorder.output:={existing}'],
            ['--no-record', '--ros-args', '--params-file', str(EXAMPLE), '--bogus']]
    report = [[str(folder / 'no_bag')], [str(folder), '--band', 'nan'],
              [str(folder), '--out', blocker], ['--bogus'],
              [str(folder / 'no_bag'), '--ros-args', '-r', '__node:=report']]
    return {'arm-ftc': arm_ftc, 'sim': sim, 'report': report}


SCRIPTS = ('arm-ftc', 'sim', 'report') + NODE_NAMES


def test_every_entry_point_refuses_bad_input_with_one_line(tmp_path, monkeypatch):
    """Every console script over the corpus, in this process: it takes nothing from it."""
    import rclpy
    import threading
    cases = {**cli_cases(tmp_path), **node_cases(tmp_path)}
    assert set(cases) == set(SCRIPTS)
    monkeypatch.chdir(tmp_path)

    def state():
        return (set(threading.enumerate()), dict(os.environ), list(sys.argv), os.getcwd(),
                [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)],
                rclpy.ok())
    before, files = state(), set(tmp_path.rglob('*'))
    for script in SCRIPTS:
        for arguments in cases[script]:
            status, _, lines = main_of(script, *arguments)
            case = f"{script} {' '.join(arguments)}"[:300]
            assert not any('Traceback' in line for line in lines), (case, lines)
            assert (status, len(lines)) == (2, 1), (case, status, lines)
            assert lines[0].startswith(
                f"{'arm-ftc' if script in ('sim', 'report') else script}"), (case, lines)
    after = state()
    assert after[0] <= before[0] and after[1:] == before[1:]  # no thread, handler, context left
    written = {str(path.relative_to(tmp_path)) for path in set(tmp_path.rglob('*')) - files}
    # No case writes a file, but a study makes its output folder before it reaches the engine.
    assert written <= {'output', 'output/studies', 'output/studies/plain',
                       'output/studies/plain/study.yaml', 'output/studies/plain/options.json',
                       'output/studies/plain/runs'}, written


def test_the_corpus_names_every_file_problem_as_its_own_line(tmp_path):
    """The messages of the file corpus, as the loop prints them: what is wrong, and where."""
    expected = {
        'missing': 'does not exist', 'directory': 'is a directory, not a file',
        'random_bytes': 'is not UTF-8 text', 'not_utf8': 'is not UTF-8 text',
        'deep': 'nests deeper than 32 levels', 'alias_bomb': 'uses a YAML anchor or alias',
        'duplicate_key': "gives 'k1' twice", 'unknown_node': 'is for no node of the graph',
        'misplaced': "is set for node 'controller'", 'not_a_mapping': 'must map node names',
        'empty': 'must map node names', 'too_large': 'is larger than 1 MiB',
        'partial_periods': 'must be a whole number of control periods',
        'huge_duration': 'a run has at most', 'invalid_yaml': 'is not valid YAML at line 3',
        'huge_period': 'must be below 2^63 ns',
        'fifo': 'is a FIFO or pipe, not a regular file',
    }
    files = corpus_files(tmp_path)
    assert set(files) == set(expected)
    for name, path in files.items():
        with pytest.raises(ConfigError) as info:
            load_config(path)
        assert expected[name] in str(info.value), (name, str(info.value))
    assert load_parameter_file(EXAMPLE)['controller.k1'] == 10.0
