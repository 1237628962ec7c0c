"""Strict reading of a URDF: each bad input is one line naming the element, never a crash."""
from arm_ftc.cli import main
from arm_ftc.core.models import make_model
from arm_ftc.core.models.urdf_text import MAX_DEPTH, MAX_LINKS, MAX_MOVABLE, read_urdf
from arm_ftc.core.models.urdf_text import UrdfError
import pytest
from urdf_arms import gripper, joint, LIMIT, link, robot, two_joints

MASS_37 = link('link2').replace('<mass value="1.0"/>', '<mass value="3,7"/>')


def chain(links, movable=None):
    parts = ['<link name="l0"/>']
    for i in range(1, links):
        kind = 'revolute' if movable is None or i <= movable else 'fixed'
        parts += [joint(f'j{i}', f'l{i - 1}', f'l{i}', kind), link(f'l{i}')]
    return robot(*parts)


BAD = [
    ('malformed number', two_joints(link2=MASS_37),
     """link 'link2' <mass value="3,7">: value '3,7' is not a number"""),
    ('zero mass', two_joints(link2=link('link2', 0.0)),
     """link 'link2' <mass value="0.0">: the mass must be > 0 kg"""),
    ('negative mass', two_joints(link2=link('link2', -1.0)),
     """link 'link2' <mass value="-1.0">: the mass must be > 0 kg"""),
    ('nan mass', two_joints(link2=link('link2', 'nan')),
     """link 'link2' <mass value="nan">: value 'nan' is not a number"""),
    ('negative moment', two_joints(link1=link('link1', inertia=(0.1, -0.1, 0.1))),
     "link 'link1' <inertia>: not positive semi-definite (principal moments -0.1, 0.1, 0.1"),
    ('off-diagonal', two_joints(link1=link('link1').replace('ixy="0"', 'ixy="0.5"')),
     "link 'link1' <inertia>: not positive semi-definite (principal moments -0.49"),
    ('zero axis', two_joints(joint2=joint('joint2', 'link1', 'link2', axis=(0, 0, 0))),
     """joint 'joint2' <axis xyz="0 0 0">: the axis is zero"""),
    ('axis of two numbers', two_joints(
        joint2=joint('joint2', 'link1', 'link2').replace('<axis xyz="0.0 0.0 1.0"/>',
                                                         '<axis xyz="0 1"/>')),
     """joint 'joint2' <axis xyz="0 1">: xyz must be three numbers"""),
    ('no inertial', two_joints(link2='<link name="link2"/>'),
     "joint 'joint2' moves link 'link2', which has no <inertial>"),
    ('floating', two_joints(joint1=joint('joint1', 'base', 'link1', 'floating')),
     "joint 'joint1' is floating: it cannot be controlled by joint torques"),
    ('planar', two_joints(joint2=joint('joint2', 'link1', 'link2', 'planar')),
     "joint 'joint2' is planar: it cannot be controlled by joint torques"),
    ('unknown type', two_joints(joint2=joint('joint2', 'link1', 'link2', 'ball')),
     "joint 'joint2': type 'ball' is not a URDF joint type"),
    ('two parents', two_joints(link3=link('link3'),
                               joint3=joint('joint3', 'link3', 'link2'),
                               joint4=joint('joint4', 'base', 'link3')),
     "link 'link2' is the child of joints 'joint2' and 'joint3': a URDF is a tree"),
    ('two roots', two_joints(other='<link name="other"/>'),
     "the links must form one tree with one root; links without a parent joint: 'base', "
     "'other'"),
    ('no movable joint', robot('<link name="a"/>', joint('j', 'a', 'b', 'fixed'), link('b')),
     'no movable joint (revolute, continuous or prismatic): nothing to control'),
    ('unknown link', two_joints(joint2=joint('joint2', 'link1', 'link9')),
     "joint 'joint2': child link 'link9' is not a <link> of the URDF"),
    ('not xml', '<robot name="a"><link name="a">', 'not a valid URDF (XML: '),
    ('not a robot', '<sdf version="1.6"/>', 'not a valid URDF: the root element is <sdf>'),
    ('5,000 links', chain(5000, movable=6), f'5000 links: more than an arm has ({MAX_LINKS}'),
    ('deep chain', chain(MAX_DEPTH + 10, movable=6),
     f'a chain of more than {MAX_DEPTH} links'),
    ('1,000 joints', chain(MAX_MOVABLE + 2),
     f'{MAX_MOVABLE + 1} movable joints: more than an arm has ({MAX_MOVABLE} at most)'),
    ('mimic of nothing', two_joints(joint2=joint('joint2', 'link1', 'link2',
                                                 extra='<mimic joint="joint7"/>')),
     """joint 'joint2' <mimic joint="joint7">: no joint of that name"""),
    ('limit', two_joints(joint2=joint('joint2', 'link1', 'link2').replace(
        LIMIT, '<limit lower="-1" upper="1" effort="1e" velocity="1"/>')),
     "joint 'joint2' <limit lower=\"-1\" upper=\"1\" effort=\"1e\" velocity=\"1\">: effort "
     "'1e' is not a number"),
]


@pytest.mark.parametrize('text, message', [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_a_bad_urdf_is_one_line_naming_the_element(text, message):
    with pytest.raises(UrdfError) as error:
        read_urdf(text)
    assert str(error.value).startswith(message), str(error.value)
    assert '\n' not in str(error.value)
    assert error.value.option == 'file'


def test_a_too_large_file_is_refused_before_parsing():
    with pytest.raises(UrdfError, match='bytes: larger than any arm'):
        read_urdf('<robot name="a">' + ' ' * (9 << 20) + '</robot>')


def test_triangle_inequality_is_a_warning_naming_the_link():
    tree = read_urdf(two_joints(link1=link('link1', inertia=(0.01, 0.01, 0.05))))
    assert len(tree.warnings) == 1
    assert tree.warnings[0].startswith("link 'link1' <inertia>: principal moments 0.01, 0.01, "
                                       '0.05 kg m^2 break the triangle inequality')
    assert make_model('urdf', urdf=two_joints()).warnings == []


def test_a_joint_that_moves_no_inertia_is_refused():
    point = link('link2', inertia=(0.0, 0.0, 0.0), com=(0.0, 0.0, 0.0))
    text = two_joints(joint2=joint('joint2', 'link1', 'link2', xyz=(0, 0, 0), axis=(0, 1, 0)),
                      link2=point, link1=link('link1', com=(0.0, 0.0, 0.0),
                                              inertia=(0.0, 0.0, 0.0)))
    with pytest.raises(UrdfError, match=r"M\(q = 0\) is singular: joint 'joint1' moves"):
        make_model('urdf', urdf=text)


def test_controlled_joints_must_form_one_chain():
    text = two_joints(joint3=joint('joint3', 'link1', 'link3', axis=(1, 0, 0)),
                      link3=link('link3'))
    with pytest.raises(UrdfError) as error:
        make_model('urdf', urdf=text)
    assert str(error.value).startswith("'joint2' and 'joint3' are on different branches")
    assert error.value.option == 'joints'
    model = make_model('urdf', urdf=text, joints=['joint1', 'joint2'])
    assert model.joint_names == ('joint1', 'joint2')
    assert model.state_names == ('joint1', 'joint2', 'joint3')


def test_a_mimic_joint_is_not_controlled():
    with pytest.raises(UrdfError, match="'finger2' mimics 'finger1', which drives it"):
        make_model('urdf', urdf=gripper(), joints=['joint1', 'joint2', 'finger1', 'finger2'])
    assert make_model('urdf', urdf=gripper()).joint_names == ('joint1', 'joint2', 'finger1')


def test_the_command_line_exits_2_naming_the_element(tmp_path, monkeypatch, capsys):
    """In-process: main's status is the process's; test_bad_input runs the processes."""
    (tmp_path / 'arm.urdf').write_text(two_joints(link2=MASS_37))
    (tmp_path / 'arm.yaml').write_text(
        '/**:\n  ros__parameters:\n    model: urdf\n    urdf:\n'
        f"      file: {tmp_path / 'arm.urdf'}\n")
    monkeypatch.chdir(tmp_path)
    status = main(['loop', '--params-file', str(tmp_path / 'arm.yaml'), '--duration', '0.01'])
    err = capsys.readouterr().err
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('arm-ftc loop: parameter'), lines
    assert """link 'link2' <mass value="3,7">: value '3,7' is not a number""" in lines[0]
