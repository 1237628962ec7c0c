# Parameter error of the controller's model, Example 2 (PUMA 560 shoulder and elbow), from -50 % to +50 %.
# The plant simulates the true arm; the controller's model enters only through its initial
# estimate, so model_error e sets controller.initial_estimate = (1 + e) * theta_true (every
# parameter off by the same relative error; the adaptive law then corrects it). The base file's
# theta^(0) is replaced. Run:  arm-ftc study config/studies/model_error_example2.yaml [--duration 10]
name: model_error_example2
description: >-
  Example 2, relative error e of the controller's initial parameter estimate,
  theta^(0) = (1 + e) theta_true, from -50 % to +50 %: proposed controller vs baseline case I.
base: ../example2_proposed.yaml
controllers:
  proposed: {}
  baseline_case1:
    controller.phi1: 0.0
    controller.phi2: 0.0
    controller.kappa1: 0.0
vary:
  model_error: {linspace: [-0.5, 0.5, 11]}
set:
  duration: 20.0
metrics: {band: 0.1, start: 5.0}
timeout: 1800
