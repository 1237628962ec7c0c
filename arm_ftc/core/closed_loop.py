"""The closed loop without ROS: the blocks chained exactly as the node graph chains them.

Per control step k, at t_k = k h (h in integer nanoseconds, as the graph's /clock carries it):

    plant state (q_k, q'_k)  ->  reference xd(t_k), xd'(t_k)
      -> controller.virtual_control -> alpha1_k -> command_filter.step -> x2c_k, x2c'_k
      -> controller.step -> tau_k -> plant.step (backlash, then RK4 over [t_k, t_k+1])

It is the oracle the node graph is tested against and the baseline of the benchmarks.
"""
from dataclasses import dataclass

import numpy as np

# Signals recorded per step, with their width: "n" joints or "p" model parameters.
SIGNALS = (("q", "n"), ("qd", "n"), ("xd", "n"), ("xd_dot", "n"), ("alpha1", "n"), ("x2c", "n"),
           ("x2c_dot", "n"), ("tau", "n"), ("psi", "n"), ("theta_hat", "p"), ("x1_tilde", "n"),
           ("v1", "n"), ("v2", "n"), ("xi1", "n"))


@dataclass
class Trajectory:
    """Time series of one run: `t` (s) and one (steps, width) array per name in SIGNALS.

    Row k holds the values used at step k: q_k, the tau_k computed from it, the psi_k = phi(tau_k)
    applied over [t_k, t_k+1], and theta^_k, xi1_k as they were when tau_k was computed.
    """
    t: np.ndarray
    signals: dict
    stop_reason: str = ""

    def __getitem__(self, name):
        return self.t if name == "t" else self.signals[name]

    @property
    def ote(self):
        return np.linalg.norm(self.signals["x1_tilde"], axis=1)


class ClosedLoop:
    def __init__(self, plant, reference, command_filter, controller, period_ns):
        self.plant = plant
        self.reference = reference
        self.command_filter = command_filter
        self.controller = controller
        self.period_ns = int(period_ns)

    def run(self, steps):
        n, p = self.plant.model.n, self.plant.model.p
        widths = {"n": n, "p": p}
        out = {name: np.empty((steps, widths[w])) for name, w in SIGNALS}
        t = np.arange(steps) * self.period_ns / 1e9
        plant, controller = self.plant, self.controller
        stop_reason = ""
        for k in range(steps):
            q, qd = plant.q, plant.qd
            xd, xd_dot = self.reference.evaluate((k * self.period_ns) / 1e9)
            theta_hat, xi1 = controller.theta_hat, controller.xi1
            alpha1 = controller.virtual_control(q, xd, xd_dot)
            x2c, x2c_dot = self.command_filter.step(alpha1)
            tau = controller.step(q, qd, alpha1, x2c, x2c_dot)
            if not np.all(np.isfinite(tau)):
                stop_reason = f"non-finite torque at step {k} (t = {t[k]:.6f} s)"
                steps = k
                break
            psi = plant.step(tau)
            for name, value in (("q", q), ("qd", qd), ("xd", xd), ("xd_dot", xd_dot), ("alpha1", alpha1),
                                ("x2c", x2c), ("x2c_dot", x2c_dot), ("tau", tau), ("psi", psi),
                                ("theta_hat", theta_hat), ("x1_tilde", controller.x1_tilde),
                                ("v1", controller.v1), ("v2", controller.v2), ("xi1", xi1)):
                out[name][k] = value
            if not (np.all(np.isfinite(plant.q)) and np.all(np.isfinite(plant.qd))):
                stop_reason = f"non-finite plant state after step {k} (t = {t[k]:.6f} s)"
                steps = k + 1
                break
        return Trajectory(t[:steps], {name: a[:steps] for name, a in out.items()}, stop_reason)
