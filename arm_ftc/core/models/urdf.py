"""
Any serial arm described by a URDF, with Pinocchio's rigid-body algorithms behind `ArmModel`.

The model
---------
The URDF is read strictly first (`urdf_text.read_urdf`: one line naming the element at fault).
Its movable joints (revolute, continuous, prismatic) are either controlled (`joints`, in the
URDF's order, on one chain) or locked at given positions (`locked_positions`); Pinocchio's
`buildReducedModel` merges the bodies of the locked joints into their parents. A mimic joint
follows its leader: locked with a locked leader, driven with a controlled one through the
linear map of `_mimic_map`. `joint_state` and `transforms` give every movable joint's state
and transform, for joint_states and /tf. Gravity is `gravity` in the base frame; `armature`
adds each controlled joint's reflected motor inertia G^2 Jm to the diagonal of M
(`model.armature`, which CRBA, ABA and RNEA include), as a URDF has no field for it.

M(q) is CRBA's, C(q, q') Pinocchio's Coriolis matrix (the Christoffel form, so that
x^T (dM/dt - 2 C) x = 0), G(q) the generalized gravity; forward dynamics is ABA.

The regressor
-------------
The controller needs Y(q, q', v, a) theta = M(q) a + C(q, q') v + G(q) with two velocity
arguments (Slotine and Li), where C(q, q') v differs from C(q, v) v. Pinocchio's
`computeJointTorqueRegressor(q, u, a)` gives the one-velocity form Y1 with
Y1(q, u, a) theta = M a + h(q, u) + G, h(q, u) = C(q, u) u. The Christoffel C is symmetric in its
two velocity arguments, C(q, x) y = C(q, y) x, so h's polarization gives
C(q, q') v = (h(q, q' + v) - h(q, q' - v)) / 4, and since h is quadratic in u,

    Y(q, q', v, a) = 2 Y1(q, (q' + v) / (2 sqrt 2), a / 2) - Y1(q, (q' - v) / 2, 0):

the accelerations give 2 (a / 2) = a, the gravity terms 2 G - G = G, the velocity terms
2 h(q' + v) / 8 - h(q' - v) / 4. Two calls instead of the three of the plainer form
Y1(q, 0, a) + (Y1(q, q' + v, 0) - Y1(q, q' - v, 0)) / 4 (test/test_urdf_model.py checks both,
and Y theta against M a + C v + G).

The parameters
--------------
The full set has 10 inertial parameters per body of the reduced model (Pinocchio's order: m,
m c_x, m c_y, m c_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz about the joint frame), then one armature per
controlled joint, whose regressor column is a_j in row j. Many of them do not act on the
torques, or act only in fixed combinations; the base parameters are the identifiable ones, found
numerically as in Gautier and Khalil's identification: the regressors at random states (seeded,
so the choice is the same in every process) are stacked and factored by QR with column pivoting;
the r leading pivot columns are independent, the others are combinations Y2 = Y1 K of them, and
theta_base = theta_1 + K theta_2. A base parameter that others were regrouped into carries an R
suffix (Khalil's ZZ2R). `parameters` picks the set:

* "base" (the default): the base parameters;
* "full": the full set, with directions that no motion identifies;
* the name of a closed-form model ("two_link", "puma560"): the base parameters expressed in that
  model's parameter vector, theta_model = T^+ theta_base with Y_base T = Y_model, so that gains
  and estimates written for it carry over unchanged. The URDF must be that arm: its regressor
  must span the model's and its theta must lie in T's range, else `UrdfError`.
"""
from contextlib import contextmanager
import math
import os
from pathlib import Path
import tempfile

from arm_ftc.core.compiled import elementwise
from arm_ftc.core.integrator import rk4
from arm_ftc.core.models.base import ArmModel
from arm_ftc.core.models.urdf_text import read_urdf, UrdfError
from arm_ftc.core.transforms import JointTransforms
import numpy as np
import pinocchio as pin

PARAMETER_SETS = ('base', 'full')
INERTIAL_FIELDS = ('m', 'mx', 'my', 'mz', 'Ixx', 'Ixy', 'Iyy', 'Ixz', 'Iyz', 'Izz')
IDENTIFICATION_SEED = 20190717  # fixed: every process must find the same base parameters
IDENTIFICATION_STATES = 40      # random states per identification, on top of p / n
RANK_TOLERANCE = 1e-9           # |R_kk| / |R_00| below this: a dependent column
SPAN_TOLERANCE = 1e-9           # relative residual allowed when mapping to a model's basis


class UrdfArm(ArmModel):
    """A serial arm from a URDF: Pinocchio's M, C, G, forward dynamics and the regressor."""

    def __init__(self, urdf, joints=(), locked_positions=(), gravity=(0.0, 0.0, -9.81),
                 armature=(), parameters='base', closed_forms=None):
        """
        Build the arm.

        `urdf` is the URDF text or a path to it. `joints` names the controlled joints in the
        URDF's order (empty: every movable joint); the other movable joints are locked at
        `locked_positions`, one per locked joint in the URDF's order (empty: all at 0).
        `armature` has one entry per controlled joint (empty: none). `parameters` is "base",
        "full" or a key of `closed_forms` ({name: ArmModel class}) to take the basis of.
        """
        self.description = _read_description(urdf)
        self.tree = read_urdf(self.description)
        self.warnings = list(self.tree.warnings)
        self.full_model = _parse(self.tree.pinocchio_text)
        self.full_data = self.full_model.createData()
        mimics = self.tree.mimic_joints()
        movable = _movable_joints(self.full_model)
        independent = [name for name in movable if name not in mimics]
        controlled = self._controlled(independent, joints, mimics)
        locked = [name for name in independent if name not in controlled]
        locked_positions = np.array(locked_positions, dtype=float).ravel()
        if len(locked_positions) == 0:
            locked_positions = np.zeros(len(locked))
        if len(locked_positions) != len(locked):
            raise UrdfError('locked_positions', f'must have one entry per locked joint '
                            f"({len(locked)}: {', '.join(locked) or 'none'})")
        self.joint_names = tuple(controlled)
        self.joint_units = tuple('m' if self.tree.joints[name].prismatic else 'rad'
                                 for name in controlled)
        self.locked_joints = dict(zip(locked, locked_positions.tolist()))
        # A mimic joint of a locked leader is locked where its leader puts it; one of a
        # controlled leader is driven (the linear map below).
        self.mimic_locked = {name: m.multiplier * self.locked_joints[m.leader] + m.offset
                             for name, m in mimics.items() if m.leader in self.locked_joints}
        self._check_chain()
        self.model = self._reduce(locked + list(self.mimic_locked))
        self._mimic_map(mimics)
        self.model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
        self.full_model.gravity = self.model.gravity
        if np.ndim(armature) == 0:  # one number: every controlled joint
            armature = np.full(self.n, float(armature))
        armature = np.array(armature, dtype=float).ravel()
        if len(armature) == 0:
            armature = np.zeros(self.n)
        if len(armature) != self.n:
            raise UrdfError('armature', f'must have one entry per controlled joint ({self.n}: '
                            f"{', '.join(self.joint_names)})")
        if np.any(armature < 0):
            raise UrdfError('armature', 'must be >= 0')
        if self._select is None:
            self.model.armature = armature
        else:  # on the controlled coordinates; a driven mimic joint has none of its own
            full_armature = np.zeros(self.model.nv)
            full_armature[self._controlled_v] = armature
            self.model.armature = full_armature
        self.data = self.model.createData()
        self._zero = np.zeros(self.n)
        # Pinocchio's velocity and acceleration arguments of the regressor, reused every call:
        # the rows of one array, which their kernel fills in one argument
        self._argument_rows = np.zeros((3, self.n))
        self._arguments = tuple(self._argument_rows)
        self._zero_v = np.zeros(self.model.nv)
        self._check_inertia()
        self._tf_frames()
        self.full_names, self.full_theta = self._full_set()
        self._use_columns(np.eye(len(self.full_names)))
        self.parameter_names, self.theta = tuple(self.full_names), self.full_theta.copy()
        if parameters != 'full':
            names, independent, self.theta = self._base_parameters()
            self.parameter_names = tuple(names)
            self._use_columns(np.eye(len(self.full_names))[:, independent])
            if parameters != 'base':
                self._take_basis(parameters, closed_forms or {})

    # ------------------------------------------------------------------------- construction
    def _controlled(self, movable, joints, mimics):
        joints = list(joints)
        if not joints:
            joints = list(movable)
        for name in joints:
            if name in mimics:
                raise UrdfError('joints', f'{name!r} mimics {mimics[name].leader!r}, which '
                                'drives it: control the leader')
        unknown = [name for name in joints if name not in movable]
        if unknown:
            raise UrdfError('joints', f'{unknown[0]!r} is not a movable joint of the URDF '
                            f"(movable: {', '.join(movable) or 'none'})")
        if len(set(joints)) != len(joints):
            raise UrdfError('joints', 'names a joint twice')
        in_order = [name for name in movable if name in joints]
        if in_order != joints:
            raise UrdfError('joints', f"must be in the URDF's order ({', '.join(in_order)})")
        for name in joints:
            joint = self.full_model.joints[self.full_model.getJointId(name)]
            if joint.nq != 1 or joint.nv != 1:
                raise UrdfError('joints', f'{name!r} is a {joint.shortname()} joint; only '
                                'revolute, continuous and prismatic joints can be controlled')
        return joints

    def _check_chain(self):
        """Check that the controlled joints lie on one path from the root: a serial chain."""
        full = self.full_model
        ids = [full.getJointId(name) for name in self.joint_names]
        for before, after, name, next_name in zip(ids, ids[1:], self.joint_names,
                                                  self.joint_names[1:]):
            if before not in list(full.supports[after]):
                raise UrdfError('joints', f'{name!r} and {next_name!r} are on different '
                                'branches of the tree, not one chain: control the joints of '
                                'one chain (urdf.joints) and lock the others')

    def _mimic_map(self, mimics):
        """
        Map the controlled coordinates to the reduced model's: q_r = S q + b, v_r = S q'.

        Without a driven mimic joint S is the identity and the model is used as it is. With
        one, the arm is the reduced model constrained to that plane: M = S^T M_r S,
        C = S^T C_r(q_r, S q') S (the Christoffel form of the constrained Lagrangian, as S is
        constant), G = S^T G_r, Y = S^T Y_r(q_r, S q', S v, S a), and
        M q'' = tau - S^T h_r(q_r, S q') for the forward dynamics.
        """
        model = self.model
        driven = {name: m for name, m in mimics.items() if name not in self.mimic_locked}
        self.mimic_driven = driven
        self._select = None
        if not driven:
            return
        select = np.zeros((model.nv, self.n))
        offset = np.zeros(model.nq)
        column = {name: k for k, name in enumerate(self.joint_names)}
        self._controlled_v = []
        for name in self.joint_names:
            joint = model.joints[model.getJointId(name)]
            select[joint.idx_v, column[name]] = 1.0
            self._controlled_v.append(joint.idx_v)
        for name, mimic in driven.items():
            joint = model.joints[model.getJointId(name)]
            select[joint.idx_v, column[mimic.leader]] = mimic.multiplier
            offset[joint.idx_q] = mimic.offset
        self._select, self._select_t, self._offset = select, np.ascontiguousarray(select.T), offset

    def _check_inertia(self):
        """Check that M(0) is positive definite: every controlled joint moves some inertia."""
        mass = self.mass_matrix(np.zeros(self.n))
        try:
            np.linalg.cholesky(mass)
        except np.linalg.LinAlgError:
            j = int(np.argmin(np.diag(mass)))
            raise UrdfError('file', f'M(q = 0) is singular: joint {self.joint_names[j]!r} moves '
                            f'(almost) no inertia (M_jj = {mass[j, j]:.3g}): give the links it '
                            'moves an inertia about its axis, or set urdf.armature') from None

    def _reduce(self, locked):
        full = self.full_model
        reference = pin.neutral(full)
        for name, position in {**self.locked_joints, **self.mimic_locked}.items():
            joint = full.joints[full.getJointId(name)]
            if joint.nq == 1:  # continuous joints are revolute ones here (urdf_text)
                reference[joint.idx_q] = position
            else:
                raise UrdfError('joints', f'{name!r} is a {joint.shortname()} joint, which '
                                f'cannot be locked at one position')
        self.full_reference = reference
        if not locked:
            return full.copy()
        try:
            return pin.buildReducedModel(full, [full.getJointId(name) for name in locked],
                                         reference)
        except ValueError as error:  # Pinocchio's frames of a joint and a link of one name
            raise UrdfError('file', f'Pinocchio cannot lock joints of this URDF ({error}): give '
                            'the joint and the link of that name different names') from None

    def _use_columns(self, selection):
        """
        Make theta's regressor [Y_links, diag(a)] @ selection (11 n x p).

        A selection that only picks columns (each of its columns a unit vector: the base and the
        full set) is also kept as the picked column of each parameter (`_picked`), which
        `regressor` copies instead of multiplying.
        """
        links = 10 * (self.model.njoints - 1)
        self._links_to_theta = np.ascontiguousarray(selection[:links])
        self._armature_to_theta = np.ascontiguousarray(selection[links:])
        self._picked = None
        if np.all((selection == 0.0) | (selection == 1.0)) and \
                np.all(np.count_nonzero(selection, axis=0) == 1):
            column = np.argmax(selection, axis=0)
            # each parameter's column of [Y_links, diag(a)]: a link's below `links`, else the
            # armature of joint column - links; then Y's shape
            self._picked = (column, links, (self.n, len(column)))

    def _body_names(self):
        names = []
        for i in range(1, self.model.njoints):
            body = next((f.name for f in self.model.frames
                         if f.type == pin.FrameType.BODY and f.parentJoint == i), f'body{i}')
            names.append(body)
        return names

    def _full_set(self):
        names = [f'{body}_{field}' for body in self._body_names() for field in INERTIAL_FIELDS]
        names += [f'{joint}_armature' for joint in self.joint_names]
        theta = [self.model.inertias[i].toDynamicParameters()
                 for i in range(1, self.model.njoints)]
        return names, np.concatenate(theta + [np.array(self.model.armature)])

    def _base_parameters(self):
        stack = self._random_regressors(self._full_regressor_one_velocity)
        independent, dependent, combination = pivoted_qr_basis(stack, RANK_TOLERANCE)
        theta = self.full_theta[independent] + combination @ self.full_theta[dependent]
        names = [self.full_names[j] + ('R' if np.any(combination[i]) else '')
                 for i, j in enumerate(independent)]
        return names, independent, theta

    def _random_regressors(self, regressor, states=None):
        """Stack `regressor(q, v, a)` at seeded random states (rows: states x joints)."""
        rng = np.random.default_rng(IDENTIFICATION_SEED)
        count = states or IDENTIFICATION_STATES + len(self.full_names) // max(self.n, 1)
        rows = []
        for _ in range(count):
            q = rng.uniform(-math.pi, math.pi, self.n)
            v = rng.uniform(-3.0, 3.0, self.n)
            a = rng.uniform(-10.0, 10.0, self.n)
            rows.append(regressor(q, v, a))
        return np.vstack(rows)

    def _full_regressor_one_velocity(self, q, v, a):
        if self._select is None:
            links = pin.computeJointTorqueRegressor(self.model, self.data, q, v, a)
        else:
            select = self._select
            links = self._select_t @ pin.computeJointTorqueRegressor(
                self.model, self.data, select @ q + self._offset, select @ v, select @ a
            ).reshape(self.model.nv, -1)
        return np.hstack([links.reshape(self.n, -1), np.diag(a)])

    def _take_basis(self, name, closed_forms):
        if name not in closed_forms:
            raise UrdfError('parameters', f"must be one of {', '.join(PARAMETER_SETS)} or a "
                            f"closed-form model ({', '.join(sorted(closed_forms))})")
        target = closed_forms[name]()
        if target.n != self.n:
            raise UrdfError('parameters', f'model {name!r} has {target.n} joints, the URDF '
                            f'controls {self.n} ({", ".join(self.joint_names)})')
        base = self._random_regressors(lambda q, v, a: self.regressor(q, v, v, a))
        other = self._random_regressors(lambda q, v, a: target.regressor(q, v, v, a))
        transform = np.linalg.lstsq(base, other, rcond=None)[0]
        if np.linalg.norm(base @ transform - other) > SPAN_TOLERANCE * np.linalg.norm(other):
            raise UrdfError('parameters', f"the URDF's dynamics is not that of model {name!r} "
                            "(its regressor does not span the model's)")
        theta = np.linalg.lstsq(transform, self.theta, rcond=None)[0]
        if np.linalg.norm(transform @ theta - self.theta) > \
                SPAN_TOLERANCE * max(np.linalg.norm(self.theta), 1.0):
            raise UrdfError('parameters', f"the URDF's inertials are not expressible in model "
                            f"{name!r}'s parameters (e.g. a centre of mass it assumes on an axis)")
        self._use_columns(np.vstack([self._links_to_theta, self._armature_to_theta]) @ transform)
        self.parameter_names = tuple(target.parameter_names)
        self.theta = theta

    # ------------------------------------------------------------------------- ArmModel
    def mass_matrix(self, q):
        """M(q) by CRBA, armature included."""
        if self._select is not None:
            return self._select_t @ self._full_mass(self._full_q(q)) @ self._select
        mass = pin.crba(self.model, self.data, np.asarray(q, dtype=float)).reshape(self.n, self.n)
        return np.triu(mass) + np.triu(mass, 1).T

    def _full_q(self, q):
        return self._select @ np.asarray(q, dtype=float) + self._offset

    def _full_mass(self, q_full):
        nv = self.model.nv
        mass = pin.crba(self.model, self.data, q_full).reshape(nv, nv)
        return np.triu(mass) + np.triu(mass, 1).T

    def coriolis_matrix(self, q, qd):
        """Pinocchio's C(q, q'), the Christoffel form."""
        if self._select is not None:
            select = self._select
            return self._select_t @ pin.computeCoriolisMatrix(
                self.model, self.data, self._full_q(q),
                select @ np.asarray(qd, dtype=float)).reshape(self.model.nv, -1) @ select
        return pin.computeCoriolisMatrix(self.model, self.data, np.asarray(q, dtype=float),
                                         np.asarray(qd, dtype=float)).reshape(self.n, self.n)

    def gravity_torque(self, q):
        if self._select is not None:
            return self._select_t @ pin.computeGeneralizedGravity(self.model, self.data,
                                                                  self._full_q(q))
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float))

    def forward_dynamics(self, q, qd, torque):
        """Return q'' by ABA, armature included."""
        if self._select is not None:
            q_full = self._full_q(q)
            bias = pin.rnea(self.model, self.data, q_full, self._select @ qd, self._zero_v)
            mass = self._select_t @ self._full_mass(q_full) @ self._select
            return np.linalg.solve(mass, torque - self._select_t @ bias)
        return pin.aba(self.model, self.data, q, qd, torque)

    def integrate(self, q, qd, torque, h, steps):
        """Return (q, q') after `steps` RK4 steps of h (core.integrator), four ABAs a step."""
        if self._select is not None:
            return super().integrate(q, qd, torque, h, steps)
        return rk4(_aba, q, qd, torque, h, steps, self)

    def potential_energy(self, q):
        if self._select is not None:
            return pin.computePotentialEnergy(self.model, self.data, self._full_q(q))
        return pin.computePotentialEnergy(self.model, self.data, np.asarray(q, dtype=float))

    def link_regressor(self, q, qd, v, a):
        """Return the two-velocity regressor of the bodies' inertia, n x 10 n (no armature)."""
        model, data, regressor = self.model, self.data, pin.computeJointTorqueRegressor
        if self._select is not None:
            select = self._select
            q, qd, v, a = self._full_q(q), select @ qd, select @ v, select @ a
            links = regressor(model, data, q, (qd + v) * _ROOT8, 0.5 * a).reshape(model.nv, -1)
            links = links * 2.0
            links -= regressor(model, data, q, 0.5 * (qd - v), self._zero_v).reshape(
                model.nv, -1)
            return self._select_t @ links
        first, second = self._two_regressors(q, qd, v, a)
        _two_minus(first, second)
        return first

    def _two_regressors(self, q, qd, v, a):
        """
        Return Pinocchio's two regressors of the two-velocity form, Y1 and Y1', each n x 10 n.

        Y_links = 2 Y1 - Y1': Y1 at velocity (q' + v) / (2 sqrt 2) and acceleration a / 2, Y1'
        at velocity (q' - v) / 2 and none. For an arm without a driven mimic joint.
        """
        model, data, regressor = self.model, self.data, pin.computeJointTorqueRegressor
        fast, half_a, slow = self._arguments
        _regressor_arguments(qd, v, a, self._argument_rows)
        first = regressor(model, data, q, fast, half_a)
        second = regressor(model, data, q, slow, self._zero)
        if first.ndim == 1:  # one joint: Pinocchio's 1 x 10 arrives flat
            first, second = first.reshape(1, -1), second.reshape(1, -1)
        return first, second

    def regressor(self, q, qd, v, a):
        """
        Y(q, q', v, a) of `theta`: Y_links A + diag(a) B, A and B fixed for the parameter set.

        A and B pick (base, full) or combine (a model's basis) the columns of the full set's
        regressor [Y_links, diag(a)]. Picked, Y is copied from Pinocchio's two regressors of
        `_two_regressors` column by column in one kernel, Y_links as 2 Y1 - Y1' entry by entry as
        there (a product by A's ones and zeros gives the same numbers, up to the sign of a
        zero); combined, Y_links A is a matrix product and diag(a) B is added in a kernel.
        """
        if self._select is not None:
            out = self.link_regressor(q, qd, v, a) @ self._links_to_theta
            out += a[:, None] * self._armature_to_theta
            return out
        first, second = self._two_regressors(q, qd, v, a)
        picked = self._picked
        if picked is not None:
            column, links, shape = picked
            out = np.empty(shape)
            _picked_columns(first, second, a, column, links, out)
            return out
        _two_minus(first, second)
        out = first @ self._links_to_theta
        _add_armature(out, a, self._armature_to_theta)
        return out

    def full_regressor(self, q, qd, v, a):
        """Return the regressor of the full parameter set (`full_names`), n x 11 n."""
        q, qd, v, a = (np.asarray(x, dtype=float) for x in (q, qd, v, a))
        return np.hstack([self.link_regressor(q, qd, v, a), np.diag(a)])

    # ------------------------------------------------------------------------- drawing
    def full_configuration(self, q):
        """Return the URDF's configuration: q on the controlled joints, the locked elsewhere."""
        full = self.full_reference.copy()
        positions = self.joint_state(np.asarray(q, dtype=float), self._zero)[0]
        full[self._state_q] = positions
        return full

    # ------------------------------------------------------------------------- viewers
    def _tf_frames(self):
        """
        Prepare the state every joint publishes, and each URDF joint's transform per step.

        `state_names`: the controlled joints, then the other movable ones in Pinocchio's order
        (locked, and mimic joints at their leader's q_m = multiplier q_leader + offset), so
        that joint_states poses the whole arm. `tf_static`: (parent link, child link, xyz,
        quaternion x y z w) of each fixed joint; `tf_moving`: (parent, child) of each movable
        one, in the URDF's order, whose transform `transforms` (core.transforms.JointTransforms)
        gives at the positions of `state_names`.
        """
        full = self.full_model
        movable = _movable_joints(full)
        others = [name for name in movable if name not in self.joint_names]
        self.state_names = self.joint_names + tuple(others)
        self._state_q = [full.joints[full.getJointId(name)].idx_q for name in self.state_names]
        column = {name: k for k, name in enumerate(self.joint_names)}
        gain = np.zeros((len(others), self.n))
        offset = np.zeros(len(others))
        for row, name in enumerate(others):
            if name in self.mimic_driven:
                mimic = self.mimic_driven[name]
                gain[row, column[mimic.leader]] = mimic.multiplier
                offset[row] = mimic.offset
            else:
                offset[row] = self.full_reference[full.joints[full.getJointId(name)].idx_q]
        self._others_gain, self._others_offset = gain, offset
        self.tf_static, self.tf_moving = [], []
        index = {name: k for k, name in enumerate(self.state_names)}
        rows = []
        for joint in self.tree.joints.values():
            rotation = pin.rpy.rpyToMatrix(*joint.rpy)
            quaternion = pin.Quaternion(rotation).coeffs().copy()  # x y z w
            if not joint.movable:
                self.tf_static.append((joint.parent, joint.child, np.array(joint.xyz),
                                       quaternion))
                continue
            self.tf_moving.append((joint.parent, joint.child))
            axis = np.array(joint.axis) / np.linalg.norm(joint.axis)
            vector, w = quaternion[:3], quaternion[3]
            turned = np.concatenate([w * axis + np.cross(vector, axis), [-vector @ axis]])
            rows.append((index[joint.name], joint.prismatic, np.array(joint.xyz), quaternion,
                         turned, rotation @ axis))
        # Per moving joint: its index in state_names, half its turn per unit (0 if prismatic),
        # then the constants of the transform, as floats for a loop of plain arithmetic.
        self.transforms = JointTransforms(
            (i, 0.0 if prismatic else 0.5, *xyz, *(axis_slide * prismatic), *quaternion, *turned)
            for i, prismatic, xyz, quaternion, turned, axis_slide in rows)

    def joint_state(self, q, qd):
        """Return the position and velocity of every joint of `state_names`, from q and q'."""
        if len(self.state_names) == self.n:
            return q, qd
        return (np.concatenate([q, self._others_gain @ q + self._others_offset]),
                np.concatenate([qd, self._others_gain @ qd]))

    def skeleton(self, q):
        """
        Return the arm as line segments, an (s, 2, 3) array of base-frame points.

        One segment from each joint's parent joint (the base for the first) to the joint, then
        one from each leaf joint to the farthest frame it carries (a tool or tip link), by
        forward kinematics of the whole URDF with the locked joints at their positions.
        """
        model, data = self.full_model, self.full_data
        pin.framesForwardKinematics(model, data, self.full_configuration(q))
        origin = [data.oMi[i].translation.copy() for i in range(model.njoints)]
        segments = [(origin[model.parents[i]], origin[i]) for i in range(1, model.njoints)]
        children = {model.parents[i] for i in range(1, model.njoints)}
        for joint in range(1, model.njoints):
            if joint in children:
                continue
            frames = [k for k, f in enumerate(model.frames) if f.parentJoint == joint]
            tips = [data.oMf[k].translation for k in frames]
            far = max(tips, key=lambda p: np.linalg.norm(p - origin[joint]), default=None)
            if far is not None and np.linalg.norm(far - origin[joint]) > 0.0:
                segments.append((origin[joint], far.copy()))
        return np.array(segments, dtype=float)


_ROOT8 = 1.0 / math.sqrt(8.0)  # (q' + v) / (2 sqrt 2)


def _aba(q, qd, torque, arm):
    """Return q'' by ABA: `rk4`'s acceleration of a URDF arm without a driven mimic joint."""
    return pin.aba(arm.model, arm.data, q, qd, torque)


# The kernels of the two-velocity regressor (core.compiled), one arm's arrays, a call each.
@elementwise
def _regressor_arguments(qd, v, a, rows):
    """Write Pinocchio's arguments (q' + v) / (2 sqrt 2), a / 2 and (q' - v) / 2 into rows."""
    for i in range(qd.size):
        rows[0, i] = (qd[i] + v[i]) * _ROOT8
        rows[1, i] = 0.5 * a[i]
        rows[2, i] = 0.5 * (qd[i] - v[i])


@elementwise
def _picked_columns(first, second, a, column, links, out):
    """
    Write Y's columns into out: 2 first - second for a link parameter, a_j in row j for joint j's.

    column[k] is parameter k's column of [Y_links, diag(a)]: of Y_links below `links`, else the
    armature of joint column[k] - links; the armature's 0.0 + a_j and 0.0 elsewhere are what
    the product by ones and zeros gives.
    """
    rows, columns = out.shape
    for i in range(rows):
        for k in range(columns):
            c = column[k]
            if c < links:
                out[i, k] = first[i, c] * 2.0 - second[i, c]
            elif c - links == i:
                out[i, k] = 0.0 + a[i]
            else:
                out[i, k] = 0.0


@elementwise
def _two_minus(first, second):
    """Write Y_links = first * 2 - second into first: Pinocchio's two regressors combined."""
    rows, columns = first.shape
    for i in range(rows):
        for k in range(columns):
            first[i, k] = first[i, k] * 2.0 - second[i, k]


@elementwise
def _add_armature(out, a, armature_to_theta):
    """Add a[:, None] * armature_to_theta to out, entry by entry (diag(a) B)."""
    rows, columns = out.shape
    for i in range(rows):
        for k in range(columns):
            out[i, k] += a[i] * armature_to_theta[i, k]


def pivoted_qr_basis(matrix, tolerance):
    """
    Independent columns of `matrix` by Householder QR with column pivoting (Businger-Golub).

    Returns (independent, dependent, K): sorted column indices and the (r, p - r) matrix with
    matrix[:, dependent] = matrix[:, independent] @ K (to rounding; entries below 1e-12 of the
    largest are zeroed, so that an exact zero stays one).
    """
    work = np.array(matrix, dtype=float)
    rows, columns = work.shape
    order = np.arange(columns)
    rank = 0
    for k in range(min(rows, columns)):
        norms = np.einsum('ij,ij->j', work[k:, k:], work[k:, k:])
        j = k + int(np.argmax(norms))
        if k == 0:
            scale = math.sqrt(norms.max())
        if math.sqrt(norms[j - k]) <= tolerance * scale or scale == 0.0:
            break
        work[:, [k, j]] = work[:, [j, k]]
        order[[k, j]] = order[[j, k]]
        x = work[k:, k]
        alpha = -math.copysign(np.linalg.norm(x), x[0])
        u = x.copy()
        u[0] -= alpha
        u /= np.linalg.norm(u)
        work[k:, k:] -= 2.0 * np.outer(u, u @ work[k:, k:])
        rank = k + 1
    r11, r12 = np.triu(work[:rank, :rank]), work[:rank, rank:]
    combination = np.linalg.solve(r11, r12) if rank else np.zeros((0, columns))
    if combination.size:
        combination[np.abs(combination) < 1e-12 * np.abs(combination).max()] = 0.0
    independent, dependent = order[:rank], order[rank:]
    sort = np.argsort(independent)
    keep = np.argsort(dependent)
    return independent[sort], dependent[keep], combination[sort][:, keep]


def _read_description(urdf):
    text = str(urdf)
    if text.lstrip().startswith('<'):
        return text
    try:
        return Path(text).read_text(encoding='utf-8')
    except OSError as error:
        raise UrdfError('file', f'cannot read it ({error.strerror or error})') from None


@contextmanager
def _captured_stderr(sink):
    """Collect what C++ code writes to file descriptor 2 (urdfdom's errors) into `sink`."""
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode='w+b') as capture:
        os.dup2(capture.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            capture.seek(0)
            sink.append(capture.read().decode('utf-8', 'replace'))


def _parse(description):
    messages = []
    try:
        with _captured_stderr(messages):
            return pin.buildModelFromXML(description)
    except (ValueError, RuntimeError) as error:
        errors = [line.split('Error:', 1)[1].strip()
                  for line in ''.join(messages).splitlines() if 'Error:' in line]
        detail = errors[0] if errors else ' '.join(str(error).split())
        raise UrdfError('file', f'not a valid URDF ({detail})') from None


def _movable_joints(model):
    return [model.names[i] for i in range(1, model.njoints)]
