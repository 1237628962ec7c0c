"""
Print docs/mujoco.md's robustness tables from the three MuJoCo studies' results.csv.

    for term in damping frictionloss armature; do
        arm-ftc study config/studies/mujoco_${term}_example1.yaml --workers 2
    done
    python tools/mujoco_robustness_table.py [OUT_ROOT]

OUT_ROOT (default output/studies, where `arm-ftc study` writes) holds each study's folder
under its name. Each cell is a run's steady RMS OTE (rad) and, in brackets, its settling time
(0.1 rad band), 'never' when it did not settle; a run that did not end ok shows its status.
"""
import csv
from pathlib import Path
import sys

TERMS = {'damping': 'N m s/rad', 'frictionloss': 'N m', 'armature': 'kg m^2'}
CONTROLLERS = {'proposed': 'proposed', 'baseline_case1': 'baseline I',
               'baseline_case3': 'baseline III'}


def cell(row):
    """Return 'RMS (settling)' for one run of results.csv."""
    if row['status'] != 'ok':
        return row['status']
    settling = float(row['settling_time'])
    settled = f'{settling:.3g} s' if row['settled'] == 'true' else 'never'
    return f"{float(row['steady_rms']):.4g} ({settled})"


def table(term, path):
    """Return the markdown of one study's table: a row per level, a column per controller."""
    column = f'plant.mujoco.{term}'
    with open(path, newline='') as handle:
        rows = list(csv.DictReader(handle))
    levels = list(dict.fromkeys(float(r[column]) for r in rows))
    cells = {(float(r[column]), r['controller']): cell(r) for r in rows}
    lines = [f"| {term} | {' | '.join(CONTROLLERS.values())} |",
             '| --- |' + ' --- |' * len(CONTROLLERS)]
    for level in levels:
        values = [cells.get((level, name), 'not run') for name in CONTROLLERS]
        lines.append(f"| {level:g} | {' | '.join(values)} |")
    return '\n'.join(lines)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    root = Path(argv[0] if argv else 'output/studies')
    for term, unit in TERMS.items():
        name = f'mujoco_{term}_example1'
        print(f'**{term}** (`config/studies/{name}.yaml`), {unit} on both joints: steady RMS '
              'OTE (t >= 5 s), rad, and settling time (0.1 rad band)\n')
        print(table(term, root / name / 'results.csv'))
        print()
    return 0


if __name__ == '__main__':
    sys.exit(main())
