# The Panda (panda.yaml: its model, limits, gains) with a rigid table under the hand's tool
# centre point (docs/contact.md): the TCP holds still 20 mm above the table top while a person
# pushes it straight down with up to 10 N; the admittance moves the reference into the table.
# Only the duration, the start speed, the trajectory, the push and environment differ.
name: panda_table
duration: 5.0                       # s; push 0.5-4 s, 1 s after the release
arm:
  model: "example-robot-data:panda_description/urdf/panda.urdf"
  ee_frame: panda_hand_tcp          # the tool centre point between the fingers, where a person holds it
  ee_point: [0.0, 0.0, 0.0]
  task_axes: [x, y, z]              # 3-D position: redundant by four
  task_origin: []                   # x measured from the initial TCP position: x(0) = 0
  q0: [0.0, -0.7853981633974483, 0.0, -2.356194490192345, 0.0, 1.5707963267948966, 0.7853981633974483]   # Franka's "ready" pose
  v0: []                            # at rest: the reference is a fixed point
  torque_limit: []                  # the model's: 87, 87, 87, 87, 12, 12, 12 N m
  velocity_limit: []                # the model's: 2.175 (joints 1-4), 2.61 (5-7) rad/s
mismatch:                           # none by default (analysis/mismatch_study.py varies it)
  mass_error_percent: 0.0
  length_error_percent: 0.0
  payload_kg: 0.0
  payload_point: [0.0, 0.0, 0.0]
  joint_friction: []
trajectory:                         # a fixed point: x_d = x(0)
  center: [0.0, 0.0, 0.0]
  radius: 0.0
  rate: 0.5
  phase: 0.0
  e1: [0.0, 1.0, 0.0]
  e2: [-0.5, 0.0, 0.8660254037844386]
human:                              # eq 36's shape, straight down: 10 N peak
  amplitudes: [0.0, 0.0, -5.0]
  t_on: 0.5
  t_off: 4.0
  ramp: 0.5
admittance:                         # eq 10, the paper's values on each of the three axes
  mass: [20.0, 20.0, 20.0]
  damping: [20.0, 20.0, 20.0]
  stiffness: [100.0, 100.0, 100.0]
disturbance:                        # eq 35 with q1 -> shoulder (joint 2), q2 -> elbow (joint 4)
  enabled: true
  joints: [1, 3]
  scale: 1.0
environment:
  table:
    enabled: true
    height: 0.4569                  # m: the tool sphere's bottom starts 20 mm above it (TCP at z = 0.4869 m)
    stiffness: 1.0e4                # N/m (issue 24: 1e4 - 1e5)
    dissipation: 1.0                # s/m, Hunt-Crossley
    friction: 0.5
    stiction_tolerance: 0.01        # m/s
    tool_radius: 0.01               # m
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
    rho: 15.0                                     # m/s^2; rule: 1.5 max|Psi| (8.9 measured, analysis/arm_limits.py --rho), rounded up to 5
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
