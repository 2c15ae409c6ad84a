# The embedded default: the daemon drives a simulated robot in the same process.
# `make run` uses this file. The robot, gains and limits are the paper's (Table I);
# the simulated wheels have a 20 ms motor lag and 4096-count encoders.
robot:
  id: sim1
  wheel_radius_m: 0.11          # nominal wheel radius R [m]
  track_half_width_m: 0.32      # l_a: half the distance between the wheel contact points [m]
  right_radius_multiplier: 1.0  # C1: effective right radius = C1 * R
  left_radius_multiplier: 1.0   # C2: effective left radius = C2 * R

control:
  rate_hz: 100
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
  feedback_timeout_s: 0.05
  heartbeat_timeout_s: 0.3
  cmd_vel_timeout_s: 0.5
  arm_timeout_s: 3.0

# A virtual bus plus a `sim` section: `wmr-drive run` starts the simulated robot in-process.
bus:
  interface: virtual
  channel: wmr

drives:
  right: {type: odrive, node_id: 0, gear_ratio: 1.0, direction: 1}
  left:  {type: odrive, node_id: 1, gear_ratio: 1.0, direction: -1}

sim:
  right_wheel_radius_m: 0.11
  left_wheel_radius_m: 0.11
  motor_time_constant_s: 0.02
  encoder_counts_per_rev: 4096
  start_pose: [0.0, 0.0, 0.0]
  watchdog_timeout_s: 0.5
  hub: {host: 127.0.0.1, port: 29536, channel: can0}

telemetry:
  enabled: true
  rate_hz: 50
  zenoh:
    mode: peer
    listen/endpoints: ["tcp/127.0.0.1:7447"]
    scouting/multicast/enabled: false

# External pose fixes and online calibration of C_r, C_l, l_a (docs/localization.md,
# "In short"). Off: the daemon tracks its odometry, as without this section.
# localization:
#   enabled: true
#   latency_s: 0.1            # fixes without t_capture_s: stamped at arrival minus this
#   fix_std_xy_m: 0.01        # fixes without std_xy_m
#   lever_arm_m: [0.0, 0.0]   # the fix point in the robot frame (forward, left)
#   state_file: null          # default: ~/.local/state/wmr-drive/<robot.id>/calibration.json
