# Co-contraction steps at a constant torque: stiffness 45 -> 75 -> 60 N m/rad.
# Run: pam-actuator experiment scenarios/stiffness_steps.yaml --plot out/stiffness_steps.png
name: stiffness_steps
description: torque 5 N m, stiffness 45 N m/rad stepping to 75 at 1.5 s and to 60 at 3 s
duration_s: 4.5
settle_s: 0.5
torque: 5.0
stiffness:
  - {type: constant, value: 45.0}
  - {type: step, time_s: 1.5, value: 30.0}
  - {type: step, time_s: 3.0, value: -15.0}
set:
  twin.link_locked: true
