"""The study files that test_study.py and test_study_batch.py write, and what they share."""
from conftest import CONFIG
import yaml

# Baseline case I: the proposed controller without its finite-time terms.
BASELINE = {'controller.phi1': 0.0, 'controller.phi2': 0.0, 'controller.kappa1': 0.0}


def write_study(folder, name, document):
    """Write the study `document`, named `name`, to folder/NAME.yaml; return the path."""
    path = folder / f'{name}.yaml'
    path.write_text(yaml.safe_dump({'name': name, **document}, sort_keys=False))
    return path


def two_run_study(folder, name, duration, start):
    """Write a study of two runs: both controllers at one random backlash, Sl = -Sr."""
    return write_study(folder, name, {
        'base': str(CONFIG / 'example1_proposed.yaml'),
        'controllers': {'proposed': {}, 'baseline_case1': BASELINE},
        'vary': {'plant.backlash.right': {'uniform': [0.5, 2.0]},
                 'plant.backlash.left': {'same_as': 'plant.backlash.right', 'scale': -1.0}},
        'random': {'samples': 1, 'seed': 3},
        'set': {'duration': duration},
        'metrics': {'start': start},
    })
