# Backlash width, Example 2 (PUMA 560 shoulder and elbow): the proposed finite-time controller against the
# traditional command-filtered baseline, case I (k1 = k2 = 50, phi1 = phi2 = kappa1 = 0).
# The backlash is symmetric, Sl = -Sr, on both joints; Sr runs from 0.01 to 4 N m (the schema
# wants Sr > 0 and Sl < 0, so the "no backlash" end is Sr = 0.01 N m, not 0). The paper's runs
# have Sr = 1. Run:  arm-ftc study config/studies/backlash_example2.yaml [--duration 10]
name: backlash_example2
description: >-
  Example 2, backlash Sr = -Sl from 0.01 to 4 N m on both joints: proposed controller vs
  baseline case I.
base: ../example2_proposed.yaml
controllers:
  proposed: {}
  baseline_case1:          # config/example2_baseline_case1.yaml: the same gains, finite-time terms off
    controller.phi1: 0.0
    controller.phi2: 0.0
    controller.kappa1: 0.0
vary:
  plant.backlash.right: {values: [0.01, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]}   # N m, every joint
  plant.backlash.left: {same_as: plant.backlash.right, scale: -1.0}                # Sl = -Sr
set:
  duration: 20.0           # the paper's; --duration overrides it for quicker runs
metrics: {band: 0.1, start: 5.0}
timeout: 1800              # wall seconds per run
