"""
Build the core's blocks from a validated Config: the one place parameters meet equations.

The nodes and the ROS-free closed loop both call these, so a parameter means the same thing in
both.
"""

from arm_ftc.core.backlash import Backlash
from arm_ftc.core.closed_loop import ClosedLoop
from arm_ftc.core.command_filter import CommandFilter
from arm_ftc.core.controller import BacksteppingController, SaturatingController
from arm_ftc.core.plant import Plant
from arm_ftc.core.reference import SetpointReference, SinusoidReference
from arm_ftc.parameters import make_run_physics


def make_plant(config):
    """Build the plant of plant.engine: the model's dynamics (Plant) or MuJoCo's (MujocoPlant)."""
    backlash = Backlash(config['plant.backlash.slope'], config['plant.backlash.right'],
                        config['plant.backlash.left'], config['plant.backlash.initial_output'])
    arguments = (config.model, backlash, config['control_period'], config['plant.substeps'],
                 config['plant.initial_position'], config['plant.initial_velocity'])
    limits = {'effort_limit': config['plant.effort_limit'],
              'position_lower': config['plant.position_limit_lower'],
              'position_upper': config['plant.position_limit_upper']}
    if config['plant.engine'] == 'mujoco':
        from arm_ftc.core.mujoco_plant import MujocoPlant  # MuJoCo loads only when it runs
        return MujocoPlant(*arguments, **limits, physics=make_run_physics(config, config.model),
                           integrator=config['plant.mujoco.integrator'],
                           damping=config['plant.mujoco.damping'],
                           frictionloss=config['plant.mujoco.frictionloss'],
                           armature=config['plant.mujoco.armature'])
    return Plant(*arguments, **limits)


def make_reference(config):
    if config['reference.type'] == 'setpoint':
        return SetpointReference(config['reference.offset'])
    return SinusoidReference(config['reference.amplitude'], config['reference.frequency'],
                             config['reference.phase'], config['reference.offset'])


def make_command_filter(config):
    return CommandFilter(config['command_filter.r1'], config['command_filter.r2'],
                         config['control_period'], config['command_filter.substeps'],
                         config['command_filter.discretisation'],
                         x2c_dot_sample=config['command_filter.x2c_dot_sample'])


def make_controller(config):
    """Build the paper's controller, or with controller.effort_limit the SaturatingController."""
    gains = {
        'k1': config['controller.k1'], 'k2': config['controller.k2'],
        'phi1': config['controller.phi1'], 'phi2': config['controller.phi2'],
        'kappa1': config['controller.kappa1'],
        'gamma': (config['controller.gamma_numerator'], config['controller.gamma_denominator']),
        'adaptation_gain': config['controller.adaptation_gain'], 'rho': config['controller.rho'],
        'leakage': config['controller.leakage'],
        'initial_estimate': config['controller.initial_estimate'],
        'period': config['control_period'],
        'substeps': config['controller.substeps'],
    }
    if len(config['controller.effort_limit']):
        return SaturatingController(
            config.model, effort_limit=config['controller.effort_limit'], **gains)
    return BacksteppingController(config.model, **gains)


def make_closed_loop(config):
    return ClosedLoop(make_plant(config), make_reference(config), make_command_filter(config),
                      make_controller(config), config.period_ns,
                      state_bound=config['plant.state_bound'],
                      torque_bound=config['controller.torque_bound'])


def simulate(config, steps=None):
    """Run the ROS-free closed loop for `steps` (default: the configured duration)."""
    return make_closed_loop(config).run(config.steps if steps is None else steps)
