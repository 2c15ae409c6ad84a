# A real robot: one Basicmicro RoboClaw (packet serial) driving both wheels over USB.
# Copy to /etc/wmr-drive/robot1.yaml and adjust; check it with `wmr-drive check-config FILE`.
# Every key is optional unless noted; omitted keys take their defaults (docs: the config reference).
# In Basicmicro Motion Studio first: packet serial mode at address 0x80, the baud rate below,
# encoders on both channels and a tuned velocity PID with QPPS set (the driver sends speeds in
# encoder counts per second with command 37 and leaves the controller's own PID to hold them).

robot:
  id: robot1                    # names the Zenoh key prefix wmr/robot1 (letters, digits, - and _)
  wheel_radius_m: 0.11          # nominal wheel radius R [m], measured at the tyre's contact
  track_half_width_m: 0.32      # l_a: half the distance between the two wheel contact points [m]
  right_radius_multiplier: 1.0  # C1: calibrates a worn right wheel (effective radius C1 * R)
  left_radius_multiplier: 1.0   # C2: the same for the left wheel

control:
  rate_hz: 100                  # control loop rate [Hz]; one serial exchange per cycle (3.7 ms of wire
                                # time at 115200 baud). 100 Hz needs >= 57600 baud; at 38400 or below use 50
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
  wheel_speed_rad_s: 20.0       # per-wheel speed limit [rad/s]; keep it below the controller's QPPS
  wheel_accel_rad_s2: 100.0     # per-wheel acceleration limit [rad/s^2]
  linear_speed_m_s: 1.0         # body forward speed limit [m/s]; also bounds commands and trajectories
  angular_speed_rad_s: 3.0      # body yaw-rate limit [rad/s]; also bounds turning on the spot at waypoints
  linear_accel_m_s2: 0.5        # reference acceleration along the path [m/s^2]: speed profiles, cmd/stop

safety:
  feedback_timeout_s: 0.1       # no good encoder + speed reading from either wheel for this long: FAULT.
                                # Serial feedback is polled and stamped when the reply arrives, so a host
                                # stall ages it: 0.1 s (ten cycles) instead of the CAN default 0.05 s
  heartbeat_timeout_s: 0.3      # no valid reply at all from the RoboClaw for this long: FAULT
  cmd_vel_timeout_s: 0.5        # teleop: stop when cmd_vel is silent this long (0 disables)
  arm_timeout_s: 3.0            # start-up: both channels must be brought up within this, else exit 3
  stop_timeout_s: 0.2           # shutdown: zero speed sent within this

# `bus` (CAN) is not used by serial drives.

drives:
  right:
    type: roboclaw
    port: /dev/serial/by-id/usb-Basicmicro_Inc._USB_Roboclaw_2x15A-if00
                                # the RoboClaw's USB port by its stable name (`ls -l /dev/serial/by-id/`):
                                # /dev/ttyACM0 may become ttyACM1 after a re-plug, or name another device.
                                # Opened exclusively (a second program fails instead of interleaving bytes).
                                # A serial-less TTL adapter (CH340): /dev/serial/by-path/... or a udev SYMLINK
                                # rule; FTDI: set its latency_timer to 1 ms (echo 1 >
                                # /sys/bus/usb-serial/devices/ttyUSB0/latency_timer) or 100 Hz is out of reach.
                                # Native USB: the baud rate is irrelevant but must be set
    baudrate: 115200            # packet serial baud rate set on the controller [bit/s]; sizes reply timeouts
    address: 0x80               # packet serial address 0x80..0x87 (mode 7..14 on the controller)
    channel: M1                 # the motor channel of this wheel: M1 or M2 (check: M1/M2 mirrored is a
                                # common mistake; command a slow forward speed and watch which wheel turns)
    counts_per_rev: 4096        # quadrature encoder counts per motor turn (4 x the encoder's pulses per rev)
    gear_ratio: 1.0             # motor turns per wheel turn
    direction: 1                # +1: positive counts drive this wheel forward
    serial_timeout_s: 0.5       # set on the controller at bring-up (command 14, 0.1..25.5 s): the motors stop
                                # by themselves when no packet arrives this long (host crashed or unplugged)
    expect_version: Roboclaw    # after every (re)open, before anything moves, the controller at `address`
                                # must answer Read Version (21) with text containing this (case-insensitive),
                                # e.g. "USB Roboclaw 2x15a"; else start-up fails at once naming what answered
  left:
    type: roboclaw
    port: /dev/serial/by-id/usb-Basicmicro_Inc._USB_Roboclaw_2x15A-if00
                                # the same port and address: one controller, one shared serial connection
    baudrate: 115200            # must equal the right wheel's on a shared port
    address: 0x80
    channel: M2
    counts_per_rev: 4096
    gear_ratio: 1.0
    direction: -1               # the left motor is mounted mirrored
    serial_timeout_s: 0.5       # one controller: the shorter of the two wheels' values is set
    expect_version: Roboclaw    # one controller: must equal the right wheel's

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
