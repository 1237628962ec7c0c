"""Build the core's blocks from a validated Config: the one place parameters meet equations.

The nodes and the ROS-free closed loop both call these, so a parameter means the same thing in
both.
"""
import numpy as np

from arm_ftc.core.backlash import Backlash
from arm_ftc.core.closed_loop import ClosedLoop
from arm_ftc.core.command_filter import CommandFilter
from arm_ftc.core.controller import BacksteppingController
from arm_ftc.core.plant import Plant
from arm_ftc.core.reference import SetpointReference, SinusoidReference


def make_plant(config):
    backlash = Backlash(config["plant.backlash.slope"], config["plant.backlash.right"],
                        config["plant.backlash.left"], config["plant.backlash.initial_output"])
    return Plant(config.model, backlash, config["control_period"], config["plant.substeps"],
                 config["plant.initial_position"], config["plant.initial_velocity"],
                 effort_limit=config["plant.effort_limit"],
                 position_lower=config["plant.position_limit_lower"],
                 position_upper=config["plant.position_limit_upper"])


def make_reference(config):
    if config["reference.type"] == "setpoint":
        return SetpointReference(config["reference.offset"])
    return SinusoidReference(config["reference.amplitude"], config["reference.frequency"],
                             config["reference.phase"], config["reference.offset"])


def make_command_filter(config):
    return CommandFilter(config["command_filter.r1"], config["command_filter.r2"],
                         config["control_period"], config["command_filter.substeps"],
                         config["command_filter.discretisation"])


class SaturatingController(BacksteppingController):
    """The controller of (16)-(19) with an effort limit it knows, and anti-windup.

    The paper's controller assumes its tau is applied. A saturating drive (plant.effort_limit)
    breaks that, and the plant cannot tell the controller, so then the adaptive law (17) keeps
    integrating on the tracking error that its unapplied torque leaves (windup): theta^ drifts
    away to explain an error the parameters did not cause. Given the limit
    (controller.effort_limit), this controller clips its own tau to [-limit, limit] and, on every
    step where it clipped any joint, holds theta^ where it was (theta^_k+1 = theta^_k, leakage
    included): conditional integration, the simplest standard anti-windup. Everything else --
    alpha1, the compensation xi1 (19), which answers the command filter's error and not the
    saturation -- is unchanged, and saturation then shows up only as tracking error.
    `saturated` holds the joints clipped in the last step. (It lives here, not in
    core/controller.py, only because that file was not ours to change.)

    It is off by default because it is a trade, not a fix (measured in test/test_safety.py).
    Example 1 with a 600-800 N m drive limit, which its start-up transient hits: theta^ stays
    within 9.3 of theta^(0) instead of winding up to 29-961, and at 700 N m the loop tracks where
    without it the torque runs away (beyond 1e6 N m at 5 s); but with theta^ learning less, its
    steady error is up to twice as large. Example 2 with (300, 90) N m: its start-up saturation
    is where the paper's controller adapts theta^ away from theta/2; frozen there, the loop loses
    the reference (RMS error 47 rad against 0.002). The leakage rho of (17) already bounds the
    windup; the anti-windup helps where the error during saturation is not the parameters' fault.
    """

    def __init__(self, model, *, effort_limit, **gains):
        super().__init__(model, **gains)
        self.effort_limit = np.array(effort_limit, dtype=float)
        self.saturated = np.zeros(model.n, dtype=bool)

    def step(self, q, qd, alpha1, x2c, x2c_dot):
        theta_hat = self.theta_hat
        tau = super().step(q, qd, alpha1, x2c, x2c_dot)
        limited = np.minimum(np.maximum(tau, -self.effort_limit), self.effort_limit)
        self.saturated = limited != tau
        if self.saturated.any():
            self.theta_hat = theta_hat  # step() rebinds theta_hat, so this is the value before it
        return limited


def make_controller(config):
    """The paper's controller; with controller.effort_limit, the anti-windup SaturatingController."""
    gains = dict(
        k1=config["controller.k1"], k2=config["controller.k2"],
        phi1=config["controller.phi1"], phi2=config["controller.phi2"],
        kappa1=config["controller.kappa1"],
        gamma=(config["controller.gamma_numerator"], config["controller.gamma_denominator"]),
        adaptation_gain=config["controller.adaptation_gain"], rho=config["controller.rho"],
        initial_estimate=config["controller.initial_estimate"], period=config["control_period"],
        substeps=config["controller.substeps"])
    if len(config["controller.effort_limit"]):
        return SaturatingController(config.model, effort_limit=config["controller.effort_limit"], **gains)
    return BacksteppingController(config.model, **gains)


def make_closed_loop(config):
    return ClosedLoop(make_plant(config), make_reference(config), make_command_filter(config),
                      make_controller(config), config.period_ns, state_bound=config["plant.state_bound"],
                      torque_bound=config["controller.torque_bound"])


def simulate(config, steps=None):
    """Run the ROS-free closed loop for `steps` (default: the configured duration)."""
    return make_closed_loop(config).run(config.steps if steps is None else steps)
