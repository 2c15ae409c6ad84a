"""Motor drive protocols behind one interface; never imports wmr_drive.

`base` (the `WheelDrive` / `Port` protocols and their value types), `common` (what every drive
repeats: status before contact, enable bookkeeping, wheel scaling, counter unwrapping),
`can_port` (one CAN bus, shared by both CAN protocols), and one package per protocol:
`odrive/` (CANSimple), `cia402/` (CANopen CiA 402), `roboclaw/` (packet serial).
"""
