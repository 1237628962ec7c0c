"""
arm_ftc: adaptive finite-time command-filtered backstepping for robot arms with backlash.

`arm_ftc.core` holds the paper's equations, free of ROS; `arm_ftc.nodes` wraps them as rclpy nodes.
"""
__version__ = '0.1.0'
