"""`arm-ftc bench --quick` runs and writes every figure: a smoke test, no timing is asserted."""
import json
import re
import subprocess
import sys

from arm_ftc import topics
from conftest import subprocess_env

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
           'memory_ratio', 'report_seconds', 'six_graph_to_six_core', 'six_graph_to_two_graph'}


def test_quick_bench_writes_every_field(tmp_path):
    out = tmp_path / 'bench.json'
    # a quick bench is a few dozen short runs and child processes: minutes on a loaded machine
    run = subprocess.run([sys.executable, '-m', 'arm_ftc.cli', 'bench', '--quick',
                          '--repeats', '1', '--json', str(out)], cwd=tmp_path,
                         env=subprocess_env(), capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    results = json.loads(out.read_text())
    # the table shows each target's verdict, as the JSON has it
    verdicts = re.findall(r' (PASS|FAIL)\b', run.stdout)
    assert sorted(verdicts) == sorted('PASS' if t['pass'] else 'FAIL' for t in results['targets'])
    assert results['quick'] is True and results['repeats'] == 1
    assert 0 <= results['ros_domain_id'] <= 101
    assert set(results['examples']) == set(EXAMPLES)
    for example in EXAMPLES:
        figures = results['examples'][example]
        assert figures['control_period_s'] == 0.001
        for section, keys in PER_EXAMPLE.items():
            for key in keys:
                assert key in figures[section], (example, section, key)
        assert (figures['graph']['transport'], figures['graph_dds']['transport']) == (
            'in_process', 'dds')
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
    assert {t['target'] for t in results['targets']} == TARGETS
    assert all(isinstance(t['pass'], bool) for t in results['targets'])
