# The PUMA 560, all six joints, from its URDF, with gravity and backlash on every joint --
# traditional command-filtered baseline, case I (k1 = k2 = 50, phi1 = phi2 = kappa1 = 0).
# Beyond the paper, which controls joints 2 and 3 (Example 2): the same controller on the whole
# arm, each joint tracking a sinusoid. Read by every node of the graph and by `arm-ftc sim`.
#
# Choices, as the paper gives none for six joints:
# * Reference: xd_j = A_j sin(t + phase_j) + offset_j, at Example 2's 1 rad/s, with amplitudes of
#   0.5-1 rad and phases that alternate sin and cos, so that no two neighbouring joints reverse
#   together. The arm starts on the reference, q(0) = xd(0), as Example 2 does.
# * Backlash: Example 1's (D = 1, Sr = -Sl = 1 N m) on the arm's joints 1-3; the wrist's gear
#   torques are about ten times smaller (its motors' reflected inertia is 0.17-0.19 kg m^2
#   against 0.58-2.3), so its play is scaled to Sr = -Sl = 0.1 N m.
# * Gains: Example 2's where they carry over: r1 = r2 = 80, k1 = k2 = 50 for the proposed
#   controller, and the baselines with the finite-time terms off and k1 = k2 = 50, 80, 100
#   (cases I-III). The finite-time gains are lower than Example 2's 50: phi1 = phi2 = kappa1 =
#   20. On this arm, 50 diverges after 8 s (joint 5's velocity runs away) and 30 leaves bursts
#   of up to 0.012 rad; at 20 the steady RMS OTE is 0.00042-0.00045 rad over q(0) moved by up
#   to 1e-6 rad, and stays so over 40 s (ROS-free closed loop). Remark 3 holds: phi1 = 20 >
#   kappa1 / (1 + gamma) = 12.5. One gain for every joint: the wrist's velocity loop, k2 / M of
#   about 260-530 1/s, stays well inside what a 1 ms step resolves.
# * theta: the URDF's 40 base parameters (urdf.parameters: base, QR with pivoting over random
#   states); theta^(0) = theta / 2 and Gamma = 0.1 I, rho = 1, as in Example 2.
/**:
  ros__parameters:
    model: urdf
    urdf:
      file: urdf/puma560.urdf      # relative to the package's share directory
      joints: []                   # every movable joint: joint1 .. joint6
      gravity: [0.0, 0.0, -9.81]
      # G^2 Jm (Corke's G = -62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686 and
      # Jm = 200e-6 (joints 1-3), 33e-6 kg m^2 (4-6)): the closed form's motor inertia
      armature: [0.784029968642, 2.324814845, 0.576873331938, 0.19079062612368, 0.170706291657, 0.194064505668]
      parameters: base
      limits: false                # the paper's unlimited drives, not the URDF's limits
    control_period: 0.001
    duration: 20.0
    plant:
      substeps: 1                  # RK4 at 1 ms
      initial_position: [0.0, 0.3, 0.8, 1.0, 0.5, 1.0]   # xd(0): the arm starts on the reference
      initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      backlash:
        slope: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]           # D
        right: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]           # Sr, N m
        left: [-1.0, -1.0, -1.0, -0.1, -0.1, -0.1]      # Sl, N m
        initial_output: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # phi(0): the gears start mid-play
    reference:
      type: sinusoid
      amplitude: [1.0, 0.5, 0.8, 1.0, 0.5, 1.0]
      frequency: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      phase: [0.0, 1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 1.5707963267948966]
      offset: [0.0, -0.2, 0.8, 0.0, 0.5, 0.0]
    command_filter:
      r1: [80.0, 80.0, 80.0, 80.0, 80.0, 80.0]
      r2: [80.0, 80.0, 80.0, 80.0, 80.0, 80.0]
      discretisation: explicit
      x2c_dot_sample: new_input
      substeps: 10
    controller:
      k1: 50.0
      k2: 50.0
      phi1: 0.0
      phi2: 0.0
      kappa1: 0.0
      gamma_numerator: 3             # gamma = 3/5
      gamma_denominator: 5
      adaptation_gain: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]   # Gamma = 0.1 I, diagonal, one per base parameter
      rho: 1.0
      leakage: gamma
      initial_estimate: 0.5        # theta/2
      substeps: 10
