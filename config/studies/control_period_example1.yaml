# Control period, Example 1 (two-link arm), from 0.25 to 4 ms. The paper gives no period; our
# configurations of its runs use 1 ms. Every node steps at this period; the plant's RK4, the
# filter's and the compensation's substeps stay at their per-period counts. At 0.25 ms a 20 s run
# is 80000 steps (about 1.5 min of wall time).
# Run:  arm-ftc study config/studies/control_period_example1.yaml [--duration 10]
name: control_period_example1
description: >-
  Example 1, control period h from 0.25 to 4 ms: proposed controller vs baseline case I.
base: ../example1_proposed.yaml
controllers:
  proposed: {}
  baseline_case1:
    controller.phi1: 0.0
    controller.phi2: 0.0
    controller.kappa1: 0.0
vary:
  control_period: {values: [0.00025, 0.0005, 0.001, 0.002, 0.004], log: true}   # s
set:
  duration: 20.0
metrics: {band: 0.1, start: 5.0}
timeout: 3600
