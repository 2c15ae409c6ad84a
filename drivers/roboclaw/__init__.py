"""Basicmicro RoboClaw over packet serial: `RoboclawPort` (a `drivers.base.Port`) and `RoboclawMotor`.

Modules: `protocol` (CRC16, packets, reply checks: pure), `transport` (a serial port or pty, or
an in-process handler), `controller` (what the port and the motors share per address), `port`
(the exchange and its I/O thread) and `motor` (one wheel).

Protocol facts (verified against the Basicmicro user manual and Basicmicro's own libraries; the
details are in drivers/roboclaw/protocol.py): packets are [address, command, big-endian data,
CRC16]; CRC16 is poly 0x1021, init 0 (CRC-16/XMODEM) over address + command + data; writes are
acknowledged with 0xFF and invalid packets get no answer; read requests are [address, command]
without CRC and the reply's CRC covers the sent address and command plus the reply data.
Command 14 sets the controller's serial timeout in 100 ms units (0..25.5 s, 0 disables): with no
packet for that long both motors stop. 16/17 return u32 count + status byte (bit0 underflow,
bit1 direction, bit2 overflow); 78 returns both u32 counts *without* a status byte, which is why
this driver reads 16 and 17; 79 returns both i32 speeds [counts/s] over the last 1/300 s;
108 averages over the last second (too slow for control, not used); 37 drives both motors with
signed speeds [i32 counts/s]; 90 returns the u32 status bits (current firmware).

One controller drives both wheels (M1 and M2); several controllers may share one port at
different addresses; two wheels on one port share one `RoboclawPort` (one serial connection).

Each control cycle, per controller, in this order:
  write 37 (both motors' latest speeds, 12 bytes + 1-byte ack),
  read 16 and/or 17 (2 + 7 bytes each, for the channels in use),
  read 79 (2 + 10 bytes),
  read 90 every `status_every` cycles (2 + 6 bytes; every 10th: a 100 ms "heartbeat").
That is 43 bytes = 3.7 ms of wire time at 115200 baud (4.4 ms on status cycles), plus the
turnaround of each of the 4 transactions (measured against the pty simulator: ~0.5 ms each, so
~5.7 ms per cycle), which fits a 10 ms cycle and its 9 ms budget. At 57600 the wire time alone is
7.5 ms: 100 Hz only just fits; at 38400 (11.2 ms) or below run the loop at 50 Hz or slower
(`control.rate_hz`). On a USB-serial adapter with a latency timer (FTDI: 16 ms by default) set
it to 1 ms, or 100 Hz is out of reach.

Threading: with a real port the exchange runs on this port's own I/O thread. `end_cycle` hands
the cycle's commands over and wakes it; `poll` only takes the latest values it received, with
their receive times on the injected clock. In lock-step (`threaded=False`, an in-process
transport) the same code runs synchronously: the write part in `end_cycle(now)`, the read part
in `poll(now)`, so feedback is sampled at `now` like a CAN drive's cyclic frames.

Failures never become values: a missing, short or CRC-failing reply or a NACK is counted and
retried within the cycle's budget (`budget_fraction` of the period); a wheel's feedback is
renewed only when its encoder and the speed reads both succeeded in the same exchange, so a run
of failures shows as aging feedback and the supervisor faults on it. A vanished port is a fault
at once (`armed` drops, state PORT_LOST); the port is reopened when it comes back, every command
queued before the loss is discarded, and the motors re-arm only through `request_enable`.

Units: wheel rad and rad/s outward; encoder counts and counts/s on the wire, through
counts_per_rev (quadrature counts per motor turn), gear_ratio (motor turns per wheel turn) and
direction (+1/-1).
"""

from drivers.roboclaw.controller import Channel
from drivers.roboclaw.motor import RoboclawMotor
from drivers.roboclaw.port import DEFAULT_REPLY_MARGIN_S, RoboclawPort
from drivers.roboclaw.transport import InProcessTransport, PortLost, SerialTransport, Transport

__all__ = [
    "DEFAULT_REPLY_MARGIN_S",
    "Channel",
    "InProcessTransport",
    "PortLost",
    "RoboclawMotor",
    "RoboclawPort",
    "SerialTransport",
    "Transport",
]
