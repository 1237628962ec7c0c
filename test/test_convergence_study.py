"""tools/convergence_study.py, the script behind the README's step-size figures."""
import importlib
from pathlib import Path
import sys

import pytest

TOOLS = Path(__file__).resolve().parents[1] / 'tools'


@pytest.fixture(scope='module')
def tool():
    # Imported by name, so that worker processes (spawned, with this sys.path) can import it too.
    sys.path.insert(0, str(TOOLS))
    try:
        yield importlib.import_module('convergence_study')
    finally:
        sys.path.remove(str(TOOLS))


def test_a_table_per_configuration_with_the_range_over_perturbed_starts(tool):
    lines = []
    names = ('example1_proposed', 'example2_baseline_case3')
    table = tool.study(list(names), [0.002, 0.001], duration=1.5, steady_from=1.0,
                       perturbations=(1e-3,), out=lines.append)
    assert set(table) == {(n, h) for n in names for h in (0.002, 0.001)}
    for runs in table.values():
        assert [r['perturbation'] for r in runs] == [0.0, 1e-3]
        assert all(not r['stopped'] and r['rms'] > 0 for r in runs)
    # a 1e-3 rad change of q(0) is not forgotten by t = 1 s in Example 1: the range is a range
    first = table[('example1_proposed', 0.001)]
    assert first[0]['rms'] != first[1]['rms']
    rows = [line for line in lines if line.strip().startswith(('2 ', '1 '))]
    assert len(rows) == 4
    low, high = sorted(r['rms'] for r in first)
    assert f'{low:.4e}-{high:.4e}' in rows[1]
    change = first[0]['rms'] - table[('example1_proposed', 0.002)][0]['rms']
    assert rows[1].split()[-2] == f'{change:+.3e}', rows[1]   # dRMS against the 2 ms row


def test_the_same_in_worker_processes(tool):
    def rms(workers):
        table = tool.study(['example1_proposed'], [0.002], 1.2, 1.0, (), workers=workers,
                           out=lambda _: None)
        return table[('example1_proposed', 0.002)][0]['rms']

    assert rms(1) == rms(2)


def test_an_unknown_configuration_is_one_clear_error(tool, capsys):
    with pytest.raises(SystemExit) as stop:
        tool.main(['--configs', 'example3_proposed'])
    assert stop.value.code == 2
    assert 'no configuration config/example3_proposed.yaml' in capsys.readouterr().err
