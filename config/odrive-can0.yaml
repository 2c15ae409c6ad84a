# A real robot: two ODrive axes (firmware 0.5.x, CANSimple) on SocketCAN interface can0.
# Copy to /etc/wmr-drive/robot1.yaml and adjust; check it with `wmr-drive check-config FILE`.
# Every key is optional unless noted; omitted keys take their defaults (docs: the config reference).

robot:
  id: robot1                    # names the Zenoh key prefix wmr/robot1 (letters, digits, - and _)
  wheel_radius_m: 0.11          # nominal wheel radius R [m], measured at the tyre's contact
  track_half_width_m: 0.32      # l_a: half the distance between the two wheel contact points [m]
  right_radius_multiplier: 1.0  # C1: calibrates a worn right wheel (effective radius C1 * R)
  left_radius_multiplier: 1.0   # C2: the same for the left wheel

control:
  rate_hz: 100                  # control loop rate [Hz]; the drives must send feedback at least this often
  controller: proposed          # proposed (eqs. 15-23, with cross-track term) | kanayama (baseline) |
                                # conventional (eq. 9) | position_orientation (eqs. 10-13)
  # feedforward: unset = the controller's default (on for proposed, off for conventional and
  # position_orientation; kanayama has it built in). false + compensator literal + gains {Kn: 0}
  # is the paper's proposed law exactly.
  compensator: reference        # proposed controller only: reference (recommended) | literal (paper)
  gains: {}                     # e.g. {Kp: 4, Ko: 3, Kn: 0.4}; empty: the controller's defaults
  realtime: false               # true: SCHED_FIFO for the control thread and locked memory
  realtime_priority: 50         # SCHED_FIFO priority 1..99 when realtime is true

limits:
  wheel_speed_rad_s: 20.0       # per-wheel speed limit [rad/s] (curvature kept when a wheel saturates)
  wheel_accel_rad_s2: 100.0     # per-wheel acceleration limit [rad/s^2]
  linear_speed_m_s: 1.0         # body forward speed limit [m/s]; also bounds commands and trajectories
  angular_speed_rad_s: 3.0      # body yaw-rate limit [rad/s]; also bounds turning on the spot at waypoints
  linear_accel_m_s2: 0.5        # reference acceleration along the path [m/s^2]: speed profiles, cmd/stop

safety:
  feedback_timeout_s: 0.05      # encoder feedback older than this from either wheel: FAULT
  heartbeat_timeout_s: 0.3      # no ODrive heartbeat for this long: FAULT
  cmd_vel_timeout_s: 0.5        # teleop: stop when cmd_vel is silent this long (0 disables)
  arm_timeout_s: 3.0            # start-up: both axes must reach closed loop within this, else exit 3
  stop_timeout_s: 0.2           # shutdown: zero velocity and IDLE sent within this

bus:                            # passed as keyword arguments to python-can's can.Bus
  interface: socketcan          # also: slcan (channel: /dev/serial/by-id/usb-..., bitrate: 500000), socketcand, pcan, ...
  channel: can0                 # bring can0 up with systemd/80-can0.network (500 kbit/s)

drives:
  right:
    type: odrive
    node_id: 0                  # the axis' <odrv>.axis0.config.can.node_id
    gear_ratio: 1.0             # motor turns per wheel turn (hub motors: 1)
    direction: 1                # +1: positive motor turns drive this wheel forward
    firmware: "0.5"             # quoted; "auto" (the default) detects 0.5 or 0.6 while arming
    current_limit_a: 10.0       # sent with Set_Limits at every arming (motor.config.current_lim) [A]
  left:
    type: odrive
    node_id: 1
    gear_ratio: 1.0
    direction: -1               # the left motor is mounted mirrored
    firmware: "0.5"
    current_limit_a: 10.0

telemetry:
  enabled: true
  rate_hz: 50                   # pose, errors and wheels publication rate [Hz]
  status_rate_hz: 2             # status publication rate [Hz] (also on every state change)
  # key_prefix: wmr/robot1      # default wmr/<robot.id>
  zenoh:                        # inserted into zenoh.Config key by key
    mode: peer
    listen/endpoints: ["tcp/127.0.0.1:7447"]   # LAN access: docs/telemetry.md, "Zenoh on a network"
    scouting/multicast/enabled: false
  # zenoh_config_file: /etc/wmr-drive/zenoh.json5   # a full Zenoh config (TLS, auth, routers) instead
