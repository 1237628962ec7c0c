"""The urdf.* parameters and the URDF configurations: declared, validated, one line each."""
from pathlib import Path

from arm_ftc.cli import main
from arm_ftc.core.models import Puma560ShoulderElbow, TwoLinkArm
from arm_ftc.parameters import (
    ConfigError,
    load_parameter_file,
    resolve,
    to_parameter_file,
)
import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
CLOSED_FORM = {'example1': TwoLinkArm, 'example2': Puma560ShoulderElbow}
RUNS = ('proposed', 'baseline_case1', 'baseline_case2', 'baseline_case3')


def given(name='example2_urdf_proposed', **overrides):
    values = load_parameter_file(CONFIG / f'{name}.yaml')
    values.update(overrides)
    return values


@pytest.mark.parametrize('example', ['example1', 'example2'])
@pytest.mark.parametrize('run', RUNS)
def test_urdf_config_is_the_closed_form_config_but_for_the_model(example, run):
    """Every parameter but the model's is the closed-form config's; theta^(0) and theta too."""
    urdf = resolve(given(f'{example}_urdf_{run}'))
    closed = resolve(given(f'{example}_{run}'))
    assert urdf['model'] == 'urdf' and type(closed.model) is CLOSED_FORM[example]
    assert urdf.model.parameter_names == closed.model.parameter_names
    np.testing.assert_allclose(urdf.model.theta, closed.model.theta, rtol=1e-12)
    for name, value in closed.items():
        if name == 'model' or name.startswith('urdf.'):
            continue
        if name == 'controller.initial_estimate':  # theta/2 written out to 11 digits
            np.testing.assert_allclose(urdf[name], value, rtol=1e-10)
        else:
            np.testing.assert_array_equal(urdf[name], value, err_msg=name)


@pytest.mark.parametrize('run', RUNS)
def test_six_joint_configs_resolve(run):
    config = resolve(given(f'puma560_six_{run}'))
    assert config.model.joint_names == tuple(f'joint{j}' for j in range(1, 7))
    assert config.model.p == 40
    np.testing.assert_allclose(config['controller.initial_estimate'], config.model.theta / 2)
    assert config['plant.backlash.right'].shape == (6,)
    # Remark 3 holds for the proposed gains; the baselines break it (kappa1 = 0), as the paper's
    # The published inertia of link 3 breaks the triangle inequality (urdf/puma560.urdf).
    inertia, others = config.warnings[:1], config.warnings[1:]
    assert len(inertia) == 1 and inertia[0].startswith("link 'link3' <inertia>: principal")
    assert (others == []) == (run == 'proposed'), config.warnings


def test_initial_estimate_as_a_factor_of_theta():
    config = resolve(given('example1_proposed', **{'controller.initial_estimate': 0.25}))
    np.testing.assert_array_equal(config['controller.initial_estimate'], 0.25 * TwoLinkArm().theta)
    config = resolve(given(**{'controller.initial_estimate': 1}))
    np.testing.assert_array_equal(config['controller.initial_estimate'], config.model.theta)


def test_the_resolved_file_reproduces_the_run(tmp_path):
    config = resolve(given())
    path = tmp_path / 'again.yaml'
    path.write_text(to_parameter_file(config))
    again = resolve(load_parameter_file(path))
    for name, value in config.items():
        if name in again:
            np.testing.assert_array_equal(again[name], value, err_msg=name)


def test_the_urdf_file_is_found_in_the_share_directory_from_anywhere(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resolve(given()).model.joint_names == ('joint2', 'joint3')
    absolute = str(ROOT / 'urdf' / 'puma560.urdf')
    assert resolve(given(**{'urdf.file': absolute})).model.n == 2


BAD = [
    ({'urdf.file': ''}, "parameter 'urdf.file' = '': is required with model urdf"),
    ({'urdf.file': 'urdf/nothing.urdf'}, "parameter 'urdf.file' = 'urdf/nothing.urdf': no such"),
    ({'urdf.joints': ['joint2', 'elbow']},
     "parameter 'urdf.joints' = ['joint2', 'elbow']: 'elbow' is not a movable joint"),
    ({'urdf.joints': 'joint2'}, "parameter 'urdf.joints' = 'joint2': must be a list of strings"),
    ({'urdf.locked_positions': [0.0, 0.0]},
     "parameter 'urdf.locked_positions' = [0.0, 0.0]: must have one entry per locked joint"),
    ({'urdf.gravity': [0.0, -9.81]}, "parameter 'urdf.gravity' = [0.0, -9.81]: must have 3"),
    ({'urdf.armature': [1.0, -1.0]}, "parameter 'urdf.armature' = [1.0, -1.0]: must be >= 0"),
    ({'urdf.armature': [1.0]}, "parameter 'urdf.armature' = [1.0]: must have one entry per "
                               'controlled joint (2: joint2, joint3)'),
    ({'urdf.parameters': 'all'}, "parameter 'urdf.parameters' = 'all': must be one of base, "
                                 'full, puma560, two_link'),
    ({'urdf.parameters': 'two_link'}, "parameter 'urdf.parameters' = 'two_link': the URDF's "
                                      "dynamics is not that of model 'two_link'"),
    ({'controller.initial_estimate': [0.5, 0.5]},
     "parameter 'controller.initial_estimate' = [0.5, 0.5]: must be one number (a factor of "
     'theta) or have one entry per model parameter (7: m11_const'),
    ({'controller.initial_estimate': float('nan')},
     "parameter 'controller.initial_estimate' = nan: must be finite"),
]


@pytest.mark.parametrize('overrides, message', BAD, ids=[next(iter(o)) for o, _ in BAD])
def test_bad_urdf_parameters_are_one_line(overrides, message):
    with pytest.raises(ConfigError) as error:
        resolve(given(**overrides))
    assert str(error.value).startswith(message), str(error.value)
    assert '\n' not in str(error.value)


def test_a_broken_urdf_file_is_one_line(tmp_path):
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="x"><link name="a"/><joint name="j" type="revolute">'
                      '<parent link="a"/><child link="b"/></joint><link name="b"><inertial>'
                      '<mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" '
                      'iyz="0"/></inertial></link></robot>')
    with pytest.raises(ConfigError) as error:
        resolve(given(**{'urdf.file': str(broken)}))
    text = str(error.value)
    assert text.startswith(f"parameter 'urdf.file' = '{broken}': not a valid URDF (Joint [j] "
                           'is of type REVOLUTE but it does not specify limits'), text


def test_the_command_line_exits_2_with_one_line(tmp_path, monkeypatch, capsys):
    """In-process: main's status is the process's; test_bad_input runs the processes."""
    path = tmp_path / 'bad.yaml'
    document = yaml.safe_load((CONFIG / 'example2_urdf_proposed.yaml').read_text())
    document['/**']['ros__parameters']['urdf']['joints'] = ['joint2', 'joint7']
    path.write_text(yaml.safe_dump(document))
    monkeypatch.chdir(tmp_path)
    assert main(['loop', '--params-file', str(path), '--duration', '0.01']) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "arm-ftc loop: parameter 'urdf.joints' = ['joint2', 'joint7']: 'joint7' is not a movable "
        'joint of the URDF (movable: joint1, joint2, joint3, joint4, joint5, joint6)']
