"""Drive backends: how one family of drives is built from the config, real and simulated.

The composition root (cli/app.py) asks `backend_for(cfg)` for the `Backend` of the drives'
`type` (registry.py: name -> backend class, imported only when used) and then only talks to that
typed seam (base.py):
- `build_hardware(sim_link=..., can_log=..., clock=...) -> Hardware`: the two WheelDrives and the
  Ports that feed them (the loop never knows which protocol it drives);
- `lockstep_sim(channel)`: a context manager yielding a `LockstepSim` for `simulate`: the
  simulated robot (`advance_to(t_s)`, `truth_pose`) and the `SimLink` build_hardware reaches it by;
- `embedded_sim()`: a context manager running the simulated robot in real time in this process
  for `run`, yielding an `EmbeddedSim` (or None when the config does not ask for one);
- `serve_sim(stop_event) -> int`: `wmr-drive sim`.
A backend is built from the validated Config and hands plain values to the drivers and the
simulator. The dependency runs one way: the backends import the config; the config, schemas
included, imports no backend (its `drives.<wheel>` schemas are in wmr_drive/config/drives/, and it
builds the `drives` union from `wmr_drive.config.drives.DRIVE_SCHEMAS`).

Modules: base.py (the seam), registry.py (the drive types: schema tag -> backend class),
sim_params.py (the `sim` section as simulator parameters), can_family.py (what the CAN types
share: bus, CanPort, SimRobot), odrive.py, cia402.py, roboclaw.py (one backend each).

Adding a drive type `foo` (its driver in drivers/ and its emulation in sim_bus/ exist):
1. `wmr_drive/config/drives/foo.py`: `class FooDriveConfig(DriveSection, frozen=True, tag="foo",
   tag_field="type")` (from wmr_drive.config.base) with its keys, bounds and defaults, each with
   its `doc("...")`; override `check_pair(self, left, bus)` for rules across both wheels (raise
   ValueError("drives.left.x: ...")). Import only msgspec and wmr_drive.config.base (CAN types:
   wmr_drive.config.drives.can.check_can_pair); add it to `DRIVE_SCHEMAS` in
   wmr_drive/config/drives/__init__.py.
2. `wmr_drive/backends/foo.py`: `class FooBackend(Backend)` (or `CanBackend` for a CAN drive: then
   only `_open_drive` and `_sim_mount`) implementing `__init__(cfg)` (take the drives with
   `own_drives(cfg, FooDriveConfig)`), `build_hardware`, `lockstep_sim`, `embedded_sim` and
   `serve_sim`; define its own `SimLink` subclasses for the ways its drives reach the simulator.
   Import the driver and the simulator here only (the simulator inside the sim methods, so real
   hardware does not load it).
3. One line in `registry.BACKENDS`: `"foo": "wmr_drive.backends.foo:FooBackend"`.
Then add an example `config/foo.yaml` and tests; nothing else (the config's sections, cli/app.py)
changes.
"""

from __future__ import annotations

from wmr_drive.backends.base import Backend, EmbeddedSim, Hardware, LockstepRobot, LockstepSim, SimLink
from wmr_drive.backends.registry import backend_class, backend_for, drive_schemas, drive_type

__all__ = [
    "Backend",
    "EmbeddedSim",
    "Hardware",
    "LockstepRobot",
    "LockstepSim",
    "SimLink",
    "backend_class",
    "backend_for",
    "drive_schemas",
    "drive_type",
]
