# panda.yaml for a Panda behind drake-franka-driver (`ftismc serve` / `ftismc sim-robot`): the
# same arm, path, push, admittance and gains, with the robot's link as the robot has it. Three
# fields differ (docs/robot.md, "The delay margin"): the admittance reads the robot's own
# external-torque estimate, each command acts one sample after its status (the driver's rule),
# and the backstepping band is 1 mm instead of 0.01 mm, which lets ftismc_bsp ride out late
# answers (three samples of delay instead of one).
name: panda_robot
duration: 20.0                      # s; push 5-14 s, 6 s to recover
arm:
  model: "example-robot-data:panda_description/urdf/panda.urdf"
  ee_frame: panda_hand_tcp          # the tool centre point between the fingers, where a person holds it
  ee_point: [0.0, 0.0, 0.0]
  task_axes: [x, y, z]              # 3-D position: redundant by four
  task_origin: []                   # x measured from the initial TCP position: x(0) = 0
  q0: [0.0, -0.7853981633974483, 0.0, -2.356194490192345, 0.0, 1.5707963267948966, 0.7853981633974483]   # Franka's "ready" pose
  v0: [0.0, -0.107055, 0.0, 0.033483, 0.0, -0.060877, 0.0]   # rad/s; choice: pinv(J(q0)) xdot_d(0), so the arm starts at the path's speed (analysis/arm_limits.py)
  torque_limit: []                  # the model's: 87, 87, 87, 87, 12, 12, 12 N m
  velocity_limit: []                # the model's: 2.175 (joints 1-4), 2.61 (5-7) rad/s
  torque_rate_limit: [1000.0]       # N m/s on every joint: libfranka's kMaxTorqueRate, applied per 1 ms sample (docs/arms.md)
  command_delay: 1                  # samples: the driver applies the answer to a status at the next tick (docs/robot.md)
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
sensing:
  force: robot_estimate             # the status's joint_torque_external (sim-robot: a momentum observer)
admittance:                         # eq 10, the paper's values on each of the three axes
  mass: [20.0, 20.0, 20.0]
  damping: [20.0, 20.0, 20.0]
  stiffness: [100.0, 100.0, 100.0]
disturbance:                        # eq 35 with q1 -> shoulder (joint 2), q2 -> elbow (joint 4)
  enabled: true
  joints: [1, 3]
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
    singularity_band: 1.0e-3                      # m; choice: panda.yaml's 1e-5 stops by reflex at two samples of delay (docs/robot.md)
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
