# The study of Section 4 of Sun, Van et al. (2022). Values the paper gives are marked
# "paper"; every other value is a documented choice (docs/assumptions.md says why).
name: paper
duration: 30.0                      # s; choice: the push ends at 21 s, 9 s to recover
arm:
  model: two_link.sdf               # paper eq 31-34: point masses 1.5 / 1.0 kg, l = 0.3 m
  ee_frame: ee
  ee_point: [0.0, 0.0, 0.0]
  task_axes: [x, z]                 # vertical plane (erratum 2: eq 34 has gravity)
  task_origin: []                   # x measured from the initial end effector: x(0) = 0 (paper)
  q0: [0.5236, 2.0944]              # rad (paper)
  v0: [0.0, 0.0]                    # rad/s (paper)
  torque_limit: []                  # N m; the paper sets none
mismatch:                           # the paper's controller knows the arm exactly
  mass_error_percent: 0.0
  length_error_percent: 0.0
  payload_kg: 0.0
  payload_point: [0.0, 0.0, 0.0]
  joint_friction: []
trajectory:                         # eq 11: x_d = 0.14 [cos 0.5t, sin 0.5t] m
  center: [0.0, 0.0]
  radius: 0.14
  rate: 0.5
  phase: 0.0
  e1: [1.0, 0.0]
  e2: [0.0, 1.0]
human:                              # eq 36; the amplitudes are not in the paper (choice: 5 N, a 10 N peak)
  amplitudes: [5.0, 5.0]
  t_on: 10.0
  t_off: 21.0
  ramp: 1.0
admittance:                         # eq 10 (paper): k_m = 20, k_b = 20, k_k = 100 per axis
  mass: [20.0, 20.0]
  damping: [20.0, 20.0]
  stiffness: [100.0, 100.0]
disturbance:                        # eq 35 on joints 1 and 2 (paper)
  enabled: true
  joints: [0, 1]
  scale: 1.0
gains:
  pid: {kp: 300.0, kd: 400.0, ki: 10.0}          # paper
  ctc: {kp: 400.0, kd: 40.0}                      # choice: critically damped at 20 rad/s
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
    kind: sign                                    # paper (eq 17)
    rho: 40.0                                     # m/s^2; choice: above max |Psi| = 34.6 measured
    epsilon: 1.0                                  # m/s^2; choice
    phi: 0.01                                     # saturation option only
    st_k1: 15.0                                   # super-twisting option only
    st_k2: 60.0
  posture:                                        # redundant arms only; unused on two links
    kp: 20.0
    kd: 5.0
    q_posture: []
control:
  mode: discrete                                  # choice: sampled at 1 kHz with zero-order hold
  rate_hz: 1000.0
  continuous_switching: saturation                # choice: sign is intractable for error control
metrics:
  settling_band: 1.0e-3                           # m (issue: 1 mm band)
  rmse_after: 1.0                                 # s
  log_period: 1.0e-3                              # s
safety:                                           # choices; docs/robustness.md
  preflight: true                                 # check the reference path before simulating
  workspace_margin: 0.02                          # m inside the reach (0.6 m here)
  singularity_margin: 0.03                        # m/rad, least sigma_min(J) along the path (0.092 here)
  check_period: 0.05                              # s between checked path points
  monitor: true                                   # stop on NaN/Inf, near-singular J, torque limit
  monitor_singularity_margin: 0.005               # m/rad
  monitor_period: 0.01                            # s between the monitor's checks (state, torque, Jacobian)
  torque_limit_action: saturate                   # with arm.torque_limit: saturate or fail
simulator:
  integration_scheme: runge_kutta3
  max_step_size: 0.01
  accuracy: 1.0e-4                                # the work-precision diagram's choice (docs/performance.md)
  use_error_control: true
  start_time: 0.0
  target_realtime_rate: 0.0
