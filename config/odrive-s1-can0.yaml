# A real robot: two ODrive S1 boards (firmware 0.6.x, CANSimple, one axis each) on SocketCAN can0
# at 250 kbit/s, the bit rate ODrive ships with (or set odrv.can.config.baud_rate to match your bus).
# Bring can0 up with `ip link set can0 up type can bitrate 250000 restart-ms 100` (or change
# systemd/80-can0.network's BitRate= to 250000). Copy to /etc/wmr-drive/robot1.yaml and adjust;
# check it with `wmr-drive check-config FILE`. Every key is optional unless noted.
#
# On each S1 (odrivetool, once): odrv0.config.enable_can_a = True, odrv0.can.config.protocol =
# Protocol.SIMPLE, odrv0.axis0.config.can.node_id = 1 (2 on the left board; 0.6.9+ sends no
# heartbeat until a node id is set), velocity control configured and calibrated, then
# odrv0.save_configuration(). Node ids other than 0 keep Get_Version off id 0x000 (CANopen NMT).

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
  heartbeat_timeout_s: 0.3      # no ODrive heartbeat (100 ms by default) for this long: FAULT
  cmd_vel_timeout_s: 0.5        # teleop: stop when cmd_vel is silent this long (0 disables)
  arm_timeout_s: 3.0            # start-up: both axes must reach closed loop within this, else exit 3
  stop_timeout_s: 0.2           # shutdown: zero velocity and IDLE sent within this

bus:                            # passed as keyword arguments to python-can's can.Bus
  interface: socketcan          # also: slcan (channel: /dev/ttyACM0, bitrate: 250000), socketcand, pcan, ...
  channel: can0                 # up at 250 kbit/s (see the top of this file)

drives:
  right:
    type: odrive
    node_id: 1                  # <odrv>.axis0.config.can.node_id
    gear_ratio: 1.0             # motor turns per wheel turn (<odrv>.axis0 speaks motor turns)
    direction: 1                # +1: positive motor turns drive this wheel forward
    firmware: "0.6"             # quoted ("0.6" unquoted is a number); "auto" detects 0.5 or 0.6 at start-up
    version_request: rtr        # Get_Version/Get_Error requests as RTR; "empty" for adapters without RTR
    current_limit_a: 10.0       # sent with Set_Limits at every arming (axis0.config.motor.current_soft_max) [A]
    # The drive's own CAN watchdog, enabled at arming over RxSdo: it stops the wheel when the daemon
    # (or the bus) goes quiet for this long. Needs the flat_endpoints.json of exactly the firmware
    # and hardware version the drive reports (start-up refuses another one):
    # watchdog_timeout_s: 0.2
    # flat_endpoints: /etc/wmr-drive/flat_endpoints-s1-0.6.10.json
  left:
    type: odrive
    node_id: 2
    gear_ratio: 1.0
    direction: -1               # the left motor is mounted mirrored
    firmware: "0.6"
    version_request: rtr
    current_limit_a: 10.0
    # watchdog_timeout_s: 0.2
    # flat_endpoints: /etc/wmr-drive/flat_endpoints-s1-0.6.10.json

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
