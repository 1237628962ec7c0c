"""Where urdf.file is found (package://, file://, the parameter file's folder) and xacro files."""
from pathlib import Path

from arm_ftc.cli import main
from arm_ftc.parameters import ConfigError, load_parameter_file, resolve
import pytest
from urdf_arms import gripper, two_joints, XACRO
import yaml

ROOT = Path(__file__).resolve().parents[1]


def params(folder, urdf, **more):
    """Write a parameter file of a URDF run in `folder` (the paper's Example 2, n joints)."""
    document = yaml.safe_load((ROOT / 'config' / 'example2_urdf_proposed.yaml').read_text())
    run = document['/**']['ros__parameters']
    run['urdf'] = {'file': urdf, 'parameters': 'base', **more}
    path = Path(folder) / 'run.yaml'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(document))
    return path


def model_of(path, overrides=None):
    given = load_parameter_file(path)
    given.update(overrides or {})
    return resolve(given, sections=('run',)).model


def test_a_relative_file_is_from_the_parameter_files_folder(tmp_path, monkeypatch):
    (tmp_path / 'arms').mkdir()
    (tmp_path / 'arms' / 'gripper.urdf').write_text(gripper())
    path = params(tmp_path / 'arms', 'gripper.urdf')
    monkeypatch.chdir(tmp_path)  # not the parameter file's folder
    model = model_of(path)
    assert model.joint_names == ('joint1', 'joint2', 'finger1')
    assert load_parameter_file(path)['urdf.file'] == str(tmp_path / 'arms' / 'gripper.urdf')


def test_a_package_file_is_never_shadowed_by_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / 'urdf').mkdir()
    (tmp_path / 'urdf' / 'puma560.urdf').write_text(two_joints())
    monkeypatch.chdir(tmp_path)
    shipped = load_parameter_file(ROOT / 'config' / 'example2_urdf_proposed.yaml')
    assert resolve(shipped, sections=('run',)).model.joint_names == ('joint2', 'joint3')
    # a file only the working directory has is still found from there (-p urdf.file:=...)
    (tmp_path / 'mine.urdf').write_text(two_joints())
    given = dict(shipped, **{'urdf.file': 'mine.urdf', 'urdf.joints': [],
                             'urdf.locked_positions': [], 'urdf.parameters': 'base'})
    assert resolve(given, sections=('run',)).model.joint_names == ('joint1', 'joint2')


def test_package_and_file_uris_resolve_as_ros_does(tmp_path):
    shipped = load_parameter_file(ROOT / 'config' / 'example2_urdf_proposed.yaml')
    for uri in ('package://arm_ftc/urdf/puma560.urdf', f"file://{ROOT / 'urdf/puma560.urdf'}"):
        assert resolve(dict(shipped, **{'urdf.file': uri}), sections=('run',)).model.n == 2
    with pytest.raises(ConfigError, match="package 'no_such_pkg' is not found"):
        resolve(dict(shipped, **{'urdf.file': 'package://no_such_pkg/a.urdf'}), ('run',))
    with pytest.raises(ConfigError, match='no such file, in that package'):
        resolve(dict(shipped, **{'urdf.file': 'package://arm_ftc/urdf/none.urdf'}), ('run',))


def test_a_directory_is_not_a_urdf(tmp_path):
    (tmp_path / 'arm').mkdir()
    with pytest.raises(ConfigError) as error:
        model_of(params(tmp_path, 'arm'))
    assert str(error.value) == (
        f"parameter 'urdf.file' = '{tmp_path / 'arm'}': '{tmp_path / 'arm'}' is a directory; "
        'name the URDF file in it')


def test_a_xacro_file_is_expanded_with_its_arguments(tmp_path):
    (tmp_path / 'arm.urdf.xacro').write_text(XACRO)
    path = params(tmp_path, 'arm.urdf.xacro')
    model = model_of(path)
    assert model.joint_names == ('joint1', 'joint2', 'joint3')
    assert '<mass value="2.0"/>' in model.description and 'xacro:' not in model.description
    two = model_of(path, {'urdf.xacro_args': ['links:=2', 'mass:=1.5']})
    assert two.joint_names == ('joint1', 'joint2')
    assert two.full_theta[0] == 1.5  # link 1's mass
    with pytest.raises(ConfigError, match=r"parameter 'urdf.xacro_args' = \['links'\]: 'links' "
                                          'is not name:=value'):
        model_of(path, {'urdf.xacro_args': ['links']})


def test_a_broken_xacro_is_one_line(tmp_path):
    (tmp_path / 'arm.xacro').write_text(XACRO.replace('${m * 0.01}', '${mass_typo * 0.01}'))
    with pytest.raises(ConfigError) as error:
        model_of(params(tmp_path, 'arm.xacro'))
    assert str(error.value).startswith(
        f"parameter 'urdf.file' = '{tmp_path / 'arm.xacro'}': xacro cannot expand it (name "
        "'mass_typo' is not defined")
    assert '\n' not in str(error.value)


def test_the_command_line_takes_xacro_arguments(tmp_path, monkeypatch, capsys):
    """In-process: main's status is the process's; test_bad_input runs the processes."""
    (tmp_path / 'arm.urdf.xacro').write_text(XACRO)
    path = params(tmp_path, 'arm.urdf.xacro')
    monkeypatch.chdir(tmp_path)
    status = main(['loop', '--params-file', str(path), '--duration', '0.01',
                   '--xacro-arg', 'links:=2', '--xacro-arg', 'mass:=x'])
    assert status == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(  # mass:=x reached xacro
        f"arm-ftc loop: parameter 'urdf.file' = '{tmp_path / 'arm.urdf.xacro'}': xacro cannot "
        "expand it (can't multiply sequence by non-int"), lines
