"""The arm with backlash under a zero-order-hold torque, integrated over each control period."""
import math

from arm_ftc.core.backlash import Backlash
from arm_ftc.core.compiled import elementwise, floats
import numpy as np


class Plant:
    """
    State (q, q') of `model` driven through `backlash`; `step(tau)` advances one period.

    The commanded torque is held over the period (zero-order hold). Backlash is rate independent,
    so its output psi is exact once per sample and is constant over the period too; the rigid-body
    ODE is then smooth within the period and classical RK4 with `substeps` fixed steps
    (`model.integrate`, core.integrator) is fourth-order accurate (tests check energy
    conservation and step-size convergence).

    This is the model engine; `core.mujoco_plant.MujocoPlant` is the same drive and limits with
    MuJoCo integrating instead (it replaces `_integrate`).

    Two optional limits of a real arm, both off by default (empty or None), so that the paper's
    runs stay bit-identical to a plant without them:

    - `effort_limit` (N m per joint): the drive saturates, so the commanded torque is clipped to
      [-limit, limit] *before* the backlash; `tau_applied` holds the clipped torque of the last
      step and `saturated` the joints it clipped. The controller is not told: unless it is given
      its own `controller.effort_limit` (see `core.controller.SaturatingController`), its adaptive
      law (17) keeps integrating as if its unclipped tau had been applied, and the saturation only
      shows up to it as tracking error (windup).
    - `position_lower`, `position_upper` (rad per joint): hard stops. After every RK4 substep a
      joint past a stop is put back on it and its velocity into the stop zeroed (an inelastic
      impact); the velocity away from the stop is kept, so the arm can leave it.
    """

    def __init__(self, model, backlash: Backlash, period, substeps, initial_position,
                 initial_velocity=None, effort_limit=None, position_lower=None,
                 position_upper=None):
        self.model = model
        self.backlash = backlash
        self.period = float(period)
        self.substeps = int(substeps)
        self.q = np.array(initial_position, dtype=float)
        if initial_velocity is None or len(initial_velocity) == 0:
            initial_velocity = np.zeros(model.n)
        self.qd = np.array(initial_velocity, dtype=float)
        self.effort = backlash.output.copy()
        self.effort_limit = _optional(effort_limit)
        self.position_lower = _optional(position_lower)
        self.position_upper = _optional(position_upper)
        self.tau_applied = np.zeros(model.n)
        self.saturated = np.zeros(model.n, dtype=bool)

    def step(self, torque):
        """Apply torque for one period; return psi, the torque after the backlash."""
        torque = floats(torque)
        if self.effort_limit is not None:
            applied = np.minimum(np.maximum(torque, -self.effort_limit), self.effort_limit)
            self.saturated = applied != torque
            torque = applied
        self.tau_applied = torque
        psi = self.backlash.step(torque)
        self._integrate(psi)
        self.effort = psi
        return psi

    def _integrate(self, psi):
        """Advance (q, q') over the period under psi: the engine (`mujoco_plant` has another)."""
        h = self.period / self.substeps
        if self.position_lower is None and self.position_upper is None:
            self.q, self.qd = self.model.integrate(self.q, self.qd, psi, h, self.substeps)
        else:
            q, qd = self.q, self.qd
            for _ in range(self.substeps):
                q, qd = self._hard_stop(*self.model.integrate(q, qd, psi, h, 1))
            self.q, self.qd = q, qd

    def guarded_step(self, k, torque, t_k, t_next, *, torque_bound=math.inf, state_bound=math.inf):
        """
        Make step k as the closed loop and the plant node both make it.

        Check tau_k, step, then check the state reached (`divergence`). Return (psi, reason):
        reason is "" or why the run must stop now; psi is None when tau_k failed its check and
        nothing was applied.
        """
        torque = floats(torque)
        if not _within(torque, torque_bound):  # the common case first: one compiled check
            return None, divergence(k, t_k, self.model.joint_names, tau=torque,
                                    torque_bound=torque_bound)
        psi = self.step(torque)
        if _state_within(self.q, self.qd, state_bound):
            return psi, ''
        return psi, divergence(k, t_next, self.model.joint_names, q=self.q, qd=self.qd,
                               state_bound=state_bound)

    def _hard_stop(self, q, qd):
        if self.position_lower is not None:
            below = q < self.position_lower
            if below.any():
                q = np.where(below, self.position_lower, q)
                qd = np.where(below, np.maximum(qd, 0.0), qd)
        if self.position_upper is not None:
            above = q > self.position_upper
            if above.any():
                q = np.where(above, self.position_upper, q)
                qd = np.where(above, np.minimum(qd, 0.0), qd)
        return q, qd


def _optional(values):
    """Return None for an absent per-joint limit (None or empty), else a float array."""
    if values is None or len(values) == 0:
        return None
    return np.array(values, dtype=float)


def divergence(step, t, joint_names, *, tau=None, torque_bound=math.inf, q=None, qd=None,
               state_bound=math.inf):
    """
    Return why a run must stop now, or "": the one divergence check of loop and node alike.

    Give either the commanded torque `tau` of step `step` (at time t_k = `t`), checked against
    `torque_bound` (controller.torque_bound) before the plant applies it, or the plant state
    `q`, `qd` reached after step `step` (at `t` = t_k+1), checked against `state_bound`
    (plant.state_bound). A value that is non-finite or whose magnitude exceeds its bound gives a
    one-line reason naming the signal, the joint, the value and the bound, e.g.

        out-of-bounds plant state after step 223 (t = 0.224000 s): qd[joint_3] = 1043.21 exceeds
        plant.state_bound = 1000
    """
    # The common case first, cheaply: one compiled pass (numpy's per-call overhead dominates at
    # arm-sized n).
    if tau is not None:
        if _within(np.asarray(tau, dtype=float), float(torque_bound)):
            return ''
    elif _state_within(np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                       float(state_bound)):
        return ''
    if tau is not None:
        checks = (('tau', tau, torque_bound, 'controller.torque_bound'),)
        what, when = 'torque', 'at'
    else:
        checks = (('q', q, state_bound, 'plant.state_bound'),
                  ('qd', qd, state_bound, 'plant.state_bound'))
        what, when = 'plant state', 'after'
    for name, values, bound, parameter in checks:
        values = np.asarray(values)
        within = np.abs(values) <= bound  # False for NaN
        if within.all():
            continue
        j = int(np.flatnonzero(~within)[0])
        value = float(values[j])
        where = f'{what} {when} step {step} (t = {t:.6f} s): {name}[{joint_names[j]}] = '
        if math.isfinite(value):
            return f'out-of-bounds {where}{value:.6g} exceeds {parameter} = {bound:g}'
        return f'non-finite {where}{value} ({parameter} = {bound:g})'
    return ''


@elementwise
def _state_within(q, qd, bound):
    """Return whether every |q| and |q'| <= bound (False for NaN)."""
    return _within(q, bound) and _within(qd, bound)


@elementwise
def _within(values, bound):
    """Return whether every |value| <= bound, of an array of any shape (False for NaN)."""
    for i in range(values.size):
        if not abs(values.flat[i]) <= bound:
            return False
    return True
