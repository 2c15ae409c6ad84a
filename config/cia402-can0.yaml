# A real robot: two CANopen CiA 402 drives (Maxon EPOS4, Nanotec, Copley, Elmo, ...) on SocketCAN
# interface can0. Copy to /etc/wmr-drive/robot1.yaml and adjust; check it with
# `wmr-drive check-config FILE`. Every key is optional unless noted; omitted keys take the defaults.
#
# What the daemon does to each drive at start-up (non-blocking, about 30 SDO writes, < 1 s):
# NMT pre-operational; RPDO1 = controlword 0x6040 + target velocity 0x60FF (asynchronous);
# TPDO1 = statusword 0x6041 + mode display 0x6061, TPDO2 = position 0x6064 + velocity 0x606C
# (both sent on every SYNC); other PDOs off; modes of operation 0x6060; quick stop option 0x605A = 2;
# producer heartbeat 0x1017; consumer heartbeat 0x1016:1 = the daemon's heartbeat (node 127, 250 ms);
# NMT start; abort connection option 0x6007 = 3 (quick stop when the daemon's heartbeat is lost; only
# if the EDS lists 0x6007); then the 402 state machine, one controlword per cycle, to OPERATION ENABLED.
# A step the drive refuses (SDO abort) fails start-up at once (exit 3) naming node, object and code.
# Every cycle the daemon writes RPDO1 and sends SYNC (0x080) itself, and its own heartbeat (0x77F)
# every 50 ms: if the daemon hangs, SYNC and heartbeat stop and the drives fault by themselves.
# Units: set the drive's velocity unit so that 0x60FF / 0x606C are in position units (encoder
# counts) per second (e.g. Maxon: 0x60A9 velocity notation), and know its counts per motor turn.

robot:
  id: robot1                    # names the Zenoh key prefix wmr/robot1 (letters, digits, - and _)
  wheel_radius_m: 0.11          # nominal wheel radius R [m], measured at the tyre's contact
  track_half_width_m: 0.32      # l_a: half the distance between the two wheel contact points [m]
  right_radius_multiplier: 1.0  # C1: calibrates a worn right wheel (effective radius C1 * R)
  left_radius_multiplier: 1.0   # C2: the same for the left wheel

control:
  rate_hz: 100                  # control loop rate [Hz]; also the SYNC rate and so the TPDO rate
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
  feedback_timeout_s: 0.05      # TPDO2 (position, velocity) older than this from either drive: FAULT
  heartbeat_timeout_s: 0.3      # no drive heartbeat (0x700 + node) for this long: FAULT; > 2 x heartbeat_ms
  cmd_vel_timeout_s: 0.5        # teleop: stop when cmd_vel is silent this long (0 disables)
  arm_timeout_s: 3.0            # start-up: bring-up and OPERATION ENABLED within this, else exit 3
                                # with the node, the 402 state reached and the EMCY code
  stop_timeout_s: 0.2           # shutdown: quick stop and disable voltage sent within this

bus:                            # passed as keyword arguments to python-can's can.Bus
  interface: socketcan          # also: slcan (channel: /dev/serial/by-id/usb-..., bitrate: 500000), pcan, kvaser, ...
  channel: can0                 # bring can0 up with systemd/80-can0.network; match the drives' bit rate

drives:
  right:
    type: cia402                # CANopen CiA 402 drive profile
    node_id: 1                  # the drive's CANopen node id, 1..126 (127 is the daemon's heartbeat)
    # eds: /etc/wmr-drive/epos4.eds  # the vendor's EDS/DCF; default: the generic CiA 402 EDS of wmr-drive
    mode: csv                   # csv: cyclic synchronous velocity (target taken at each SYNC) |
                                # pv: profile velocity (the drive ramps with 0x6083 / 0x6084)
    counts_per_rev: 4096        # position units (0x6064) per motor turn: encoder counts incl. quadrature
    gear_ratio: 1.0             # motor turns per wheel turn (hub motors: 1)
    direction: 1                # +1: positive motor turns drive this wheel forward
    heartbeat_ms: 100           # the drive's heartbeat period, written to 0x1017 [ms]
  left:
    type: cia402
    node_id: 2                  # must differ from the right drive's node id
    mode: csv
    counts_per_rev: 4096
    gear_ratio: 1.0
    direction: -1               # the left motor is mounted mirrored
    heartbeat_ms: 100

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
