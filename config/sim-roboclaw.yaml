# The embedded RoboClaw simulator: `wmr-drive run --config config/sim-roboclaw.yaml` serves an
# emulated RoboClaw (packet serial, CRC16) on a pseudo-terminal in the same process and drives it
# like a real serial port at 115200 baud; `wmr-drive simulate` uses the same controller in
# lock-step. The robot, gains and limits are the paper's (Table I), as in config/sim.yaml.
robot:
  id: sim1
  wheel_radius_m: 0.11          # nominal wheel radius R [m]
  track_half_width_m: 0.32      # l_a: half the distance between the wheel contact points [m]
  right_radius_multiplier: 1.0  # C1: effective right radius = C1 * R
  left_radius_multiplier: 1.0   # C2: effective left radius = C2 * R

control:
  rate_hz: 100                  # one serial exchange per cycle: 43 bytes = 3.7 ms at 115200 baud
  controller: proposed          # proposed | kanayama | conventional | position_orientation
  # feedforward unset: the controller's default (on for proposed)
  gains: {}                     # paper symbols; empty: each controller's defaults

limits:
  wheel_speed_rad_s: 20.0
  wheel_accel_rad_s2: 100.0
  linear_speed_m_s: 1.5
  angular_speed_rad_s: 6.0
  linear_accel_m_s2: 0.5        # trajectories' speed profiles and cmd/stop [m/s^2]

safety:
  feedback_timeout_s: 0.1       # ten cycles without a good encoder + speed reading: FAULT. Serial is
                                # request/response and stamped at reception: a host stall shows as old
                                # feedback (measured: 40-140 ms stalls on a loaded 2-core host), so 0.1 s
                                # rather than the CAN default 0.05 s
  heartbeat_timeout_s: 0.3      # no valid reply from the controller for this long: FAULT
  cmd_vel_timeout_s: 0.5
  arm_timeout_s: 3.0

# One RoboClaw (address 0x80) drives both wheels: M1 right, M2 left (mirrored).
# `port` is replaced by the simulator's pty while it runs embedded.
drives:
  right: {type: roboclaw, port: /dev/ttyACM0, baudrate: 115200, address: 0x80, channel: M1,
          counts_per_rev: 4096, gear_ratio: 1.0, direction: 1, serial_timeout_s: 0.5}
  left:  {type: roboclaw, port: /dev/ttyACM0, baudrate: 115200, address: 0x80, channel: M2,
          counts_per_rev: 4096, gear_ratio: 1.0, direction: -1, serial_timeout_s: 0.5}

sim:
  right_wheel_radius_m: 0.11
  left_wheel_radius_m: 0.11
  motor_time_constant_s: 0.02
  encoder_counts_per_rev: 0     # 0: the emulated encoders count drives.*.counts_per_rev (4096)
  start_pose: [0.0, 0.0, 0.0]
  pty_link: null                # null: a private link; a path: the pty is linked there (e.g. /tmp/wmr-roboclaw)

telemetry:
  enabled: true
  rate_hz: 50
  zenoh:
    mode: peer
    listen/endpoints: ["tcp/127.0.0.1:7447"]
    scouting/multicast/enabled: false
