# Example 2: PUMA 560 shoulder and elbow, with gravity -- traditional command-filtered baseline, case III (k1 = k2 = 100, phi1 = phi2 = kappa1 = 0).
# Meng, Zhao and Yu, J. Franklin Inst. 2019, Section 4. Read by every node of the graph
# (ros2 run arm_ftc <node> --ros-args --params-file THIS) and by `arm-ftc sim --params-file THIS`.
/**:
  ros__parameters:
    model: puma560
    control_period: 0.001
    duration: 20.0
    # The paper gives no initial state, theta^(0) or backlash for this example. We start at the
    # reference (from Example 1's start the paper's gains drive alpha1 to ~180 rad/s and the loop
    # diverges after 0.1-0.25 s, baseline case I excepted), with theta^(0) = theta/2 and
    # Example 1's backlash.
    plant:
      substeps: 1                  # RK4 at 1 ms: local error ~1e-13, far below the rest
      initial_position: [0.0, 2.0]   # the paper gives none: start at the reference, q(0) = xd(0)
      initial_velocity: [0.0, 0.0]
      backlash:
        slope: [1.0, 1.0]            # D
        right: [1.0, 1.0]            # Sr, N m
        left: [-1.0, -1.0]           # Sl, N m
        initial_output: [0.0, 0.0]   # phi(0): not in the paper; the gear starts mid-play
    reference:
      type: sinusoid
      amplitude: [2.0, 2.0]
      frequency: [1.0, 1.0]
      phase: [0.0, 1.5707963267948966]   # xd = (2 sin t, 2 cos t)
      offset: [0.0, 0.0]
    command_filter:
      r1: [80.0, 80.0]
      r2: [80.0, 80.0]
      discretisation: explicit
      x2c_dot_sample: new_input      # x2c' = l1 with alpha1_k, as (15) reads; held_input: with alpha1_k-1
      substeps: 10
    controller:
      k1: 100.0
      k2: 100.0
      phi1: 0.0
      phi2: 0.0
      kappa1: 0.0
      gamma_numerator: 3             # gamma = 3/5
      gamma_denominator: 5
      adaptation_gain: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]   # Gamma, diagonal
      rho: 1.0
      leakage: gamma                 # (17) as -Gamma (Y^T v2 + 2 rho theta^), the form (32) needs; Gamma was lost from the text
      initial_estimate: [2.2173541227, 0.18088969925, 0.4693263652, 1.897795, 0.0522, 0.0126875, 0.447105]   # theta/2
      substeps: 10
