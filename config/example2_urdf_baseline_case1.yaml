# Example 2: PUMA 560 shoulder and elbow, with gravity -- traditional command-filtered baseline, case I (k1 = k2 = 50, phi1 = phi2 = kappa1 = 0), from its URDF.
# Meng, Zhao and Yu, J. Franklin Inst. 2019, Section 4. Read by every node of the graph
# (ros2 run arm_ftc <node> --ros-args --params-file THIS) and by `arm-ftc sim --params-file THIS`.
/**:
  ros__parameters:
    model: urdf
    # The PUMA 560 from its six-joint URDF, through Pinocchio, instead of the closed form of
    # core/models/puma560.py: joints 2 and 3 controlled, 1 and the wrist 4-6 locked at 0.
    # urdf.armature is the motors' reflected inertia G^2 Jm that the closed form puts on M's
    # diagonal (G2 = 107.815, G3 = -53.7063, Jm = 200e-6 kg m^2). urdf.parameters: puma560
    # expresses the base parameters in the closed form's theta (m11_const ... fore_mz), so
    # Gamma means the same here and the run is the closed-form one up to rounding.
    urdf:
      file: urdf/puma560.urdf      # relative to the package's share directory
      joints: [joint2, joint3]
      locked_positions: [0.0, 0.0, 0.0, 0.0]   # joint1, joint4, joint5, joint6
      gravity: [0.0, 0.0, -9.81]
      armature: [2.324814845, 0.576873331938]
      parameters: puma560
      limits: false                # the paper's unlimited drives, not the URDF's limits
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
      k1: 50.0
      k2: 50.0
      phi1: 0.0
      phi2: 0.0
      kappa1: 0.0
      gamma_numerator: 3             # gamma = 3/5
      gamma_denominator: 5
      adaptation_gain: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]   # Gamma, diagonal
      rho: 1.0
      leakage: gamma                 # (17) as -Gamma (Y^T v2 + 2 rho theta^), the form (32) needs; Gamma was lost from the text
      initial_estimate: 0.5        # theta/2, the factor of the true theta
      substeps: 10
