"""
The closed loop without ROS: the blocks chained exactly as the node graph chains them.

Per control step k, at t_k = k h (h in integer nanoseconds, as the graph's /clock carries it):

    plant state (q_k, q'_k)  ->  reference xd(t_k), xd'(t_k)
      -> controller.virtual_control -> alpha1_k -> command_filter.step -> x2c_k, x2c'_k
      -> controller.step -> tau_k -> plant.step (backlash, then RK4 over [t_k, t_k+1])

It is the oracle the node graph is tested against and the baseline of the benchmarks.

The run ends early, with `Trajectory.stop_reason`, when `plant.divergence` finds tau_k
non-finite or beyond `torque_bound` (row k is kept, with the offending tau and NaN for psi and
tau_applied, which were never applied -- a bag of the graph holds the same row), or the state
q_k+1, q'_k+1 non-finite or beyond `state_bound` (rows 0..k are kept, all finite). The plant node
steps with the same `Plant.guarded_step`, so the graph stops at the same step.
"""
from dataclasses import dataclass
import math

from arm_ftc.core.compiled import elementwise, inline
import numpy as np

# Signals recorded per step, with their width: "n" joints or "p" model parameters.
SIGNALS = (('q', 'n'), ('qd', 'n'), ('xd', 'n'), ('xd_dot', 'n'), ('alpha1', 'n'), ('x2c', 'n'),
           ('x2c_dot', 'n'), ('tau', 'n'), ('psi', 'n'), ('theta_hat', 'p'), ('x1_tilde', 'n'),
           ('v1', 'n'), ('v2', 'n'), ('xi1', 'n'), ('tau_applied', 'n'))


@dataclass
class Trajectory:
    """
    Time series of one run: `t` (s) and one (steps, width) array per name in SIGNALS.

    Row k holds the values used at step k: q_k, the tau_k computed from it, the torque
    tau_applied_k the drive passed on (tau_k clipped to plant.effort_limit; tau_k itself when that
    is off), the psi_k = phi(tau_applied_k) applied over [t_k, t_k+1], and theta^_k, xi1_k as they
    were when tau_k was computed.

    No topic carries tau_applied (the plant node's joint_states effort is psi), so a Trajectory
    built without it (`analysis.run.load_run` from a bag) gets tau_applied = tau: exact for a run
    without plant.effort_limit; with one, clip tau by the run's limit.
    """

    t: np.ndarray
    signals: dict
    stop_reason: str = ''

    def __post_init__(self):
        if 'tau_applied' not in self.signals and 'tau' in self.signals:
            self.signals['tau_applied'] = self.signals['tau']

    def __getitem__(self, name):
        return self.t if name == 't' else self.signals[name]

    @property
    def ote(self):
        return np.linalg.norm(self.signals['x1_tilde'], axis=1)


class ClosedLoop:
    def __init__(self, plant, reference, command_filter, controller, period_ns, *,
                 state_bound=math.inf, torque_bound=math.inf):
        """
        Chain the blocks, one control step every `period_ns` nanoseconds.

        The bounds (plant.state_bound, controller.torque_bound) default to none: only a
        non-finite state or torque stops a run then.
        """
        self.plant = plant
        self.reference = reference
        self.command_filter = command_filter
        self.controller = controller
        self.period_ns = int(period_ns)
        self.state_bound = float(state_bound)
        self.torque_bound = float(torque_bound)

    def control(self, k):
        """
        Make the controller's half of step k, up to tau_k; return the step's signals.

        (q, q', xd, xd', theta^, xi1, alpha1, x2c, x2c', tau), theta^ and xi1 as they were
        when tau_k was computed. The plant's half is `plant.guarded_step` (or, for a batch of
        runs, the study's batch engine, which checks each run on its own).
        """
        plant, controller = self.plant, self.controller
        q, qd = plant.q, plant.qd
        xd, xd_dot = self.reference.evaluate((k * self.period_ns) / 1e9)
        theta_hat, xi1 = controller.theta_hat, controller.xi1
        alpha1 = controller.virtual_control(q, xd, xd_dot)
        x2c, x2c_dot = self.command_filter.step(alpha1)
        tau = controller.step(q, qd, alpha1, x2c, x2c_dot)
        return q, qd, xd, xd_dot, theta_hat, xi1, alpha1, x2c, x2c_dot, tau

    def run(self, steps):
        n, p = self.plant.model.n, self.plant.model.p
        widths = {'n': n, 'p': p}
        # One buffer holds every signal, each a (steps, width) block in SIGNALS' order, which
        # `_record` fills a row of each per step (one call) and the Trajectory views as it is.
        blocks, start = {}, 0
        for name, w in SIGNALS:
            blocks[name] = (start * steps, widths[w])
            start += widths[w]
        record = np.empty(steps * start)
        t = np.arange(steps) * self.period_ns / 1e9
        plant, controller = self.plant, self.controller
        state_bound, torque_bound = self.state_bound, self.torque_bound
        period_ns = self.period_ns
        not_applied = np.full(n, np.nan)
        stop_reason = ''
        for k in range(steps):
            q, qd, xd, xd_dot, theta_hat, xi1, alpha1, x2c, x2c_dot, tau = self.control(k)
            psi, stop_reason = plant.guarded_step(
                k, tau, (k * period_ns) / 1e9, ((k + 1) * period_ns) / 1e9,
                torque_bound=torque_bound, state_bound=state_bound)
            if psi is None:
                psi = tau_applied = not_applied
            else:
                tau_applied = plant.tau_applied
            _record(record, steps, k, q, qd, xd, xd_dot, alpha1, x2c, x2c_dot, tau, psi,
                    theta_hat, controller.x1_tilde, controller.v1, controller.v2, xi1,
                    tau_applied)
            if stop_reason:
                done = k + 1
                break
        else:
            done = steps
        signals = {name: record[offset:offset + done * w].reshape(done, w)
                   for name, (offset, w) in blocks.items()}
        return Trajectory(t[:done], signals, stop_reason)


@inline
def _put(record, steps, k, start, x):
    """Copy x into row k of the (steps, x.size) block at `start` columns; return its end."""
    base = start * steps + k * x.size
    for j in range(x.size):
        record[base + j] = x.flat[j]
    return start + x.size


@elementwise
def _record(record, steps, k, q, qd, xd, xd_dot, alpha1, x2c, x2c_dot, tau, psi, theta_hat,
            x1_tilde, v1, v2, xi1, tau_applied):
    """Copy step k's signals, in SIGNALS' order, into their rows of `record` (core.compiled)."""
    start = _put(record, steps, k, 0, q)
    start = _put(record, steps, k, start, qd)
    start = _put(record, steps, k, start, xd)
    start = _put(record, steps, k, start, xd_dot)
    start = _put(record, steps, k, start, alpha1)
    start = _put(record, steps, k, start, x2c)
    start = _put(record, steps, k, start, x2c_dot)
    start = _put(record, steps, k, start, tau)
    start = _put(record, steps, k, start, psi)
    start = _put(record, steps, k, start, theta_hat)
    start = _put(record, steps, k, start, x1_tilde)
    start = _put(record, steps, k, start, v1)
    start = _put(record, steps, k, start, v2)
    start = _put(record, steps, k, start, xi1)
    _put(record, steps, k, start, tau_applied)
