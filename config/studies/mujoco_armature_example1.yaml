# Reflected motor inertia the controller does not model, Example 1 on the MuJoCo plant:
# the proposed finite-time controller against the baselines, case I (k1 = k2 = 10) and case III
# (k1 = k2 = 20, the best of the three), finite-time terms off. The controller's model stays
# Pinocchio's two-link arm without armature; MuJoCo adds plant.mujoco.armature on both joints.
# Joint 2's own inertia is a3 = 2.858 kg m^2 and joint 1's 12.1-24.7: the largest level nearly
# quadruples joint 2's, a mass matrix the controller's adaptive law (17) must grow into.
# Level 0 is Example 1 itself (the MuJoCo plant is then the model plant's arm, docs/mujoco.md).
# Run:  arm-ftc study config/studies/mujoco_armature_example1.yaml [--duration 10]
name: mujoco_armature_example1
description: >-
  Example 1 on the MuJoCo plant, reflected motor inertia (armature) of 0.0, 0.5, 2.0, 8.0 kg m^2 on both joints,
  unknown to the controller: proposed controller vs baseline cases I and III.
base: ../example1_mujoco_proposed.yaml
controllers:
  proposed: {}
  baseline_case1:          # config/example1_baseline_case1.yaml: the same gains, finite-time terms off
    from: ../example1_mujoco_baseline_case1.yaml
  baseline_case3:          # k1 = k2 = 20, finite-time terms off
    from: ../example1_mujoco_baseline_case3.yaml
vary:
  plant.mujoco.armature: {values: [0.0, 0.5, 2.0, 8.0]}   # kg m^2, every joint
set:
  duration: 20.0           # the paper's; --duration overrides it for quicker runs
metrics: {band: 0.1, start: 5.0}
timeout: 1800              # wall seconds per run
