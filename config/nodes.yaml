# pam_actuator node suite: the nodes' own parameters at their defaults, and the suite's
# control rate.  Use after the model/gains file, later files win:
#   --ros-args --params-file config/pam_actuator.yaml --params-file config/nodes.yaml
# Units and ranges: docs/parameters.md; `muscle` is given per process (-p muscle:=a).
/**:
  ros__parameters:
    controller:
      rate_hz: 500.0
    driver: 'twin'
    driver_config: ''
    lockstep: false
    lockstep_patience_s: 1.0
    auto_enable: false
    autostart: true
    safe_state: 'vent'
    safe_ramp_s: 0.2
    safe_cocontract_pa: 100000.0
    enable_ramp_s: 0.2
    command_timeout_s: 0.025
    monitor_torque_margin_nm: 15.0
    monitor_pressure_margin_pa: 50000.0
    monitor_periods: 5
    setpoint_watchdog_s: 0.0
    sample_timeout_periods: 10
    stamp_tolerance_s: 1.0
    setpoint_rate_max_hz: 2000.0
    setpoint_timeout_s: 0.0
    torque_slew_nm_per_s: 500.0
    stiffness_slew_nm_per_rad_s: 500.0
    diagnostics_rate_hz: 5.0
    executor: 'events'
    loop_pacing: 'timer'
    realtime_priority: 0
