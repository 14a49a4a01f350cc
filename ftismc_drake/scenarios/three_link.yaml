# Beyond the paper: the paper's study (Section 4) on a 3-link planar arm (models/three_link.sdf)
# in the same vertical plane, so the task [x, z] leaves one redundant degree of freedom for the
# null-space posture term. Path, push, admittance and disturbance are the paper's; what had to
# be chosen for this arm is marked "choice" and explained in docs/arms.md.
name: three_link
duration: 30.0                      # s
arm:
  model: three_link.sdf
  ee_frame: ee
  ee_point: [0.0, 0.0, 0.0]
  task_axes: [x, z]
  task_origin: []                   # x(0) = 0, as the paper
  q0: [0.5236, 1.5708, 1.0472]      # rad; choice: 30, 120, 180 deg absolute, end effector 0.37 m out
  v0: [0.0, 0.0, 0.0]
  torque_limit: []
mismatch:
  mass_error_percent: 0.0
  length_error_percent: 0.0
  payload_kg: 0.0
  payload_point: [0.0, 0.0, 0.0]
  joint_friction: []
trajectory:                         # eq 11 (paper): x_d = 0.14 [cos 0.5t, sin 0.5t] m
  center: [0.0, 0.0]
  radius: 0.14
  rate: 0.5
  phase: 0.0
  e1: [1.0, 0.0]
  e2: [0.0, 1.0]
human:                              # eq 36, 5 N per axis as the paper's scenario
  amplitudes: [5.0, 5.0]
  t_on: 10.0
  t_off: 21.0
  ramp: 1.0
admittance:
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
safety:                                           # as paper.yaml (docs/robustness.md)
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
