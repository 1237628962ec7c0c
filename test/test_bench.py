"""
`arm-ftc bench --quick` runs every section and writes every figure: a smoke test.

No timing is asserted; the figures must be there, of the right kind, and the table's verdicts
the JSON's. The bench runs in this process (`cli.main`), its node processes as its children.
"""
import json
import math
import re

from arm_ftc import topics
from arm_ftc.cli import main
from conftest import ros_domain_id
import pytest
import yaml

EXAMPLES = ('example1_proposed', 'example2_proposed')
# per example, per section: the figures that must be finite numbers > 0
PER_EXAMPLE = {
    'core': ('steps_per_second',),
    'graph': ('steps_per_second', 'real_time_factor', 'time_per_step_ratio_to_core'),
    'graph_dds': ('steps_per_second', 'real_time_factor', 'time_per_step_ratio_to_core'),
    'processes': ('steps_per_second', 'real_time_factor', 'time_per_step_s'),
    'split': ('in_process_steps_per_second', 'direct_steps_per_second', 'added_steps_per_second',
              'processes_steps_per_second', 'ratio_to_core_bound'),
    'memory': ('short_peak_rss_mib', 'long_peak_rss_mib', 'ratio'),
}
# the recorder alone: mcap's Writer in-process, and BackgroundBagWriter handing over and closed
RECORDER_RATES = ('messages_per_second', 'background_handover_messages_per_cpu_second',
                  'background_messages_per_second')
TARGETS = {'graph_steps_per_second', 'graph_to_core_time_per_step', 'processes_steps_per_second',
           'memory_ratio', 'report_seconds', 'six_graph_to_six_core', 'six_graph_to_two_graph',
           'chain7_to_chain2', 'real_time_skipped', 'mujoco_graph_to_mujoco_core'}
# the MuJoCo section: each plant alone on both arms, the six-joint core loop and graph on MuJoCo
MUJOCO_STEPS = ('two_plant_model', 'two_plant_mujoco', 'six_plant_model', 'six_plant_mujoco',
                'six_core_mujoco', 'six_graph_mujoco', 'six_core_model', 'six_graph_model')
MUJOCO_RATIOS = ('two_mujoco_plant_to_model_plant', 'six_mujoco_plant_to_model_plant',
                 'mujoco_graph_to_mujoco_core', 'model_graph_to_model_core')
ARMS = ('example1_proposed', 'example2_proposed', 'puma560_six_proposed', 'chain2', 'chain7')


def positive(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value) and value > 0


def bench(capfd, *arguments):
    """Run `arm-ftc bench ARGUMENTS` here; return (exit status, stdout, stderr)."""
    status = main(['bench', *arguments])
    out, err = capfd.readouterr()
    return status, out, err


def test_quick_bench_writes_every_field(tmp_path, capfd, monkeypatch):
    """Every section of one example, on the ROS_DOMAIN_ID it is given."""
    from arm_ftc.benchmark.run import QUICK
    # example 2, since the six-joint section runs example 1's graph beside its own anyway
    out, example, domain = tmp_path / 'bench.json', EXAMPLES[1], ros_domain_id()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.chdir(tmp_path)
    status, stdout, stderr = bench(capfd, '--quick', '--repeats', '1', '--example', example,
                                   '--json', str(out))
    assert status == 0, stdout[-2000:] + stderr[-3000:]
    assert ' failed: ' not in stderr, stderr[-3000:]  # no section raised
    results = json.loads(out.read_text())
    # the table shows each target's verdict, as the JSON has it
    verdicts = re.findall(r' (PASS|FAIL)\b', stdout)
    assert sorted(verdicts) == sorted('PASS' if t['pass'] else 'FAIL' for t in results['targets'])
    assert results['quick'] is True and results['repeats'] == 1 and results['sizes'] == QUICK
    assert (results['ros_domain_id'], results['ros_domain_from']) == (domain, 'ROS_DOMAIN_ID')
    assert list(results['examples']) == [example]
    figures = results['examples'][example]
    assert figures['control_period_s'] == 0.001
    for section, keys in PER_EXAMPLE.items():
        for key in keys:
            assert positive(figures[section].get(key)), (section, key, figures[section])
    assert (figures['graph']['transport'], figures['graph_dds']['transport']) == (
        'in_process', 'dds')
    processes = figures['processes']
    assert processes['ros_domain_id'] == domain
    assert processes['complete'] is True and processes['placement_independent'] is True
    assert processes['start_up_s'] is None  # quick: no short run to take the start-up from
    assert figures['split']['ratio_to_core_bound'] > 1
    recorder = results['recorder']
    assert recorder['topics'] == len(topics.TOPICS)
    assert recorder['messages'] == recorder['steps'] * recorder['topics']
    for key in RECORDER_RATES + ('background_start_up_s',):  # in the JSON, and in the table
        assert positive(recorder[key]), (key, recorder)
    for key in RECORDER_RATES:
        assert f' {recorder[key]:,.0f}\n' in stdout, key
    assert recorder['background_same_bytes'] is True
    report = results['report']
    assert report['messages'] >= QUICK['report_messages'] and not report['errors'], report
    assert positive(report['seconds']) and positive(report['peak_rss_mib']), report
    assert all(positive(results['urdf']['ratios'][key])
               for key in ('six_graph_to_six_core', 'six_graph_to_two_graph')), results['urdf']
    assert tuple(results['arms']['arms']) == ARMS
    for arm in results['arms']['arms'].values():
        assert positive(arm['head_cpu_us']) and positive(arm['head_wall_us']), arm
    assert positive(results['arms']['head_cpu_chain7_to_chain2'])
    # quick: the real-time section in one process only
    assert set(results['real_time']) >= {'one_process'} and 'processes' not in results['real_time']
    (run,) = results['real_time']['one_process']['runs']
    assert run['steps'] > 0 and set(run['skipped']) >= {'controller'}, run
    assert 0 <= run['share'] <= 1 and 0 <= run['late'] <= 1, run
    mujoco = results['mujoco']
    assert mujoco['duration_s'] == QUICK['mujoco_duration'] and mujoco['repeats'] == 1, mujoco
    for group, keys in (('time_per_step_us', MUJOCO_STEPS), ('ratios', MUJOCO_RATIOS)):
        assert set(mujoco[group]) == set(keys), mujoco[group]
        assert all(positive(mujoco[group][key]) for key in keys), mujoco[group]
    assert {t['target'] for t in results['targets']} == TARGETS
    for target in results['targets']:
        assert isinstance(target['pass'], bool), target
        assert target['value'] is not None and math.isfinite(target['value']), target
    assert f'json: {out}' in stdout


def test_free_running_processes_take_their_figures_from_the_bag(tmp_path, monkeypatch):
    """
    The full bench's real-time run of one node per process, with the processes stood in for.

    Free-running, at real_time_factor 1.0, on the bench's domain; the figures are the recorder's
    run_info.yaml (test_graph_runtime.py runs the processes and checks that file).
    """
    from arm_ftc.benchmark import run
    calls = []

    def run_processes(config_path, duration, bag, env, cwd, timeout, overrides=None):
        calls.append((config_path, duration, bag, env['ROS_DOMAIN_ID'], overrides))
        bag.mkdir(parents=True)
        (bag / 'run_info.yaml').write_text(yaml.safe_dump({
            'steps': 200, 'real_time_factor': 0.75,
            'skipped_steps': {'reference': 0, 'controller': 20, 'command_filter': 4}}))
        return 1.5, {}, {'recorder': 'exit 1: a reason'}
    monkeypatch.setattr(run, 'run_processes', run_processes)
    figures = run.free_running_processes(7)('params.yaml', 0.2, tmp_path)
    assert calls == [('params.yaml', 0.2, tmp_path / 'bag', '7',
                      {'lockstep': 'false', 'real_time_factor': '1.0'})]
    assert (figures['steps'], figures['share'], figures['late']) == (200, 0.1, 0.25)
    assert figures['skipped'] == {'reference': 0, 'controller': 20, 'command_filter': 4}
    assert figures['problem'] == 'recorder: exit 1: a reason'


def test_a_ros_domain_id_the_bench_cannot_use_is_one_line(tmp_path, capfd, monkeypatch):
    for value in ('abc', '300'):
        monkeypatch.setenv('ROS_DOMAIN_ID', value)
        status, _out, err = bench(capfd, '--quick', '--json', str(tmp_path / 'bench.json'))
        lines = err.splitlines()
        assert (status, len(lines)) == (2, 1), err
        assert lines[0].startswith(f'arm-ftc bench: ROS_DOMAIN_ID={value!r}: '), lines
        assert 'an integer in 0..101' in lines[0], lines
        assert not (tmp_path / 'bench.json').exists()


@pytest.mark.parametrize('environ, domain', [
    ({}, None), ({'ROS_DOMAIN_ID': ''}, None), ({'ROS_DOMAIN_ID': '0'}, 0),
    ({'ROS_DOMAIN_ID': '101'}, 101), ({'ROS_DOMAIN_ID': '007'}, 7)])
def test_the_bench_takes_the_ros_domain_id_it_is_given(environ, domain):
    from arm_ftc.benchmark.run import bench_domain, requested_domain
    assert requested_domain(environ) == domain
    if domain is not None:
        assert bench_domain(environ) == (domain, 'ROS_DOMAIN_ID')


@pytest.mark.parametrize('value', ['-1', '102', '1.5', ' 5', '0x10', '\u0665'])
def test_the_bench_refuses_any_other_ros_domain_id(value):
    from arm_ftc.benchmark.run import requested_domain
    from arm_ftc.parameters import ConfigError
    with pytest.raises(ConfigError, match=r'^ROS_DOMAIN_ID=.*: .* an integer in 0\.\.101 '):
        requested_domain({'ROS_DOMAIN_ID': value})


def test_an_unknown_example_is_one_line_naming_the_examples(capfd):
    with pytest.raises(SystemExit) as stop:
        main(['bench', '--example', 'example3_proposed'])
    lines = capfd.readouterr().err.splitlines()
    assert (stop.value.code, len(lines)) == (2, 1), lines
    assert lines[0].startswith('arm-ftc bench: argument --example: '), lines
    assert all(name in lines[0] for name in ('example3_proposed',) + EXAMPLES), lines


def test_a_base_that_is_no_checkout_is_one_line(tmp_path, capfd):
    status, _out, err = bench(capfd, '--base', str(tmp_path / 'nowhere'),
                              '--json', str(tmp_path / 'b.json'))
    assert status == 2
    assert err.strip().splitlines() == [
        f"arm-ftc bench: --base '{tmp_path / 'nowhere'}': not a checkout of arm_ftc "
        '(no arm_ftc/blocks.py in it); make one with `git worktree add DIR COMMIT`']
    assert not (tmp_path / 'b.json').exists()
