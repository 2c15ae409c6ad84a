"""`wmr-drive scan`: what is on the bus, without changing anything (docs/commissioning.md, "scan").

Pure logic, unit-tested and free of I/O: `census` (what a passive listen heard, frame by frame),
`plan` (which read-only requests are safe to send on this bus), `canopen_identity` (the SDO
answers), `report` (devices, table, JSON, hints) and `skeleton` (`--write-config`). The bus and
the serial ports are read at the edge: `can_scan` and `roboclaw_scan`; `command` is the CLI.
"""
