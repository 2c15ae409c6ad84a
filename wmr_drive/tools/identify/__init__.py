"""`wmr-drive identify`: each wheel's dead time, time constant and gain from a recorded run.

fit (the model and its least squares), twin (a simulator config with the identified dynamics)
and plot (one figure per wheel) are pure or draw only; command is the CLI edge that reads logs.
"""
