# Monte Carlo of Example 1 (two-link arm): random backlash width and random error of the
# controller's model, the proposed controller against baseline case I. Each sample draws the
# backlash crossing Sr = -Sl uniformly from 0.1 to 2 N m (the paper's is 1) and one relative error
# per model parameter, theta^(0) = (1 + e) theta_true with e uniform in [-0.5, 0.5]; both
# controllers run on the same 128 draws (256 runs). The report adds per-controller statistics and
# the OTE's percentile bands over time. Made for the batch engine:
#   arm-ftc study config/studies/monte_carlo_example1.yaml --engine batch
name: monte_carlo_example1
description: >-
  Example 1, Monte Carlo over the backlash width (Sr = -Sl uniform in [0.1, 2] N m) and the
  controller's model error (per parameter, uniform in [-50 %, +50 %]): proposed controller vs
  baseline case I, 128 draws each.
base: ../example1_proposed.yaml
controllers:
  proposed: {}
  baseline_case1:
    controller.phi1: 0.0
    controller.phi2: 0.0
    controller.kappa1: 0.0
vary:
  plant.backlash.right: {uniform: [0.1, 2.0]}
  plant.backlash.left: {same_as: plant.backlash.right, scale: -1.0}
  model_error: {uniform: [-0.5, 0.5], size: 3}
random: {samples: 128, seed: 23}
set:
  duration: 20.0
metrics: {band: 0.1, start: 5.0}
timeout: 1800
