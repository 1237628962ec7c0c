"""tools/mujoco_robustness_table.py, the script behind docs/mujoco.md's robustness tables."""
import csv
import importlib
from pathlib import Path
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ('run', 'controller', 'plant.mujoco.damping', 'status', 'settling_time', 'settled',
          'steady_rms')


@pytest.fixture(scope='module')
def tool():
    sys.path.insert(0, str(ROOT / 'tools'))
    try:
        yield importlib.import_module('mujoco_robustness_table')
    finally:
        sys.path.remove(str(ROOT / 'tools'))


def test_a_row_per_level_a_column_per_controller(tool, tmp_path):
    rows = [(0, 'proposed', 0.0, 'ok', 1.039, 'true', 0.019483396),
            (1, 'baseline_case1', 0.0, 'ok', 'inf', 'false', 0.14236813),
            (2, 'baseline_case3', 0.0, 'ok', 18.75, 'true', 0.04003),
            (3, 'proposed', 50.0, 'timeout', '', '', ''),
            (4, 'baseline_case1', 50.0, 'ok', 'inf', 'false', 0.8558)]
    path = tmp_path / 'results.csv'
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(FIELDS)
        writer.writerows(rows)
    assert tool.table('damping', path).splitlines() == [
        '| damping | proposed | baseline I | baseline III |',
        '| --- | --- | --- | --- |',
        '| 0 | 0.01948 (1.04 s) | 0.1424 (never) | 0.04003 (18.8 s) |',
        '| 50 | timeout | 0.8558 (never) | not run |']


def test_the_docs_hold_its_table_heads(tool):
    """docs/mujoco.md's robustness section is the tool's output: its heads are there."""
    text = (ROOT / 'docs' / 'mujoco.md').read_text()
    for term in tool.TERMS:
        assert f'| {term} | proposed | baseline I | baseline III |' in text
    assert 'tools/mujoco_robustness_table.py' in text
