# A Universal Robots UR5 (example-robot-data's URDF, its own joint limits: 150 N m on the
# shoulder and elbow, 28 N m on the wrist) guided by a person: the tool flange follows a 3-D
# circle in a tilted plane while a person pushes it with 15 N. Gains: one rule for every arm
# (docs/arms.md, "Gains"); "choice" marks what was chosen for this arm.
name: ur5
duration: 20.0                      # s; push 5-14 s, 6 s to recover
arm:
  model: "example-robot-data:ur_description/urdf/ur5_robot.urdf"
  ee_frame: tool0                   # the tool flange
  ee_point: [0.0, 0.0, 0.0]
  task_axes: [x, y, z]              # 3-D position: redundant by three
  task_origin: []                   # x measured from the initial flange position: x(0) = 0
  q0: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]   # UR "home": upper arm up, forearm level, tool down
  v0: [0.000426, -0.074944, -0.015224, 0.006357, -0.00252, 0.0]   # rad/s; choice: pinv(J(q0)) xdot_d(0), so the arm starts at the path's speed (analysis/arm_limits.py)
  torque_limit: []                  # the model's: 150, 150, 150, 28, 28, 28 N m
  velocity_limit: []                # the model's: 3.15 (joints 1-3), 3.2 (4-6) rad/s
mismatch:                           # none by default (analysis/mismatch_study.py varies it)
  mass_error_percent: 0.0
  length_error_percent: 0.0
  payload_kg: 0.0
  payload_point: [0.0, 0.0, 0.0]
  joint_friction: []
trajectory:                         # choice: eq 11's circle, r = 0.1 m, in a plane tilted 30 deg
  center: [0.0, -0.1, 0.0]          # from the vertical; centre - r e1 = x(0): the path starts at
  radius: 0.1                       # the flange, so the arm is not flung across its workspace at t = 0
  rate: 0.5
  phase: 0.0
  e1: [0.0, 1.0, 0.0]
  e2: [-0.5, 0.0, 0.8660254037844386]
human:                              # eq 36 along (2, 1, -2)/3: peak push 15 N forward and down (choice)
  amplitudes: [5.0, 2.5, -5.0]
  t_on: 5.0
  t_off: 14.0
  ramp: 1.0
admittance:                         # eq 10, the paper's values on each of the three axes
  mass: [20.0, 20.0, 20.0]
  damping: [20.0, 20.0, 20.0]
  stiffness: [100.0, 100.0, 100.0]
disturbance:                        # eq 35 with q1 -> shoulder lift (joint 2), q2 -> elbow (joint 3)
  enabled: true
  joints: [1, 2]
  scale: 1.0
gains:
  pid: {kp: 300.0, kd: 400.0, ki: 10.0}          # paper
  ctc: {kp: 400.0, kd: 40.0}                      # rule: kp = w^2, kd = 2 w, critically damped at w = 20 rad/s
  bsp:                                            # paper, plus the erratum-7 band (choice)
    lambda1: 3.0
    lambda2: 20.0
    lambda3: 50.0
    alpha: 0.7142857142857143                     # 5/7
    beta: 1.6666666666666667                      # 5/3
    singularity_band: 1.0e-5                      # m
  surface:
    c: 20.0                                       # choice: linear ISMC slope = k1
    k1: 20.0                                      # paper
    k2: 50.0                                      # paper
    alpha: 0.7142857142857143                     # paper (m = 5/7)
    beta: 1.6666666666666667                      # paper (n = 5/3)
    k5: 20.0                                      # choice: k5 = k1, as the parameter list suggests
    k6: 50.0                                      # choice: k6 = k2
    m: 0.7142857142857143                         # paper
    n: 1.6666666666666667                         # paper
    k5_exponent: inverse_m                        # erratum 6
    singular_floor: 1.0e-9                        # m; only for the singular eq-12 surface
  reaching:
    k3: 20.0                                      # paper
    k4: 50.0                                      # paper
    p: 0.7142857142857143                         # paper
    q: 1.6666666666666667                         # paper
    linear_k: 20.0                                # choice: traditional ISMC, = k3
  switching:
    kind: saturation                              # choice: sign at 1 kHz asks the Panda for up to 1.29 times a joint limit (docs/arms.md)
    rho: 5.0                                     # m/s^2; rule: 1.5 max|Psi| (2.9 measured, analysis/arm_limits.py --rho), rounded up to 5
    epsilon: 1.0                                  # m/s^2; as seven_link
    phi: 0.01                                     # m/s; boundary layer, as seven_link (not tuned; 0.001 tracks better at the same torque)
    st_k1: 15.0                                   # super-twisting option only, as seven_link
    st_k2: 60.0
  posture:                                        # choice: null-space posture (docs/arms.md)
    kp: 20.0                                      # N m/rad, on every joint
    kd: 0.0                                       # N m s/rad
    damping_ratio: 1.0                            # damping 2 sqrt(kp M_ii) per joint
    q_posture: []
control:
  mode: discrete                                  # choice: sampled at 1 kHz with zero-order hold
  rate_hz: 1000.0
  continuous_switching: saturation                # as paper.yaml
metrics:
  settling_band: 1.0e-3                           # m (issue: 1 mm band)
  rmse_after: 1.0                                 # s
  log_period: 1.0e-3                              # s
safety:                                           # as paper.yaml (docs/robustness.md); the real actuators clip at their limits
  preflight: true
  workspace_margin: 0.02                          # m
  singularity_margin: 0.03                        # m/rad
  check_period: 0.05                              # s
  monitor: true
  monitor_singularity_margin: 0.005               # m/rad
  monitor_period: 0.01                            # s
  torque_limit_action: saturate
simulator:
  integration_scheme: runge_kutta3
  max_step_size: 0.01
  accuracy: 1.0e-4
  use_error_control: true
  start_time: 0.0
  target_realtime_rate: 0.0
