# Three joints of an exoskeleton leg on the twin, each a whole suite in its own namespace,
# composed (one process per joint), at the package's 500 Hz; docs/robot.md.
#   pam-actuator bringup --robot robots/exo3.yaml --scenario fig7 --json out/exo3.json
robot:
  name: exo                  # the robot interface: /exo/joint_commands, /exo/joint_states, ...
  estop_all_on_fault: true   # a fault of one joint e-stops the others
  state_rate_hz: 100         # /exo/joint_states, Hz
joints:                      # the order of /exo/joint_commands and /exo/joint_states
  - name: hip
    composed: true
    set: {twin.seed: 1}
  - name: knee
    composed: true
    set: {twin.seed: 2}
  - name: ankle
    composed: true
    set: {twin.seed: 3}
