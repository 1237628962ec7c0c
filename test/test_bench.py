"""`arm-ftc bench --quick` runs and writes every figure: a smoke test, no timing is asserted."""
import json
import re
import subprocess
import sys

from arm_ftc import topics
from conftest import ros_domain_id, subprocess_env
import pytest

EXAMPLES = ('example1_proposed', 'example2_proposed')
PER_EXAMPLE = {
    'core': ('steps_per_second',),
    'graph': ('steps_per_second', 'real_time_factor', 'time_per_step_ratio_to_core', 'transport'),
    'graph_dds': ('steps_per_second', 'real_time_factor', 'time_per_step_ratio_to_core',
                  'transport'),
    'processes': ('steps_per_second', 'real_time_factor', 'time_per_step_s', 'complete',
                  'placement_independent', 'ros_domain_id'),
    'split': ('in_process_steps_per_second', 'direct_steps_per_second', 'added_steps_per_second',
              'processes_steps_per_second', 'ratio_to_core_bound'),
    'memory': ('short_peak_rss_mib', 'long_peak_rss_mib', 'ratio'),
}
# the recorder alone: mcap's Writer in-process, and BackgroundBagWriter handing over and closed
RECORDER_RATES = ('messages_per_second', 'background_handover_messages_per_cpu_second',
                  'background_messages_per_second')
TARGETS = {'graph_steps_per_second', 'graph_to_core_time_per_step', 'processes_steps_per_second',
           'memory_ratio', 'report_seconds', 'six_graph_to_six_core', 'six_graph_to_two_graph',
           'chain7_to_chain2', 'real_time_skipped'}
ARMS = ('example1_proposed', 'example2_proposed', 'puma560_six_proposed', 'chain2', 'chain7')


def bench(folder, *arguments, **env):
    """Run `arm-ftc bench ARGUMENTS` in `folder`, with `env` added to the environment."""
    # a quick bench is a few dozen short runs and child processes: a minute on a loaded machine
    return subprocess.run([sys.executable, '-m', 'arm_ftc.cli', 'bench', *arguments],
                          cwd=folder, env=subprocess_env(**env), capture_output=True, text=True,
                          timeout=600)


def test_quick_bench_writes_every_field(tmp_path):
    """Every section of one example, on the ROS_DOMAIN_ID it is given."""
    # example 2, since the six-joint section runs example 1's graph beside its own anyway
    out, example, domain = tmp_path / 'bench.json', EXAMPLES[1], ros_domain_id()
    run = bench(tmp_path, '--quick', '--repeats', '1', '--example', example, '--json', str(out),
                ROS_DOMAIN_ID=str(domain))
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    results = json.loads(out.read_text())
    # the table shows each target's verdict, as the JSON has it
    verdicts = re.findall(r' (PASS|FAIL)\b', run.stdout)
    assert sorted(verdicts) == sorted('PASS' if t['pass'] else 'FAIL' for t in results['targets'])
    assert results['quick'] is True and results['repeats'] == 1
    assert (results['ros_domain_id'], results['ros_domain_from']) == (domain, 'ROS_DOMAIN_ID')
    assert list(results['examples']) == [example]
    figures = results['examples'][example]
    assert figures['control_period_s'] == 0.001
    for section, keys in PER_EXAMPLE.items():
        for key in keys:
            assert key in figures[section], (section, key)
    assert (figures['graph']['transport'], figures['graph_dds']['transport']) == (
        'in_process', 'dds')
    assert figures['processes']['ros_domain_id'] == domain
    assert isinstance(figures['processes']['complete'], bool)
    assert isinstance(figures['processes']['placement_independent'], bool)
    split = figures['split']
    for key in ('in_process_steps_per_second', 'direct_steps_per_second',
                'processes_steps_per_second'):
        assert split[key] > 0, (key, split)
    assert split['ratio_to_core_bound'] > 1
    recorder = results['recorder']
    assert recorder['topics'] == len(topics.TOPICS)
    assert recorder['messages'] == recorder['steps'] * recorder['topics']
    for key in RECORDER_RATES:  # each figure in the JSON, and as the table prints it
        assert recorder[key] > 0, (key, recorder)
        assert f' {recorder[key]:,.0f}\n' in run.stdout, key
    assert recorder['background_start_up_s'] > 0
    assert recorder['background_same_bytes'] is True
    for key in ('seconds', 'peak_rss_mib', 'messages'):
        assert key in results['report'], key
    assert tuple(results['arms']['arms']) == ARMS
    for figures in results['arms']['arms'].values():
        assert figures['head_cpu_us'] > 0 and figures['head_wall_us'] > 0
    assert results['arms']['head_cpu_chain7_to_chain2'] > 0
    for placement in ('one_process', 'processes'):
        run = results['real_time'][placement]['runs'][0]
        assert run['steps'] > 0 and set(run['skipped']) >= {'controller'}, run
        assert 0 <= run['share'] <= 1 and 0 <= run['late'] <= 1, run
    assert {t['target'] for t in results['targets']} == TARGETS
    assert all(isinstance(t['pass'], bool) for t in results['targets'])


@pytest.mark.parametrize('value', ['abc', '300'])
def test_a_ros_domain_id_the_bench_cannot_use_is_one_line(tmp_path, value):
    run = bench(tmp_path, '--quick', '--json', str(tmp_path / 'bench.json'),
                ROS_DOMAIN_ID=value)
    lines = run.stderr.splitlines()
    assert (run.returncode, len(lines)) == (2, 1), run.stderr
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


def test_an_unknown_example_is_one_line_naming_the_examples(tmp_path):
    run = bench(tmp_path, '--example', 'example3_proposed')
    lines = run.stderr.splitlines()
    assert (run.returncode, len(lines)) == (2, 1), run.stderr
    assert lines[0].startswith('arm-ftc bench: argument --example: '), lines
    assert all(name in lines[0] for name in ('example3_proposed',) + EXAMPLES), lines


def test_a_base_that_is_no_checkout_is_one_line(tmp_path):
    run = bench(tmp_path, '--base', str(tmp_path / 'nowhere'), '--json', str(tmp_path / 'b.json'))
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert lines == [f"arm-ftc bench: --base '{tmp_path / 'nowhere'}': not a checkout of arm_ftc "
                     '(no arm_ftc/blocks.py in it); make one with `git worktree add DIR COMMIT`']
    assert not (tmp_path / 'b.json').exists()
