"""
Reading a URDF strictly, before Pinocchio sees it: every number, mass, inertia, axis and joint.

Pinocchio's parser (urdfdom) turns a number it cannot read into 0, accepts a negative mass or an
axis of 0 0 0, and recurses once per link (a chain of thousands of links overflows the stack).
`read_urdf` checks the text first and raises `UrdfError` with one line that names the element
and what to change; what it accepts Pinocchio reads as it is written. The rules:

* size: at most MAX_BYTES of text, MAX_LINKS links, MAX_DEPTH links from the root to any leaf
  and MAX_MOVABLE movable joints (the base-parameter QR grows with the cube of the joints);
* numbers: decimal (`3.7`, `-1e-3`), finite; vectors of three;
* an inertial has a mass > 0 and an inertia with no negative principal moment (a point mass or
  a thin rod is physical; a negative moment would make M(q) indefinite). Moments that break the
  triangle inequality I1 + I2 >= I3 cannot come from any mass distribution, but published data
  do (the PUMA 560's link 3, Armstrong et al. 1986) and M(q) stays positive definite: that is a
  warning (`UrdfTree.warnings`), not an error;
* the links form one tree: one root, each link the child of at most one joint;
* joints are revolute, continuous, prismatic or fixed (floating and planar joints cannot be
  controlled); a movable joint's axis is a non-zero vector, its child link (or a link fixed to
  it) has an inertial;
* a mimic joint follows a movable, non-mimic leader: q = multiplier q_leader + offset.

Continuous joints reach Pinocchio as revolute joints without position limits (`pinocchio_text`):
the dynamics are the same functions of the angle, and the model's q stays one angle per joint.

`expand_xacro` turns a .xacro file into URDF text with ROS's own `xacro` package, as
`xacro FILE name:=value ...` does; the expanded text is the arm's robot_description.
"""
from dataclasses import dataclass
import math
import re
import xml.etree.ElementTree as ElementTree

import numpy as np

MAX_BYTES = 8 << 20   # a URDF's text, before parsing
MAX_LINKS = 1000
MAX_DEPTH = 256       # links on the longest path from the root (Pinocchio's parser recurses)
MAX_MOVABLE = 64      # movable joints (the base parameters' QR runs on 11 columns per joint)
MOVABLE = ('revolute', 'continuous', 'prismatic')
JOINT_TYPES = MOVABLE + ('fixed',)
UNBOUNDED = 1e300     # the position limits a continuous joint gets as a revolute one
_NUMBER = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?')
_TRIANGLE_TOLERANCE = 1e-9  # relative to the largest principal moment


class UrdfError(ValueError):
    """A URDF or a model option that cannot make an arm; `option` names the offending option."""

    def __init__(self, option, message):
        super().__init__(message)
        self.option = option


def _fail(message):
    raise UrdfError('file', message)


@dataclass(frozen=True)
class Mimic:
    """q = multiplier q_leader + offset."""

    leader: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class Joint:
    """One URDF joint, as written: its type, links, axis, limits and mimic."""

    name: str
    type: str  # noqa: A003 (the URDF's attribute)
    parent: str
    child: str
    xyz: tuple      # the origin: the child link's frame in the parent's at q = 0
    rpy: tuple
    axis: tuple
    lower: float
    upper: float
    effort: float
    velocity: float
    mimic: object  # Mimic or None

    @property
    def movable(self):
        return self.type in MOVABLE

    @property
    def prismatic(self):
        return self.type == 'prismatic'


@dataclass(frozen=True)
class UrdfTree:
    """What `read_urdf` found: the robot's name, its links and joints, and Pinocchio's text."""

    name: str
    links: tuple        # in document order
    joints: dict        # name -> Joint, in document order
    root: str
    pinocchio_text: str
    warnings: tuple     # one line each: what is unphysical but simulates

    def movable(self):
        return [j.name for j in self.joints.values() if j.movable]

    def mimic_joints(self):
        return {j.name: j.mimic for j in self.joints.values() if j.mimic is not None}

    def joint_of_child(self):
        return {j.child: j for j in self.joints.values()}


def _where(element, owner):
    attributes = ' '.join(f'{k}="{v}"' for k, v in element.attrib.items())
    return f'{owner} <{element.tag}{" " if attributes else ""}{attributes}>'


def _number(element, attribute, owner, default=None):
    text = element.get(attribute)
    if text is None:
        if default is None:
            _fail(f'{_where(element, owner)}: no {attribute!r} attribute')
        return default
    if not _NUMBER.fullmatch(text.strip()):
        _fail(f'{_where(element, owner)}: {attribute} {text!r} is not a number '
              '(decimal, with a point: 3.7)')
    value = float(text)
    if not math.isfinite(value):
        _fail(f'{_where(element, owner)}: {attribute} {text!r} is not finite')
    return value


def _vector(element, attribute, owner, default=(0.0, 0.0, 0.0)):
    if element is None or element.get(attribute) is None:
        return tuple(default)
    parts = element.get(attribute).split()
    if len(parts) != 3 or not all(_NUMBER.fullmatch(p) for p in parts):
        _fail(f'{_where(element, owner)}: {attribute} must be three numbers (decimal, with a '
              'point: 0 0.5 1.2)')
    values = tuple(float(p) for p in parts)
    if not all(math.isfinite(v) for v in values):
        _fail(f'{_where(element, owner)}: {attribute} is not finite')
    return values


def _origin(parent, owner):
    origin = parent.find('origin')
    return _vector(origin, 'xyz', owner), _vector(origin, 'rpy', owner)


def _check_inertial(link, name, warnings):
    inertial = link.find('inertial')
    if inertial is None:
        return False
    owner = f'link {name!r}'
    _origin(inertial, owner)
    mass = inertial.find('mass')
    if mass is None:
        _fail(f'{owner} <inertial>: no <mass value="..."/> (kg)')
    value = _number(mass, 'value', owner)
    if value <= 0.0:
        _fail(f'{_where(mass, owner)}: the mass must be > 0 kg (a link without mass: remove '
              'its <inertial>)')
    inertia = inertial.find('inertia')
    if inertia is None:
        _fail(f'{owner} <inertial>: no <inertia ixx=... iyy=... izz=... ixy=... ixz=... iyz=.../>')
    xx, xy, xz, yy, yz, zz = (_number(inertia, key, owner) for key in
                              ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz'))
    moments = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    tolerance = _TRIANGLE_TOLERANCE * max(abs(moments).max(), 1e-300)
    if moments[0] < -tolerance:
        _fail(f'{owner} <inertia>: not positive semi-definite (principal moments '
              f'{", ".join(f"{m:.6g}" for m in moments)} kg m^2): a moment cannot be negative')
    if moments[0] + moments[1] < moments[2] - tolerance:
        warnings.append(f'{owner} <inertia>: principal moments '
                        f'{", ".join(f"{m:.6g}" for m in moments)} kg m^2 break the triangle '
                        'inequality I1 + I2 >= I3, which any mass distribution obeys: check '
                        'ixx, iyy, izz (the run goes on: M(q) is still positive definite)')
    return True


def _read_joint(element, links):
    name = element.get('name')
    if not name:
        _fail('a <joint> without a name')
    owner = f'joint {name!r}'
    kind = element.get('type')
    if kind not in JOINT_TYPES:
        can = 'only revolute, continuous, prismatic and fixed joints can be part of the arm'
        if kind in ('floating', 'planar'):
            _fail(f'{owner} is {kind}: it cannot be controlled by joint torques; {can} '
                  '(fix the base with a fixed joint)')
        _fail(f'{owner}: type {kind!r} is not a URDF joint type; {can}')
    ends = []
    for tag in ('parent', 'child'):
        end = element.find(tag)
        link = end.get('link') if end is not None else None
        if not link:
            _fail(f'{owner}: no <{tag} link="..."/>')
        if link not in links:
            _fail(f'{owner}: {tag} link {link!r} is not a <link> of the URDF')
        ends.append(link)
    xyz, rpy = _origin(element, owner)
    axis_element = element.find('axis')
    axis = _vector(axis_element, 'xyz', owner, (1.0, 0.0, 0.0))
    if kind in MOVABLE and math.sqrt(sum(a * a for a in axis)) < 1e-12:
        _fail(f'{_where(axis_element, owner)}: the axis is zero; give the direction the joint '
              'moves along (a unit vector: 0 0 1)')
    limit = element.find('limit')
    lower = upper = effort = velocity = math.nan
    if limit is not None:
        lower, upper = (_number(limit, key, owner, 0.0) for key in ('lower', 'upper'))
        effort, velocity = (_number(limit, key, owner, math.inf) for key in ('effort', 'velocity'))
        if kind in ('revolute', 'prismatic') and lower > upper:
            _fail(f'{_where(limit, owner)}: lower > upper')
    if kind == 'continuous':
        lower, upper = -math.inf, math.inf
    for tag in ('dynamics', 'safety_controller', 'calibration'):
        extra = element.find(tag)
        if extra is not None:
            for key in extra.attrib:
                if key not in ('rising', 'falling') or extra.get(key):
                    _number(extra, key, owner, 0.0)
    mimic = element.find('mimic')
    if mimic is not None:
        leader = mimic.get('joint')
        if not leader:
            _fail(f'{_where(mimic, owner)}: no joint="..." to follow')
        mimic = Mimic(leader, _number(mimic, 'multiplier', owner, 1.0),
                      _number(mimic, 'offset', owner, 0.0))
    return Joint(name, kind, ends[0], ends[1], xyz, rpy, axis, lower, upper, effort, velocity,
                 mimic)


XACRO_SUFFIX = '.xacro'


def is_xacro(path):
    """Tell whether `path` names a xacro file (.xacro, .urdf.xacro)."""
    return str(path).endswith(XACRO_SUFFIX)


def expand_xacro(path, arguments=()):
    """
    Return the URDF text of the xacro file `path`, `arguments` being 'name:=value' strings.

    A xacro error (an undefined property or macro, a missing argument, bad XML) is one line:
    UrdfError('xacro_args') for a malformed argument, UrdfError('file') for the rest.
    """
    import xacro
    mappings = {}
    for argument in arguments:
        name, separator, value = str(argument).partition(':=')
        if not separator or not name.strip():
            raise UrdfError('xacro_args', f'{argument!r} is not name:=value')
        mappings[name.strip()] = value
    try:
        document = xacro.process_file(str(path), mappings=mappings)
    except Exception as error:  # xacro raises XacroException, XML and name errors
        detail = ' '.join(str(error).split()) or type(error).__name__
        raise UrdfError('file', f'xacro cannot expand it ({detail})') from None
    return document.toprettyxml(indent='  ')


def read_urdf(text):
    """Check the URDF `text` (see the module's rules); return its UrdfTree or raise UrdfError."""
    size = len(text.encode('utf-8')) if isinstance(text, str) else len(text)
    if size > MAX_BYTES:
        _fail(f'{size} bytes: larger than any arm URDF ({MAX_BYTES} at most); expand it '
              'elsewhere or strip what the dynamics do not need (meshes inline, comments)')
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        _fail(f'not a valid URDF (XML: {error})')
    if root.tag != 'robot':
        _fail(f'not a valid URDF: the root element is <{root.tag}>, not <robot> (a xacro file '
              'must end in .xacro to be expanded)')
    links = []
    for link in root.findall('link'):
        name = link.get('name')
        if not name:
            _fail('a <link> without a name')
        if name in links:
            _fail(f'link {name!r} is defined twice')
        links.append(name)
    if len(links) > MAX_LINKS:
        _fail(f'{len(links)} links: more than an arm has ({MAX_LINKS} at most)')
    if not links:
        _fail('no <link>: not an arm')
    warnings = []
    inertial = {link.get('name'): _check_inertial(link, link.get('name'), warnings)
                for link in root.findall('link')}
    joints, parent_of = {}, {}
    for element in root.findall('joint'):
        joint = _read_joint(element, set(links))
        if joint.name in joints:
            _fail(f'joint {joint.name!r} is defined twice')
        if joint.child in parent_of:
            _fail(f'link {joint.child!r} is the child of joints {parent_of[joint.child]!r} and '
                  f'{joint.name!r}: a URDF is a tree, each link has one parent joint')
        parent_of[joint.child] = joint.name
        joints[joint.name] = joint
    roots = [link for link in links if link not in parent_of]
    if len(roots) != 1:
        detail = ', '.join(map(repr, roots[:4])) if roots else 'none (the joints form a loop)'
        _fail(f'the links must form one tree with one root; links without a parent joint: '
              f'{detail}')
    children = {}
    for joint in joints.values():
        children.setdefault(joint.parent, []).append(joint.child)
    depth, frontier, reached = 1, [roots[0]], 1
    while frontier:
        frontier = [child for link in frontier for child in children.get(link, ())]
        if frontier:
            depth += 1
            reached += len(frontier)
        if depth > MAX_DEPTH:
            _fail(f'a chain of more than {MAX_DEPTH} links from {roots[0]!r}: deeper than an '
                  'arm (and than the parser of Pinocchio can read)')
    if reached != len(links):
        loose = [link for link in links if link in parent_of and link != roots[0]]
        _fail(f'the joints form a loop (link {loose[0]!r} cannot be reached from the root '
              f'{roots[0]!r}): a URDF is a tree')
    movable = [j for j in joints.values() if j.movable]
    if not movable:
        _fail('no movable joint (revolute, continuous or prismatic): nothing to control')
    if len(movable) > MAX_MOVABLE:
        _fail(f'{len(movable)} movable joints: more than an arm has ({MAX_MOVABLE} at most)')
    _check_masses(joints, children, inertial)
    _check_mimics(joints)
    return UrdfTree(root.get('name', ''), tuple(links), joints, roots[0],
                    _pinocchio_text(text, root, joints), tuple(warnings))


def _check_masses(joints, children, inertial):
    """Every movable joint moves an inertial: its child link's, or a link fixed to it."""
    fixed_children = {}
    for joint in joints.values():
        if not joint.movable:
            fixed_children.setdefault(joint.parent, []).append(joint.child)
    for joint in joints.values():
        if not joint.movable:
            continue
        body, stack = [], [joint.child]
        while stack:
            link = stack.pop()
            body.append(link)
            stack.extend(fixed_children.get(link, ()))
        if not any(inertial[link] for link in body):
            _fail(f'joint {joint.name!r} moves link {joint.child!r}, which has no <inertial> '
                  '(nor has a link fixed to it): give it one (a small mass and inertia for a '
                  'virtual link)')


def _check_mimics(joints):
    for joint in joints.values():
        if joint.mimic is None:
            continue
        owner = f'joint {joint.name!r} <mimic joint="{joint.mimic.leader}">'
        leader = joints.get(joint.mimic.leader)
        if not joint.movable:
            _fail(f'{owner}: a {joint.type} joint cannot follow another')
        if leader is None:
            _fail(f'{owner}: no joint of that name')
        if not leader.movable:
            _fail(f'{owner}: the leader is a {leader.type} joint; a mimic joint follows a '
                  'movable one')
        if leader.mimic is not None:
            _fail(f'{owner}: the leader mimics {leader.mimic.leader!r} in turn; follow '
                  f'{leader.mimic.leader!r} directly (multipliers and offsets combined)')
        if leader.name == joint.name:
            _fail(f'{owner}: a joint cannot follow itself')


def _pinocchio_text(text, root, joints):
    """Return the text Pinocchio reads: `text`, with continuous joints as unbounded revolute."""
    if not any(j.type == 'continuous' for j in joints.values()):
        return text
    for element in root.findall('joint'):
        if element.get('type') != 'continuous':
            continue
        element.set('type', 'revolute')
        limit = element.find('limit')
        if limit is None:
            limit = ElementTree.SubElement(element, 'limit', effort='0', velocity='0')
        limit.set('lower', repr(-UNBOUNDED))
        limit.set('upper', repr(UNBOUNDED))
    return ElementTree.tostring(root, encoding='unicode')
