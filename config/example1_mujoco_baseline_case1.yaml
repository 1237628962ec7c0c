# Example 1: the two-link arm (G = 0) -- traditional command-filtered baseline, case I (k1 = k2 = 10, phi1 = phi2 = kappa1 = 0), on the MuJoCo plant.
# Meng, Zhao and Yu, J. Franklin Inst. 2019, Section 4. Read by every node of the graph
# (ros2 run arm_ftc <node> --ros-args --params-file THIS) and by `arm-ftc sim --params-file THIS`.
/**:
  ros__parameters:
    model: urdf
    # The two-link arm from its URDF, through Pinocchio, instead of the closed form of
    # core/models/two_link.py. urdf.parameters: two_link expresses the URDF's base parameters
    # in the closed form's theta = (a1, a2, a3), so the paper's Gamma and theta^(0) mean the
    # same here, and the run is the closed-form one up to rounding. Both joints turn about z,
    # so the default gravity (-z) gives G = 0, the paper's horizontal plane.
    urdf:
      file: urdf/two_link.urdf     # relative to the package's share directory
      joints: [joint1, joint2]
      parameters: two_link
      armature: [0.0, 0.0]         # the paper's arm: no motor inertia (the default is 0.1)
      limits: false                # the paper's unlimited drives, not the URDF's limits
    control_period: 0.001
    duration: 20.0
    plant:
      # The arm is stepped by MuJoCo, built from the same URDF (docs/mujoco.md); the controller's
      # model stays Pinocchio's. RK4 at 1 ms as the model engine, no damping, friction loss or
      # armature beyond the URDF's (none): the same arm, integrated by another engine.
      engine: mujoco
      mujoco:
        integrator: RK4
        damping: []                # empty: the URDF's <dynamics> (none here), else N m s/rad per joint
        frictionloss: []           # empty: the URDF's (none), else N m per joint
        armature: []               # empty: urdf.armature (none), else kg m^2 per joint
      substeps: 1                  # MuJoCo's timestep: control_period / substeps = 1 ms
      initial_position: [1.350884841043611, -1.6336281798666925]   # (0.43 pi, -0.52 pi), the paper's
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
      r1: [30.0, 30.0]
      r2: [30.0, 30.0]
      discretisation: explicit
      x2c_dot_sample: new_input      # x2c' = l1 with alpha1_k, as (15) reads; held_input: with alpha1_k-1
      substeps: 10
    controller:
      k1: 10.0
      k2: 10.0
      phi1: 0.0
      phi2: 0.0
      kappa1: 0.0
      gamma_numerator: 3             # gamma = 3/5
      gamma_denominator: 5
      adaptation_gain: [0.1, 0.1, 0.1]   # Gamma, diagonal
      rho: 1.0
      leakage: gamma                 # (17) as -Gamma (Y^T v2 + 2 rho theta^), the form (32) needs; Gamma was lost from the text
      initial_estimate: [1.6, 1.2, 2.0]   # the paper's theta^(0); the true theta is (12.114, 4.08, 2.858)
      substeps: 10
