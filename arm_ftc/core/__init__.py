"""
The numerical core: one small numpy block per block of the paper, with no ROS imports.

Each block holds its state explicitly and advances it with a step function, so the ROS nodes and
the ROS-free closed loop (`closed_loop.py`) drive exactly the same code.
"""
