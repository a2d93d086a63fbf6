# A torque step on the locked link while the stiffness reference sweeps 0.2 -> 2 Hz.
# Run: pam-actuator experiment scenarios/torque_step_stiffness_chirp.yaml
name: torque_step_stiffness_chirp
description: torque step 0 -> 10 N m at 1 s, stiffness 60 +- 15 N m/rad chirp 0.2-2 Hz
duration_s: 4.0
settle_s: 0.5
torque:                                   # N m
  - {type: step, time_s: 1.0, value: 10.0}
stiffness:                                # N m/rad
  - {type: constant, value: 60.0}
  - {type: chirp, amplitude: 15.0, f0_hz: 0.2, f1_hz: 2.0, t0_s: 0.5, t1_s: 4.0}
set:
  twin.link_locked: true
