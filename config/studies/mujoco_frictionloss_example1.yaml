# Dry joint friction the controller does not model, Example 1 on the MuJoCo plant:
# the proposed finite-time controller against the baselines, case I (k1 = k2 = 10) and case III
# (k1 = k2 = 20, the best of the three), finite-time terms off. The controller's model stays
# Pinocchio's two-link arm without frictionloss; MuJoCo adds plant.mujoco.frictionloss on both joints.
# 1 N m is the backlash's own width (Sr = 1 N m), 20 about the tracking torque of joint 1.
# MuJoCo's friction loss is a soft constraint (its solref/solimp defaults).
# Level 0 is Example 1 itself (the MuJoCo plant is then the model plant's arm, docs/mujoco.md).
# Run:  arm-ftc study config/studies/mujoco_frictionloss_example1.yaml [--duration 10]
name: mujoco_frictionloss_example1
description: >-
  Example 1 on the MuJoCo plant, dry joint friction (mujoco friction loss) of 0.0, 1.0, 5.0, 20.0 N m on both joints,
  unknown to the controller: proposed controller vs baseline cases I and III.
base: ../example1_mujoco_proposed.yaml
controllers:
  proposed: {}
  baseline_case1:          # config/example1_baseline_case1.yaml: the same gains, finite-time terms off
    from: ../example1_mujoco_baseline_case1.yaml
  baseline_case3:          # k1 = k2 = 20, finite-time terms off
    from: ../example1_mujoco_baseline_case3.yaml
vary:
  plant.mujoco.frictionloss: {values: [0.0, 1.0, 5.0, 20.0]}   # N m, every joint
set:
  duration: 20.0           # the paper's; --duration overrides it for quicker runs
metrics: {band: 0.1, start: 5.0}
timeout: 1800              # wall seconds per run
