"""The pure core: kinematics, odometry, trajectories, tracking, controllers, limits, safety and the
daemon's state machine. No I/O, no clock, no threads: time and measurements come in as arguments."""
