"""`wmr-drive commission`: a guided check of a robot that ends with the corrections (docs/commissioning.md).

Pure decision logic (no I/O): `findings` (on blocks: the operator's answers and each drive's own
encoder, to findings and the wheel each drive turns), `floor` (single-wheel pivots, straight moves
and spins judged from the fix track: mapping, scale, track), `changes` (the wiring as dotted config
changes, applied to a config document), `steps` (the dynamics excitation). The I/O at the edge:
`robot` (the daemon in lock-step or in real time), `procedure` (the moves), `command` (the CLI).
"""
