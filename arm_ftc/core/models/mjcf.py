"""
An arm given as MJCF: the controller's Pinocchio model read from the file MuJoCo steps.

`read_mjcf` reads the file twice, with MuJoCo (which compiles it as the plant will) and with
Pinocchio's MJCF reader (`pin.buildModelFromMJCF`), and returns what `UrdfArm` is built from:

* MuJoCo checks it first, so that each fault is one line naming the joint or body: not XML,
  not an MJCF (root other than <mujoco>), a free or ball joint (only hinge and slide joints can
  be controlled; an arm's base is fixed), a body with more than one joint, no movable joint, an
  equality constraint (the controller's model has none);
* the two readings must be the same arm: M(q) and the bias forces C(q, q') q' + G(q) of
  Pinocchio's model (the file's armature in both, MuJoCo's gravity, `<option gravity>`, which
  Pinocchio's reader does not take) equal MuJoCo's to CHECK_TOLERANCE, relative, at seeded
  states, else the file uses something one reader does not read as the other does;
* the URDF of Pinocchio's model (`urdf_of`): one link per moving body, named as the body, its
  frame at the joint's anchor (URDF puts a link's frame on its joint), the world link as root,
  the inertials as Pinocchio holds them, `<limit>` from the joint's range and
  actuatorfrcrange (a hinge without a range is a continuous joint). It is the run's
  robot_description and what `UrdfArm` parses, so the URDF path's reading, checks, defaults,
  viewers and report serve an MJCF arm unchanged. Its numbers are written with repr, 17
  digits: the model parsed from it is Pinocchio's MJCF model to rounding. Geoms are not
  carried over (a viewer draws the frames; the report draws the skeleton).

The file's joint armature, which a URDF cannot hold, is returned beside the URDF: it is the
default of urdf.armature for an MJCF arm. Damping, friction loss and springs are the MuJoCo
plant's only, physics the controller's model does not know, as a URDF's <dynamics> are.
"""
from dataclasses import dataclass
import os
import tempfile
import xml.etree.ElementTree as ElementTree

import numpy as np

CHECK_TOLERANCE = 1e-8  # relative: the two readings agree to rounding (1e-15) when they agree
CHECK_STATES = 4        # seeded states at which M and the bias forces are compared
CHECK_SEED = 20261221


class MjcfError(ValueError):
    """An MJCF file that cannot make an arm; str() is the line a user sees."""


@dataclass(frozen=True)
class MjcfArm:
    """What an MJCF gives the URDF path: the URDF, the joints' armature, gravity."""

    path: str
    urdf: str
    joints: tuple
    armature: np.ndarray
    gravity: np.ndarray


def root_tag(path):
    """
    Return the root element's tag of the XML file `path`; MjcfError if it does not start as XML.

    Only the start of the file is parsed (a URDF's size is checked before it is read whole).
    """
    try:
        for _, element in ElementTree.iterparse(path, events=('start',)):
            return element.tag
    except ElementTree.ParseError as error:
        raise MjcfError(f'not XML ({error})') from None
    raise MjcfError('not XML (no element)')


def is_mjcf(path):
    """Whether the file `path` is an MJCF file: XML with a <mujoco> root."""
    try:
        return root_tag(path) == 'mujoco'
    except (MjcfError, OSError):
        return False


def read_mjcf(path):
    """Read the MJCF file `path` into an `MjcfArm`, checked (module docstring)."""
    import mujoco  # loaded only for an MJCF arm
    path = str(path)
    tag = root_tag(path)
    if tag != 'mujoco':
        raise MjcfError(f'not an MJCF file (its root element is <{tag}>, not <mujoco>)')
    try:
        physics = mujoco.MjModel.from_xml_path(path)
    except ValueError as error:
        raise MjcfError(f"MuJoCo cannot read it ({' '.join(str(error).split())})") from None
    joints = _check_joints(physics, mujoco)
    model = _pinocchio_model(path)
    names = tuple(model.names[i] for i in range(1, model.njoints))
    if names != joints:
        raise MjcfError(f"Pinocchio reads the joints {', '.join(names)}, MuJoCo "
                        f"{', '.join(joints)}: the file uses something one of them does not read")
    gravity = np.array(physics.opt.gravity, dtype=float)
    import pinocchio as pin
    model.gravity = pin.Motion(gravity, np.zeros(3))
    _check_same_arm(model, physics, joints, mujoco, pin)
    armature = np.array(model.armature, dtype=float)
    return MjcfArm(path, urdf_of(model, _limits(physics, mujoco), _model_name(path)), joints,
                   armature, gravity)


def _limits(physics, mujoco):
    """
    Return {joint: (lower, upper, effort)} as MuJoCo compiled them; NaN where there is none.

    From MuJoCo, not from Pinocchio's model: Pinocchio 4.1's reader converts a slide joint's
    range as an angle (degrees to radians). The effort limit (symmetric, the larger magnitude)
    is the joint's actuatorfrcrange, else what its actuators can apply (`_actuator_limits`).
    """
    actuators = _actuator_limits(physics, mujoco)
    out = {}
    for j in range(physics.njnt):
        name = mujoco.mj_id2name(physics, mujoco.mjtObj.mjOBJ_JOINT, j)
        lower, upper = (physics.jnt_range[j] if physics.jnt_limited[j] else (np.nan, np.nan))
        force = physics.jnt_actfrcrange[j]
        effort = np.abs(force).max() if physics.jnt_actfrclimited[j] else actuators.get(j, np.nan)
        out[name] = (float(lower), float(upper), float(effort))
    return out


def _actuator_limits(physics, mujoco):
    """
    Return {joint id: the largest torque its actuators apply}, for joints they all limit.

    An actuator on a joint applies gear * force, its force clamped to forcerange; a motor (fixed
    gain, no bias) without a forcerange is bounded by gain * ctrlrange. A joint with an
    actuator bounded by neither has no limit. The plant applies psi itself (actuators are off
    there), so this is the drive's saturation the file describes, not a force MuJoCo applies.
    """
    total, unbounded = {}, set()
    for a in range(physics.nu):
        if physics.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        joint = int(physics.actuator_trnid[a, 0])
        gear = abs(float(physics.actuator_gear[a, 0]))
        motor = (physics.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
                 and physics.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED)
        if physics.actuator_forcelimited[a]:
            force = np.abs(physics.actuator_forcerange[a]).max()
        elif motor and physics.actuator_ctrllimited[a]:
            force = abs(float(physics.actuator_gainprm[a, 0])) * np.abs(
                physics.actuator_ctrlrange[a]).max()
        else:
            unbounded.add(joint)
            continue
        total[joint] = total.get(joint, 0.0) + gear * float(force)
    return {joint: value for joint, value in total.items()
            if joint not in unbounded and value > 0}


def _check_joints(physics, mujoco):
    """Return the joint names in MuJoCo's order; MjcfError for what cannot be controlled."""
    kinds = {int(mujoco.mjtJoint.mjJNT_FREE): 'free', int(mujoco.mjtJoint.mjJNT_BALL): 'ball'}
    names = []
    for j in range(physics.njnt):
        body = mujoco.mj_id2name(physics, mujoco.mjtObj.mjOBJ_BODY, physics.jnt_bodyid[j])
        name = mujoco.mj_id2name(physics, mujoco.mjtObj.mjOBJ_JOINT, j)
        label = f'joint {name!r}' if name else f'the joint of body {body!r}'
        kind = kinds.get(int(physics.jnt_type[j]))
        if kind:
            raise MjcfError(f'{label} is a {kind} joint: only hinge and slide joints can be '
                            "controlled (an arm's base is fixed: remove a freejoint; make a ball "
                            'joint three hinges)')
        if not name:
            raise MjcfError(f'{label} has no name: name every joint (the parameters and '
                            'joint_states name them)')
        names.append(name)
    for body in range(1, physics.nbody):
        if physics.body_jntnum[body] > 1:
            first = physics.body_jntadr[body]
            both = ', '.join(names[first:first + physics.body_jntnum[body]])
            raise MjcfError(f'body {mujoco.mj_id2name(physics, mujoco.mjtObj.mjOBJ_BODY, body)!r}'
                            f' has {physics.body_jntnum[body]} joints ({both}): give each joint '
                            'a body of its own')
    if not names:
        raise MjcfError('it has no movable joint: an arm needs hinge or slide joints')
    if physics.neq:
        raise MjcfError(f"it has {physics.neq} equality constraint(s), which the controller's "
                        'model has not: remove them (lock a joint with urdf.joints instead)')
    return tuple(names)


def _pinocchio_model(path):
    import pinocchio as pin
    with _quiet_stdout():  # the reader prints its warnings (textures, ...) on stdout
        try:
            return pin.buildModelFromMJCF(path)
        except (ValueError, RuntimeError) as error:
            # "From file: ... in function: ... at line: N message: what": the what
            text = ' '.join(str(error).split()).rpartition(' message: ')[2]
            raise MjcfError(f"Pinocchio's MJCF reader cannot read it ({text})") from None


class _quiet_stdout:  # noqa: N801 (a context manager, used as a statement)
    """Send what C++ writes to file descriptor 1 during the block to nowhere."""

    def __enter__(self):
        self.saved = os.dup(1)
        self.sink = tempfile.TemporaryFile()
        os.dup2(self.sink.fileno(), 1)

    def __exit__(self, *exc):
        os.dup2(self.saved, 1)
        os.close(self.saved)
        self.sink.close()


def _check_same_arm(model, physics, joints, mujoco, pin):
    """Raise MjcfError unless Pinocchio's M and bias forces equal MuJoCo's at seeded states."""
    data, mj = model.createData(), mujoco.MjData(physics)
    rng = np.random.default_rng(CHECK_SEED)
    n = model.nv
    for _ in range(CHECK_STATES):
        q, v = rng.uniform(-1.0, 1.0, n), rng.uniform(-1.0, 1.0, n)
        mj.qpos[:], mj.qvel[:] = q, v
        mujoco.mj_forward(physics, mj)
        theirs = np.zeros((n, n))
        mujoco.mj_fullM(physics, mj, theirs)
        ours = pin.crba(model, data, q)
        ours = np.triu(ours) + np.triu(ours, 1).T
        for what, a, b in (('M(q)', ours, theirs),
                           ("the bias forces C(q, q') q' + G(q)",
                            pin.rnea(model, data, q, v, np.zeros(n)), mj.qfrc_bias)):
            scale = max(np.abs(b).max(), 1e-12)
            error = np.abs(a - b)
            if error.max() > CHECK_TOLERANCE * scale:
                j = int(np.unravel_index(np.argmax(error), error.shape)[0])
                raise MjcfError(
                    f"Pinocchio's and MuJoCo's readings are not the same arm: {what} differ by "
                    f'{error.max() / scale:.2g} (relative) at joint {joints[j]!r}: the file uses '
                    "an element one reader takes differently (inertia from a geom Pinocchio's "
                    'reader does not compute, a joint ref, ...): give the bodies <inertial> '
                    'elements')


def _model_name(path):
    try:
        return ElementTree.parse(path).getroot().get('model') or 'mjcf_arm'
    except ElementTree.ParseError:
        return 'mjcf_arm'


def urdf_of(model, limits, name='mjcf_arm'):
    """
    Return the URDF text of a Pinocchio model of a serial or branched arm of one-dof joints.

    Link i is joint i's body (the first body frame on it, else the joint's name + '_link'), its
    frame the joint's; joint i's origin is Pinocchio's jointPlacements[i], its inertial
    inertias[i]; `limits` gives each joint's (lower, upper, effort), NaN for none. The root link
    is 'world'.
    """
    import pinocchio as pin
    links = {0: 'world'}
    for i in range(1, model.njoints):
        body = next((f.name for f in model.frames
                     if f.type == pin.FrameType.BODY and f.parentJoint == i), None)
        links[i] = body if body and body not in links.values() else f'{model.names[i]}_link'
    robot = ElementTree.Element('robot', name=name)
    ElementTree.SubElement(robot, 'link', name='world')
    for i in range(1, model.njoints):
        joint, placement = model.joints[i], model.jointPlacements[i]
        kind, axis = _kind_and_axis(joint)
        lower, upper, effort = limits[model.names[i]]
        ranged = np.isfinite(lower) and np.isfinite(upper) and lower < upper
        if kind == 'revolute' and not ranged:
            kind = 'continuous'
        element = ElementTree.SubElement(robot, 'joint', name=model.names[i], type=kind)
        ElementTree.SubElement(element, 'parent', link=links[model.parents[i]])
        ElementTree.SubElement(element, 'child', link=links[i])
        ElementTree.SubElement(element, 'origin', xyz=_numbers(placement.translation),
                               rpy=_numbers(pin.rpy.matrixToRpy(placement.rotation)))
        ElementTree.SubElement(element, 'axis', xyz=_numbers(axis))
        limit = {'effort': _positive(effort), 'velocity': '0'}  # MJCF has no velocity limit
        if ranged:
            limit.update(lower=repr(float(lower)), upper=repr(float(upper)))
        elif kind == 'prismatic':
            limit.update(lower='0', upper='0')  # URDF's "no range" (defaults.joint_limits)
        ElementTree.SubElement(element, 'limit', **limit)
        inertia = model.inertias[i]
        link = ElementTree.SubElement(robot, 'link', name=links[i])
        inertial = ElementTree.SubElement(link, 'inertial')
        ElementTree.SubElement(inertial, 'origin', xyz=_numbers(inertia.lever), rpy='0 0 0')
        ElementTree.SubElement(inertial, 'mass', value=repr(float(inertia.mass)))
        tensor = inertia.inertia
        ElementTree.SubElement(inertial, 'inertia', **{
            f'i{a}{b}': repr(float(tensor[k, m]))
            for a, b, k, m in (('x', 'x', 0, 0), ('x', 'y', 0, 1), ('x', 'z', 0, 2),
                               ('y', 'y', 1, 1), ('y', 'z', 1, 2), ('z', 'z', 2, 2))})
    ElementTree.indent(robot)
    header = ('<?xml version="1.0"?>\n<!-- Derived by arm_ftc from an MJCF file through '
              "Pinocchio's MJCF reader (arm_ftc/core/models/mjcf.py). -->\n")
    return header + ElementTree.tostring(robot, encoding='unicode') + '\n'


def _kind_and_axis(joint):
    """Return ('revolute' or 'prismatic', the axis in the joint's frame) of a one-dof joint."""
    short = joint.shortname()  # JointModelRX, ...RevoluteUnaligned, ...PZ, ...PrismaticUnaligned
    if joint.nq != 1 or joint.nv != 1:
        raise MjcfError(f'a {short} joint: only hinge and slide joints can be controlled')
    kind = 'prismatic' if short.startswith('JointModelP') else 'revolute'
    if short.endswith('Unaligned'):
        return kind, np.array(joint.extract().axis, dtype=float)
    axis = np.zeros(3)
    axis['XYZ'.index(short[-1])] = 1.0
    return kind, axis


def _numbers(values):
    return ' '.join(repr(float(v)) for v in np.asarray(values).ravel())


def _positive(value):
    """Write a limit as URDF does: the value when finite and > 0, else 0 (none)."""
    value = float(value)
    return repr(value) if np.isfinite(value) and value > 0 else '0'
