# maglev parameters, keyed by node name (any namespace: `/**/<node>`).
# The defaults in code equal these values (tests/unit/test_config.py checks).
# SI units: m, rad, s, A, Hz. Strings are quoted (YAML reads a bare y as a boolean).

/**/plant:
  ros__parameters:
    mode: 'realtime'
    rate_hz: 1000.0
    model: 'nonlinear'
    field_model: 'coaxial'
    drive: 'voltage'
    noise.enabled: true
    noise.seed: 0
    current_reject_a: 10.0
    lockstep_stall_s: 0.5
    answer_timeout_s: 0.02
    amplifier_off_s: 0.1
    lockstep_wait_subscribers: 0
    lockstep_horizon: false
    fault.hall.z1: 'none'  # injected fault: none, stuck, dead, noisy, jump
    fault.hall.z2: 'none'
    fault.hall.z3: 'none'
    fault.hall.x1: 'none'
    fault.hall.y1: 'none'
    fault.hall.y2: 'none'
    fault.clock: 'none'  # lockstep: none, lost (samples without their /clock)
    disturbance.force: [0.0, 0.0, 0.0]  # N, base frame; a payload of m kg: [0.0, 0.0, -9.80665 m]
    disturbance.torque: [0.0, 0.0, 0.0]  # N m, base frame
    display.enabled: true  # markers and display/* topics at display.rate_hz
    display.magnification: 100.0  # the body's motion drawn x100
    display.rate_hz: 30.0  # Hz, on the loop's time
    realtime_priority: 50  # SCHED_FIFO priority of the node's process; 0: normal scheduler

/**/controller:
  ros__parameters:
    control_law: 'ipd'  # ipd (the paper's loops) or lqg (the model-based law)
    rate_hz: 1000.0
    trim_current_a: 0.768
    current_limit_a: 2.0
    stale_timeout_s: 0.05
    levitate_duration_s: 0.5
    land_duration_s: 0.5
    sensor_check.sigma_v: 0.00333  # 0 for a plant without noise (no stuck/noisy check)
    sensor_check.stuck_samples: 10
    sensor_check.jump_v: 0.25
    fault_landing.vertical_s: 0.5
    fault_landing.lateral_s: 0.15
    rate_check_cycles: 100
    levitate_after_cycles: 0
    setpoint.x: 0.0
    setpoint.y: 0.0
    setpoint.z: 0.0
    setpoint.roll: 0.0
    setpoint.pitch: 0.0
    setpoint.yaw: 0.0
    gains.x.kp: 22770.0
    gains.x.ki: 567800.0
    gains.x.kd: 285.1
    gains.x.tau: 0.001563
    gains.y.kp: 22770.0
    gains.y.ki: 567800.0
    gains.y.kd: 285.1
    gains.y.tau: 0.001563
    gains.z.kp: 3519.0
    gains.z.ki: 100100.0
    gains.z.kd: 49.87
    gains.z.tau: 0.001566
    gains.roll.kp: 271.3
    gains.roll.ki: 7300.0
    gains.roll.kd: 3.656
    gains.roll.tau: 0.001564
    gains.pitch.kp: 271.3
    gains.pitch.ki: 7300.0
    gains.pitch.kd: 3.656
    gains.pitch.tau: 0.001564
    gains.yaw.kp: 1212.0
    gains.yaw.ki: 30510.0
    gains.yaw.kd: 15.32
    gains.yaw.tau: 0.001563
    lqg.x.hold_noise: 6.0e-06
    lqg.x.hold_drift: 0.00039
    lqg.x.move_noise: 0.0011
    lqg.x.move_drift: 0.017
    lqg.x.load_noise: 0.00022
    lqg.x.load_drift: 0.034
    lqg.y.hold_noise: 4.1e-06
    lqg.y.hold_drift: 0.00028
    lqg.y.move_noise: 0.0008
    lqg.y.move_drift: 0.012
    lqg.y.load_noise: 0.00016
    lqg.y.load_drift: 0.024
    lqg.z.hold_noise: 1.9e-07
    lqg.z.hold_drift: 5.4e-05
    lqg.z.move_noise: 0.000125
    lqg.z.move_drift: 0.0018
    lqg.z.load_noise: 2.5e-05
    lqg.z.load_drift: 0.0036
    lqg.roll.hold_noise: 1.6e-06
    lqg.roll.hold_drift: 5.2e-05
    lqg.roll.move_noise: 0.000305
    lqg.roll.move_drift: 0.0044
    lqg.roll.load_noise: 6.1e-05
    lqg.roll.load_drift: 0.0088
    lqg.pitch.hold_noise: 3.0e-06
    lqg.pitch.hold_drift: 0.0001
    lqg.pitch.move_noise: 0.00021
    lqg.pitch.move_drift: 0.00305
    lqg.pitch.load_noise: 4.2e-05
    lqg.pitch.load_drift: 0.0061
    lqg.yaw.hold_noise: 3.1e-06
    lqg.yaw.hold_drift: 0.00018
    lqg.yaw.move_noise: 0.0012
    lqg.yaw.move_drift: 0.018
    lqg.yaw.load_noise: 0.00024
    lqg.yaw.load_drift: 0.036
    lqg.feedback_rad_s: 2000.0
    lqg.dwell_s: 0.05
    lqg.innovation_bound: 9.0
    lqg.innovation_window_s: 0.005
    lqg.innovation_warn_s: 0.25
    lqg.min_move_s: 0.02
    lqg.current_fraction: 0.5
    model.K_iat: 0.7022
    model.K_at: 55.26
    model.K_iac: 0.12895
    model.K_bl: 0.09363
    model.K_bc: 0.02744
    model.amplifier_bandwidth_hz: 2000.0
    display.enabled: true  # markers and display/* topics at display.rate_hz
    display.magnification: 100.0  # the body's motion drawn x100
    display.rate_hz: 30.0  # Hz, on the loop's time
    realtime_priority: 51  # SCHED_FIFO priority of the node's process; 0: normal scheduler

/**/driver:
  ros__parameters:
    backend: 'simulated'
    current_limit_a: 2.0
    bandwidth_hz: 2000.0
    slew_rate_a_per_s: 2000.0
    supply_voltage_v: 24.0
    command_timeout_s: 0.02
    ramp_down_s: 0.1
    rate_hz: 1000.0
    command_reject_a: 10.0
    fault.coil.A: 'none'  # injected fault: none, open, stuck
    fault.coil.A_prime: 'none'
    fault.coil.B: 'none'
    fault.coil.B_prime: 'none'
    fault.coil.C: 'none'
    fault.coil.C_prime: 'none'
    fault.coil.D: 'none'
    fault.coil.D_prime: 'none'
    fault.coil.E: 'none'
    fault.coil.F: 'none'
    fault.coil.G: 'none'
    fault.coil.H: 'none'
    fault.coil.I: 'none'
    fault.coil.J: 'none'
    realtime_priority: 52  # SCHED_FIFO priority of the node's process; 0: normal scheduler
