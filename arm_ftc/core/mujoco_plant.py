"""
The second plant engine: the arm stepped by MuJoCo instead of the model's RK4 (`plant.Plant`).

`MujocoPlant` has the model plant's interface and its drive: the commanded torque is clipped to
the effort limit, passed through the backlash, and psi is applied to the joints as MuJoCo's
`qfrc_applied`, held over the period; the hard stops act after every MuJoCo step. MuJoCo's
timestep is period / substeps and its integrator a parameter (RK4 integrates as the model plant
does; implicitfast, implicit and Euler are MuJoCo's others). Joint damping, friction loss and
armature are the model file's unless given.

The MuJoCo model comes from the run's URDF (`from_urdf`) or from an MJCF file (`from_mjcf`):
plant.mujoco.mjcf, or the arm's own MJCF when the controller's model is read from it.
From a URDF it is built so that it is the arm Pinocchio reads from the same file:

* visual and collision elements are dropped (neither engine has contacts; meshes need not be
  found), contacts and MuJoCo's own joint limits are disabled (the plant's hard stops, as the
  model plant's, are plant.position_limit_*), and gravity is the run's;
* locked joints are removed and their bodies welded to the parent at the locked position;
* static bodies are not fused (`fusestatic="false"`), and each body's inertia is put into the
  compiled model from the URDF's tensor as it stands: MuJoCo's compiler refuses a tensor that
  no rigid body has (A + B < C; the PUMA's link 3 in Armstrong's data is one) unless
  `balanceinertia` averages it, which would change the arm. The dynamics takes the tensor as
  given, as Pinocchio does;
* the armature is the model's (urdf.armature, the closed form's motor inertia), since a URDF has
  no field for it; damping and friction loss are the URDF's `<dynamics>` (MuJoCo reads them,
  Pinocchio does not).

docs/mujoco.md says what differs between the engines and what was measured.
"""
import warnings
import xml.etree.ElementTree as ElementTree

from arm_ftc.core.plant import Plant
import mujoco
import numpy as np

INTEGRATORS = {'RK4': mujoco.mjtIntegrator.mjINT_RK4,
               'implicitfast': mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               'implicit': mujoco.mjtIntegrator.mjINT_IMPLICIT,
               'Euler': mujoco.mjtIntegrator.mjINT_EULER}
_ONE_DOF = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


def _warning(message):
    """Pass MuJoCo's warnings on as Python's, instead of its MUJOCO_LOG.TXT in the cwd."""
    warnings.warn(f'MuJoCo: {message.strip()}', RuntimeWarning, stacklevel=2)


class MujocoError(ValueError):
    """A model file or option MuJoCo cannot make this arm from; `option` names the option."""

    def __init__(self, option, message):
        super().__init__(message)
        self.option = option


def from_urdf(description, joints, locked_positions=None, gravity=(0.0, 0.0, -9.81),
              armature=None):
    """
    Compile the MuJoCo model of the arm a URDF describes, as `UrdfArm` reads it.

    `joints` are the controlled joints; `locked_positions` ({name: position}) the movable joints
    to weld at a position; `armature` one value per controlled joint (None: zero).
    """
    spec = mujoco.MjSpec.from_string(_mujoco_urdf(description))
    inertials = {}
    for body in spec.bodies:
        if body.name != 'world':  # a placeholder the compiler accepts; the URDF's comes below
            inertials[body.name] = _inertial(body)
            body.mass, body.inertia, body.fullinertia = 1.0, [1.0, 1.0, 1.0], [np.nan] * 6
            body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    for name, position in (locked_positions or {}).items():
        _weld(spec, name, position)
    for name in joints:
        if spec.joint(name) is None:
            raise MujocoError('joints', f'MuJoCo finds no joint {name!r} in the URDF')
    model = _compile(spec, 'urdf')
    for body in range(1, model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)
        _set_inertia(model, body, *inertials[name])
    model.opt.gravity[:] = np.asarray(gravity, dtype=float)
    _joint_addresses(model, tuple(joints))  # a joint MuJoCo moves that the arm does not control
    if armature is not None:
        _per_dof(model, joints, 'dof_armature', armature)
    mujoco.mj_setConst(model, mujoco.MjData(model))  # what the compiler derives from them
    return model


def from_mjcf(path_or_text, joints=(), locked_positions=None, gravity=None, armature=None):
    """
    Compile an MJCF file (a path, or the XML text itself), as it stands unless told otherwise.

    For an arm whose controller's model is read from the same file (core.models.mjcf):
    `locked_positions` ({name: position}) welds joints as `from_urdf` does, `gravity` replaces
    `<option gravity>`, and `armature`, one value per joint of `joints`, the file's.
    """
    text = str(path_or_text)
    try:
        if text.lstrip().startswith('<'):
            spec = mujoco.MjSpec.from_string(text)
        else:
            spec = mujoco.MjSpec.from_file(text)
    except ValueError as error:
        raise MujocoError('mjcf', f'MuJoCo cannot read it ({_first_line(error)})') from None
    for name, position in (locked_positions or {}).items():
        _weld(spec, name, position)
    model = _compile(spec, 'mjcf')
    if gravity is not None:
        model.opt.gravity[:] = np.asarray(gravity, dtype=float)
    if armature is not None:
        _per_dof(model, tuple(joints), 'dof_armature', armature)
        mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


class MujocoPlant(Plant):
    """
    The plant of `core.plant.Plant` with MuJoCo's integrator behind it.

    `model` is the controller's arm model: its joint names give the order of q, q' and torque,
    and each must be a hinge or slide joint of `physics` (a compiled `mujoco.MjModel`), whose
    degrees of freedom must be those joints and no others. `damping`, `frictionloss` and
    `armature` (one value per joint, None or empty: the model file's) replace the model's.
    `physics` becomes the plant's own: it sets its timestep, integrator and joint terms.
    """

    def __init__(self, model, backlash, period, substeps, initial_position,
                 initial_velocity=None, effort_limit=None, position_lower=None,
                 position_upper=None, *, physics, integrator='RK4', damping=None,
                 frictionloss=None, armature=None):
        super().__init__(model, backlash, period, substeps, initial_position, initial_velocity,
                         effort_limit, position_lower, position_upper)
        if integrator not in INTEGRATORS:
            raise MujocoError('integrator', f"must be one of {', '.join(INTEGRATORS)}")
        names = tuple(model.joint_names)
        self.qpos, self.dof = _joint_addresses(physics, names)
        physics.opt.timestep = self.period / self.substeps
        physics.opt.integrator = INTEGRATORS[integrator]
        for field, values in (('dof_damping', damping), ('dof_frictionloss', frictionloss),
                              ('dof_armature', armature)):
            if values is not None and len(values):
                _per_dof(physics, names, field, values)
        mujoco.mj_setConst(physics, mujoco.MjData(physics))  # the constraints' scaling, from M
        self.physics = physics
        self.integrator = integrator
        self.data = mujoco.MjData(physics)
        self._write_state()
        if mujoco.get_mju_user_warning() is None:  # a handler of the process's own stays
            mujoco.set_mju_user_warning(_warning)

    def _write_state(self):
        self.data.qpos[self.qpos] = self.q
        self.data.qvel[self.dof] = self.qd

    def _integrate(self, psi):
        """Hold psi as qfrc_applied over `substeps` MuJoCo steps, the hard stops after each."""
        physics, data = self.physics, self.data
        self._write_state()
        data.qfrc_applied[self.dof] = psi
        stops = self.position_lower is not None or self.position_upper is not None
        for _ in range(self.substeps):
            mujoco.mj_step(physics, data)
            if stops:
                q, qd = self._hard_stop(data.qpos[self.qpos], data.qvel[self.dof])
                data.qpos[self.qpos], data.qvel[self.dof] = q, qd
        self.q = data.qpos[self.qpos].copy()
        self.qd = data.qvel[self.dof].copy()

    @property
    def joint_parameters(self):
        """Return {damping, frictionloss, armature}: what MuJoCo applies, per joint."""
        return {name: getattr(self.physics, 'dof_' + name)[self.dof].copy()
                for name in ('damping', 'frictionloss', 'armature')}


# ---------------------------------------------------------------------------- building


def _mujoco_urdf(description):
    """Return the URDF without visual and collision elements, with MuJoCo's compiler options."""
    try:
        root = ElementTree.fromstring(description)
    except ElementTree.ParseError as error:
        raise MujocoError('file', f'not valid XML ({error})') from None
    for link in root.iter('link'):
        for child in [c for c in link if c.tag in ('visual', 'collision')]:
            link.remove(child)
    for old in root.findall('mujoco'):
        root.remove(old)
    extension = ElementTree.Element('mujoco')
    ElementTree.SubElement(extension, 'compiler', discardvisual='true', fusestatic='false',
                           autolimits='true')
    root.insert(0, extension)
    return ElementTree.tostring(root, encoding='unicode')


def _compile(spec, option):
    try:
        model = spec.compile()
    except ValueError as error:
        raise MujocoError(option, f'MuJoCo cannot compile it ({_first_line(error)})') from None
    # No contacts (the model plant has none); no reset to qpos0 when the state blows up, so
    # that the plant's divergence check sees it as with the model plant; no actuators (an
    # MJCF's position or velocity servo would pull the joints at ctrl = 0): the drive is psi,
    # applied as qfrc_applied.
    model.opt.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT
                               | mujoco.mjtDisableBit.mjDSBL_AUTORESET
                               | mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    model.jnt_limited[:] = 0
    return model


def _first_line(error):
    return ' '.join(str(error).split())


def _weld(spec, name, position):
    """Remove joint `name`, putting its body where the joint at `position` would hold it."""
    joint = spec.joint(name)
    if joint is None:
        raise MujocoError('joints', f'MuJoCo finds no joint {name!r} in the URDF')
    body = joint.parent
    rotation = _rotation(body.quat)
    axis = np.asarray(joint.axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    anchor = np.asarray(joint.pos, dtype=float)
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, axis, float(position))
        turned = np.zeros(4)
        mujoco.mju_mulQuat(turned, np.asarray(body.quat, dtype=float), turn)
        body.pos = np.asarray(body.pos) + rotation @ (anchor - _rotation(turn) @ anchor)
        body.quat = turned
    elif joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        body.pos = np.asarray(body.pos) + rotation @ (axis * float(position))
    else:
        raise MujocoError('joints', f'{name!r} is not a hinge or slide joint; it cannot be locked')
    spec.delete(joint)


def _rotation(quaternion):
    matrix = np.zeros(9)
    quaternion = np.asarray(quaternion, dtype=float)
    mujoco.mju_quat2Mat(matrix, quaternion / np.linalg.norm(quaternion))
    return matrix.reshape(3, 3)


def _inertial(body):
    """
    Return a parsed body's (mass, centre, tensor in the body frame), as the URDF gives them.

    The tensor is the `<inertia>` (MuJoCo's fullinertia: ixx, iyy, izz, ixy, ixz, iyz) turned
    from the `<inertial>` frame into the link's; a link without `<inertial>` has none.
    """
    full = np.asarray(body.fullinertia, dtype=float)
    centre = np.asarray(body.ipos, dtype=float)
    if not body.explicitinertial or not np.all(np.isfinite(full)) or \
            not np.all(np.isfinite(centre)):
        return 0.0, np.zeros(3), np.zeros((3, 3))
    xx, yy, zz, xy, xz, yz = full.tolist()
    tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    rotation = _rotation(body.iquat)
    return float(body.mass), centre.copy(), rotation @ tensor @ rotation.T


def _set_inertia(model, body, mass, position, tensor):
    """Give body `body` this mass, centre and body-frame tensor (principal axes by eigh)."""
    moments, axes = np.linalg.eigh(0.5 * (tensor + tensor.T))
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    quaternion = np.zeros(4)
    mujoco.mju_mat2Quat(quaternion, np.ascontiguousarray(axes).ravel())
    model.body_mass[body] = mass
    model.body_ipos[body] = position
    model.body_iquat[body] = quaternion
    model.body_inertia[body] = np.maximum(moments, 0.0)


def check_joints(physics, names):
    """Raise MujocoError unless `physics` moves exactly the joints `names`, each one-dof."""
    _joint_addresses(physics, names)


def _joint_addresses(physics, names):
    qpos, dof = [], []
    for name in names:
        joint = mujoco.mj_name2id(physics, mujoco.mjtObj.mjOBJ_JOINT, name)
        if joint < 0:
            raise MujocoError('joints', f'the MuJoCo model has no joint {name!r}')
        if int(physics.jnt_type[joint]) not in _ONE_DOF:
            raise MujocoError('joints', f'{name!r} is not a hinge or slide joint in MuJoCo')
        qpos.append(int(physics.jnt_qposadr[joint]))
        dof.append(int(physics.jnt_dofadr[joint]))
    if physics.nv != len(names):
        extra = [mujoco.mj_id2name(physics, mujoco.mjtObj.mjOBJ_JOINT, j)
                 for j in range(physics.njnt)
                 if mujoco.mj_id2name(physics, mujoco.mjtObj.mjOBJ_JOINT, j) not in names]
        raise MujocoError('joints', f'the MuJoCo model moves joints the arm does not control '
                          f"({', '.join(str(e) for e in extra)}); lock or remove them")
    return np.array(qpos), np.array(dof)


def _per_dof(physics, names, field, values):
    values = np.asarray(values, dtype=float).ravel()
    if len(values) != len(names):
        raise MujocoError(field.split('_', 1)[1], f'must have one entry per joint '
                          f"({len(names)}: {', '.join(names)})")
    if not np.all(np.isfinite(values)) or np.any(values < 0):
        raise MujocoError(field.split('_', 1)[1], 'must be finite and >= 0')
    _, dof = _joint_addresses(physics, names)
    getattr(physics, field)[dof] = values
