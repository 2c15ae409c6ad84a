"""The entry point: argument parsing, config loading and building (app.py), and the network clients
(monitor, send, record)."""
