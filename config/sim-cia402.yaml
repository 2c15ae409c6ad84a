# The embedded simulator with CiA 402 drives: like sim.yaml, but both wheels are emulated
# CANopen CiA 402 drives (cyclic synchronous velocity, the generic EDS shipped with wmr-drive).
# `wmr-drive run --config config/sim-cia402.yaml` or `wmr-drive simulate --config ...`.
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
  heartbeat_timeout_s: 0.3      # the drives' heartbeat (heartbeat_ms below) must arrive within this
  cmd_vel_timeout_s: 0.5
  arm_timeout_s: 3.0            # bring-up (SDO, NMT) and the 402 steps take about 0.35 s here

# A virtual bus plus a `sim` section: `wmr-drive run` starts the simulated robot in-process.
bus:
  interface: virtual
  channel: wmr

drives:
  right: {type: cia402, node_id: 1, mode: csv, counts_per_rev: 4096, gear_ratio: 1.0, direction: 1, heartbeat_ms: 100}
  left:  {type: cia402, node_id: 2, mode: csv, counts_per_rev: 4096, gear_ratio: 1.0, direction: -1, heartbeat_ms: 100}

sim:
  right_wheel_radius_m: 0.11
  left_wheel_radius_m: 0.11
  motor_time_constant_s: 0.02
  encoder_counts_per_rev: 4096  # the plant's encoder; the drives report counts of counts_per_rev
  start_pose: [0.0, 0.0, 0.0]
  hub: {host: 127.0.0.1, port: 29536, channel: can0}

telemetry:
  enabled: true
  rate_hz: 50
  zenoh:
    mode: peer
    listen/endpoints: ["tcp/127.0.0.1:7447"]
    scouting/multicast/enabled: false
