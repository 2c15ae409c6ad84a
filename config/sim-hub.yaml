# The simulated robot as its own process, reached over 127.0.0.1 with python-can's socketcand
# interface: run `wmr-drive sim --config config/sim-hub.yaml` in one terminal and
# `wmr-drive run --config config/sim-hub.yaml` in another (or a viewer: any socketcand client).
robot:
  id: sim1
  wheel_radius_m: 0.11
  track_half_width_m: 0.32

control:
  controller: proposed

safety:
  # The simulator is another Python process on the same (possibly busy) machine, reached over
  # TCP: its frames can arrive in bursts. Real drives on a CAN bus keep the 0.05 s default.
  feedback_timeout_s: 0.1

bus:
  interface: socketcand
  host: 127.0.0.1
  port: 29536
  channel: can0

drives:
  right: {type: odrive, node_id: 0, gear_ratio: 1.0, direction: 1}
  left:  {type: odrive, node_id: 1, gear_ratio: 1.0, direction: -1}

sim:
  motor_time_constant_s: 0.02
  encoder_counts_per_rev: 4096
  hub: {host: 127.0.0.1, port: 29536, channel: can0}

telemetry:
  zenoh:
    mode: peer
    listen/endpoints: ["tcp/127.0.0.1:7447"]
    scouting/multicast/enabled: false
