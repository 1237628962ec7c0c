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
    table = tool.study(['example1_proposed', 'example2_baseline_case3'], [0.002, 0.001], duration=1.5,
                       steady_from=1.0, perturbations=(1e-3,), out=lines.append)
    assert set(table) == {(n, h) for n in ('example1_proposed',
               'example2_baseline_case3') for h in (0.002, 0.001)}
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
    assert '+' in rows[1] or '-' in rows[1].split()[-2]   # dRMS against the 2 ms row


def test_the_same_in_worker_processes(tool):
    serial = tool.study(
    ['example1_proposed'],
    [0.002],
    1.2,
    1.0,
    (),
    workers=1,
     out=lambda _: None)
    parallel = tool.study(
    ['example1_proposed'],
    [0.002],
    1.2,
    1.0,
    (),
    workers=2,
     out=lambda _: None)
    assert serial[('example1_proposed', 0.002)][0]['rms'] == parallel[(
        'example1_proposed', 0.002)][0]['rms']


def test_an_unknown_configuration_is_one_clear_error(tool, capsys):
    with pytest.raises(SystemExit) as stop:
        tool.main(['--configs', 'example3_proposed'])
    assert stop.value.code == 2
    assert 'no configuration config/example3_proposed.yaml' in capsys.readouterr().err
