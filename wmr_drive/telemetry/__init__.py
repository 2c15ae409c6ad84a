"""Zenoh telemetry: the session, the publisher and command server, the wire schema, ROS 2 encoders."""
