# A sum of two torque sines (1 Hz and 2.5 Hz) about an offset, constant stiffness.
# Run: pam-actuator experiment scenarios/torque_two_sines.yaml --controller pid_ff
name: torque_two_sines
description: torque 2 + 8 sin(1 Hz) + 4 sin(2.5 Hz) N m at 60 N m/rad
duration_s: 4.0
settle_s: 1.0
torque:
  - {type: sine, amplitude: 8.0, frequency_hz: 1.0, offset: 2.0}
  - {type: sine, amplitude: 4.0, frequency_hz: 2.5, phase_rad: 0.5}
stiffness: 60.0
set:
  twin.link_locked: true
  twin.seed: 3
