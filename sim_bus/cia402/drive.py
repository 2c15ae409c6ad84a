"""One emulated CiA 402 velocity drive on CANopen, built on `canopen.LocalNode` from an EDS.

This is the device side only, with no bus and no clock of its own (like `sim_bus.odrive`):
`handle_frame` takes one received frame at a simulated time, `update` advances the drive to a
time (ramps, heartbeat-consumer timeout), `take_frames` hands out what the drive sends, and
`SimRobot` wires two of these to the plant and the bus. It never imports `drivers`: it is
written from CiA 301 / CiA 402 and canopen's slave-side classes (`sim_bus.cia402.dictionary`).

Behaviour (simplifications of a real drive, chosen and documented here):
- Boot: sends the boot-up message (0x700 + id, [0x00]) at t = 0 and enters PRE-OPERATIONAL,
  402 state SWITCH ON DISABLED. NMT reset node / reset communication restore the EDS
  defaults (all / the 0x1000-0x1FFF objects) and boot again.
- PDOs (`sim_bus.cia402.pdo`): RPDOs act when they arrive (any transmission type); TPDOs are
  sent on SYNC with the state at the SYNC. PDOs run only while OPERATIONAL. SDO requests are
  served by canopen's SDO server (expedited and segmented, with abort codes), except while
  STOPPED.
- 402 state machine (`sim_bus.cia402.state_machine`): the transitions of CiA 402 on each
  controlword written (RPDO or SDO); fault reset on the rising edge of bit 7. Velocities are
  counts/s (position units per s). csv (9): the target 0x60FF becomes the demand at each
  SYNC. pv (3): the demand ramps to the target at the profile acceleration / deceleration
  0x6083 / 0x6084 [counts/s²]. QUICK STOP ACTIVE ramps the demand to 0 at 0x6085, then (quick
  stop option code 0x605A 1..4) goes to SWITCH ON DISABLED; 0 goes there at once; 5..8 stays
  in QUICK STOP ACTIVE. Only OPERATION ENABLED and QUICK STOP ACTIVE drive the motor; other
  states give wheel command 0.
- Heartbeat producer 0x1017 [ms] (0: none), first one a period after it is written.
  Heartbeat consumer 0x1016:1 = node << 16 | time [ms]: monitoring starts at the first
  heartbeat of that node; a gap longer than the time sends EMCY 0x8130 and, while the power
  stage is on (READY TO SWITCH ON, SWITCHED ON, OPERATION ENABLED, QUICK STOP ACTIVE), reacts
  as the abort connection option code 0x6007 says (1 or absent from the EDS: FAULT; 2: disable
  voltage; 3: quick stop, i.e. QUICK STOP ACTIVE on the 0x6085 ramp, then as 0x605A says; 0:
  nothing more; other values: FAULT).
- Refused writes (`refuse_writes[(index, subindex)] = abort code`, a test hook): an SDO
  download to that object is answered with that abort code, as a real drive refuses an
  object it cannot take (e.g. 0x06040041 for a mapping entry it cannot map).
- Injected error (`set_fault(True)`): FAULT with EMCY `fault_emcy_code` (default 0x2310,
  continuous over current) and 0x603F set; a fault reset while it is in force is refused and
  the EMCY is sent again; once it is gone a reset goes to SWITCH ON DISABLED and sends the
  EMCY "error reset" (code 0x0000).
- `reboot()` (a brown-out): the power-on boot above, with the position counter 0x6064 counting
  from 0 again at the wheel's position then.
"""

from __future__ import annotations

import math
from typing import Any

import canopen
from canopen.objectdictionary import ODVariable
from canopen.pdo import PdoMap
from canopen.sdo.exceptions import SdoAbortedError

from sim_bus import mounting
from sim_bus.cia402 import dictionary
from sim_bus.cia402.constants import (
    ABORT_INVALID_VALUE,
    COB_HEARTBEAT,
    COB_NMT,
    COB_SYNC,
    EMCY_HEARTBEAT,
    ERROR_REGISTER_COMMUNICATION,
    ERROR_REGISTER_CURRENT,
    ERROR_REGISTER_GENERIC,
    MODE_CSV,
    MODE_PV,
    NMT_ENTER_PRE_OPERATIONAL,
    NMT_OPERATIONAL,
    NMT_RESET_COMMUNICATION,
    NMT_RESET_NODE,
    NMT_STOPPED,
    OD_ABORT_CONNECTION_OPTION,
    OD_CONSUMER_HEARTBEAT,
    OD_CONTROLWORD,
    OD_ERROR_CODE,
    OD_ERROR_REGISTER,
    OD_MODE,
    OD_MODE_DISPLAY,
    OD_POSITION_ACTUAL,
    OD_PRODUCER_HEARTBEAT,
    OD_PROFILE_ACCELERATION,
    OD_PROFILE_DECELERATION,
    OD_QUICK_STOP_DECELERATION,
    OD_QUICK_STOP_OPTION,
    OD_STATUSWORD,
    OD_TARGET_VELOCITY,
    OD_VELOCITY_ACTUAL,
)
from sim_bus.cia402.heartbeat import HeartbeatConsumer, HeartbeatProducer
from sim_bus.cia402.mount import Cia402Mount
from sim_bus.cia402.pdo import PdoConfig, check_mapping_write, is_pdo_comm, is_pdo_mapping
from sim_bus.cia402.state_machine import (
    CW_FAULT_RESET,
    DRIVING,
    FROZEN,
    POWER_ON,
    ConnectionLossReaction,
    DriveState,
    connection_loss_reaction,
    controlword_transition,
    quick_stop_ends_disabled,
    ramp,
    statusword,
)
from sim_bus.sampling import SampleFn


class Cia402DriveSim:
    """The protocol state of one emulated CiA 402 drive."""

    def __init__(self, name: str, mount: Cia402Mount, sample: SampleFn) -> None:
        dictionary.quiet_canopen()
        self.name = name
        self.mount = mount
        self._sample = sample  # (motor position [rev], gear applied; wheel speed [rad/s])
        node_id = mount.node_id
        self.node = canopen.LocalNode(node_id, canopen.import_od(mount.eds_path, node_id))
        self._nmt_untyped: Any = self.node.nmt
        self.network = dictionary.CaptureNetwork()
        self.node.associate_network(self.network)  # SDO server on 0x600 + id, NMT on 0x000
        untyped: Any = self.node  # canopen leaves these untyped
        untyped.add_read_callback(self._on_read)
        untyped.add_write_callback(self._on_write)
        self.t_s = 0.0
        self.state = DriveState.SWITCH_ON_DISABLED
        self.demand_counts_s = 0.0  # the velocity the motor is driven at [counts/s]
        self.target_counts_s = 0  # 0x60FF
        self.controlword = 0
        self.mode = 0  # 0x6060
        self.error_code = 0  # 0x603F
        self.error_register = 0  # 0x1001
        self._fault_active = False
        self.refuse_writes: dict[tuple[int, int], int] = {}  # (index, subindex) -> SDO abort code
        self._pos_origin_counts = 0  # where 0x6064 reads 0 [counts] (moved by a reboot)
        self._frames: list[tuple[int, bytes, bool]] = []  # (can id, data, carries feedback)
        self._pdos = PdoConfig(self.node, self._on_rpdo)
        self._sync_count = 0
        self._producer = HeartbeatProducer()
        self._consumer = HeartbeatConsumer()
        self.counters: dict[str, int] = dict.fromkeys(
            ("frames", "sdo_requests", "rpdos", "syncs", "tpdos", "nmt_commands", "controlwords",
             "emcy_sent", "heartbeat_timeouts", "resets_refused", "ignored"), 0)
        self._boot()

    # --- state ---------------------------------------------------------------------------
    @property
    def nmt_state(self) -> int:
        """0 initialising, 4 stopped, 5 operational, 127 pre-operational."""
        return self._nmt_code()

    @property
    def armed(self) -> bool:
        """OPERATION ENABLED: the motor follows the target."""
        return self.state is DriveState.OPERATION_ENABLED

    @property
    def state_name(self) -> str:
        return self.state.name

    @property
    def statusword(self) -> int:
        reached = self.state is DriveState.OPERATION_ENABLED and self.demand_counts_s == self.target_counts_s
        return statusword(self.state, reached)

    @property
    def vel_setpoint_rev_s(self) -> float:
        """The velocity demand [motor rev/s] (0 unless the power stage drives the motor)."""
        if self.state not in DRIVING:
            return 0.0
        return self.demand_counts_s / self.mount.counts_per_rev

    @property
    def wheel_command_rad_s(self) -> float:
        """What the motor drives the wheel at now [wheel rad/s]."""
        return mounting.wheel_speed_rad_s(self.mount, self.vel_setpoint_rev_s)

    @property
    def fault_active(self) -> bool:
        """An injected error is in force."""
        return self._fault_active

    def set_fault(self, active: bool) -> None:
        """Injected drive error: while active the drive is (re)put in FAULT with its EMCY."""
        was = self._fault_active
        self._fault_active = active
        if active and (not was or self.state is not DriveState.FAULT):
            self._enter_fault(self.mount.fault_emcy_code, ERROR_REGISTER_GENERIC | ERROR_REGISTER_CURRENT)

    # --- time ----------------------------------------------------------------------------
    def next_event_s(self) -> float:
        """When the drive sends or changes by itself next [s] (heartbeat, consumer timeout)."""
        return min(self._producer.next_s, self._consumer.next_event_s())

    def update(self, t_s: float) -> None:
        """Advance to t_s [s]: velocity ramps, quick stop, heartbeat consumer."""
        dt = t_s - self.t_s
        if dt < 0.0:
            return
        self.t_s = t_s
        if self._consumer.expired(t_s):
            self.counters["heartbeat_timeouts"] += 1
            self._on_connection_lost()
        if self.state is DriveState.QUICK_STOP_ACTIVE:
            self.demand_counts_s = ramp(self.demand_counts_s, 0.0, self._od_int(OD_QUICK_STOP_DECELERATION), dt)
            if self.demand_counts_s == 0.0 and quick_stop_ends_disabled(self._od_int(OD_QUICK_STOP_OPTION, 2)):
                self.state = DriveState.SWITCH_ON_DISABLED
        elif self.state is DriveState.OPERATION_ENABLED and self.mode == MODE_PV:
            toward_zero = abs(self.target_counts_s) < abs(self.demand_counts_s)
            rate = self._od_int(OD_PROFILE_DECELERATION if toward_zero else OD_PROFILE_ACCELERATION)
            self.demand_counts_s = ramp(self.demand_counts_s, float(self.target_counts_s), rate, dt)

    # --- frames in -----------------------------------------------------------------------
    def accepts(self, arbitration_id: int) -> bool:
        """True for the ids this drive listens to: NMT, SYNC, its SDO and RPDOs, heartbeats."""
        if arbitration_id in (COB_NMT, COB_SYNC, self.node.sdo.rx_cobid):
            return True
        if arbitration_id in self._pdos.rpdo_ids:
            return True
        return COB_HEARTBEAT < arbitration_id <= COB_HEARTBEAT + 127 and arbitration_id == self._consumer.cob_id()

    def handle_frame(self, arbitration_id: int, data: bytes | bytearray, t_s: float, *,
                     is_remote_frame: bool = False) -> bool:
        """Apply one received frame at t_s [s]; False if this drive does not listen to its id."""
        if not self.accepts(arbitration_id):
            return False
        if is_remote_frame:
            self.counters["ignored"] += 1
            return True
        self.t_s = max(self.t_s, t_s)
        self.counters["frames"] += 1
        nmt = self._nmt_code()
        if arbitration_id == COB_NMT:
            self._on_nmt(data)
        elif arbitration_id == COB_SYNC:
            if nmt == NMT_OPERATIONAL:
                self._on_sync()
        elif arbitration_id == self.node.sdo.rx_cobid:
            if nmt == NMT_STOPPED or len(data) != 8:
                self.counters["ignored"] += 1  # no SDO while STOPPED; SDO requests are 8 bytes
            else:
                self.counters["sdo_requests"] += 1
                self.network.notify(arbitration_id, bytearray(data), t_s)
        elif arbitration_id in self._pdos.rpdo_ids:
            if nmt == NMT_OPERATIONAL:
                self.counters["rpdos"] += 1
                self.network.notify(arbitration_id, bytearray(data), t_s)
            else:
                self.counters["ignored"] += 1
        else:  # the consumed heartbeat
            self._consumer.seen(t_s)
        self._collect()
        return True

    def _on_nmt(self, data: bytes | bytearray) -> None:
        if len(data) != 2 or data[1] not in (0, self.mount.node_id):
            self.counters["ignored"] += 1
            return
        self.counters["nmt_commands"] += 1
        before = self._nmt_code()
        command = data[0]
        self._nmt_untyped.on_command(COB_NMT, bytearray(data), self.t_s)
        if command == NMT_RESET_NODE:
            self._boot(reset_all=True)
        elif command == NMT_RESET_COMMUNICATION:
            self._boot(reset_all=False)
        after = self._nmt_code()
        if after == NMT_OPERATIONAL and before != NMT_OPERATIONAL:
            self._pdos.load()
        if self._nmt_code() != NMT_OPERATIONAL:
            self._pdos.clear()

    def _on_sync(self) -> None:
        self.counters["syncs"] += 1
        self._sync_count += 1
        if self.state is DriveState.OPERATION_ENABLED and self.mode == MODE_CSV:
            self.demand_counts_s = float(self.target_counts_s)
        self.counters["tpdos"] += self._pdos.transmit_on_sync(self._sync_count)

    def _on_rpdo(self, pdo_map: PdoMap) -> None:
        for var in pdo_map.map:
            try:
                self.node.set_data(var.index, var.subindex, var.get_data())
            except SdoAbortedError:
                self.counters["ignored"] += 1

    # --- the object dictionary's live values --------------------------------------------------
    def _on_read(self, *, index: int, subindex: int, od: ODVariable) -> int | None:
        if index == OD_STATUSWORD:
            return self.statusword
        if index == OD_MODE_DISPLAY:
            return self.mode
        if index == OD_POSITION_ACTUAL:
            motor_rev, _ = self._sample()
            position_rev = mounting.motor_position_rev(self.mount, motor_rev)
            counts = math.floor(position_rev * self.mount.counts_per_rev + 1e-6) - self._pos_origin_counts
            return ((counts + (1 << 31)) & 0xFFFF_FFFF) - (1 << 31)  # i32 wraps
        if index == OD_VELOCITY_ACTUAL:
            _, wheel_rad_s = self._sample()
            return round(mounting.motor_speed_rev_s(self.mount, wheel_rad_s) * self.mount.counts_per_rev)
        if index == OD_ERROR_CODE:
            return self.error_code
        if index == OD_ERROR_REGISTER:
            return self.error_register
        return None

    def _on_connection_lost(self) -> None:
        """The watched heartbeat is missing: EMCY 0x8130 and, with the power stage on, 0x6007's reaction."""
        reaction = connection_loss_reaction(self._od_int(OD_ABORT_CONNECTION_OPTION, 1))
        if self.state in POWER_ON and reaction is ConnectionLossReaction.FAULT:
            self._enter_fault(EMCY_HEARTBEAT, ERROR_REGISTER_GENERIC | ERROR_REGISTER_COMMUNICATION)
            return
        self._send_emcy(EMCY_HEARTBEAT, ERROR_REGISTER_COMMUNICATION)
        if self.state not in POWER_ON or reaction is ConnectionLossReaction.NONE:
            return
        cw = 0x00 if reaction is ConnectionLossReaction.DISABLE_VOLTAGE else 0x02  # disable voltage / quick stop
        self.state = controlword_transition(self.state, cw)
        if self.state not in DRIVING:
            self.demand_counts_s = 0.0

    def _on_write(self, *, index: int, subindex: int, od: ODVariable, data: bytes | bytearray) -> None:
        """Called by canopen before a write is stored; SdoAbortedError refuses it."""
        refused = self.refuse_writes.get((index, subindex))
        if refused is not None:
            raise SdoAbortedError(refused)
        if index == OD_CONTROLWORD:
            self._on_controlword(int.from_bytes(data, "little"))
        elif index == OD_MODE:
            self._on_mode(int.from_bytes(data, "little", signed=True))
        elif index == OD_TARGET_VELOCITY:
            self.target_counts_s = int.from_bytes(data, "little", signed=True)
        elif index == OD_PRODUCER_HEARTBEAT:
            self._producer.start(self.t_s, int.from_bytes(data, "little"))
        elif index == OD_CONSUMER_HEARTBEAT and subindex >= 1:
            self._consumer.configure(int.from_bytes(data, "little"))
        elif is_pdo_comm(index):
            self._pdos.note_comm_write(subindex, self._nmt_code() == NMT_OPERATIONAL)
        elif is_pdo_mapping(index):
            check_mapping_write(self.node, index, subindex, data)

    def _on_mode(self, mode: int) -> None:
        if mode not in (MODE_PV, MODE_CSV):
            raise SdoAbortedError(ABORT_INVALID_VALUE)
        if self.state is DriveState.OPERATION_ENABLED and mode != self.mode:
            self.demand_counts_s = 0.0
        self.mode = mode

    def _od_int(self, index: int, fallback: int = 0) -> int:
        return dictionary.od_int(self.node, index, fallback)

    # --- 402 state machine -------------------------------------------------------------------
    def _on_controlword(self, cw: int) -> None:
        self.counters["controlwords"] += 1
        rising_reset = bool(cw & CW_FAULT_RESET) and not self.controlword & CW_FAULT_RESET
        self.controlword = cw
        s = self.state
        if cw & CW_FAULT_RESET:
            # Fault reset has precedence over the other command bits.
            if rising_reset and s is DriveState.FAULT:
                self._fault_reset()
            return
        if s in FROZEN:
            return
        new = controlword_transition(s, cw)
        if new is DriveState.OPERATION_ENABLED and s is not new:
            self.demand_counts_s = 0.0  # start from standstill
        if new not in DRIVING:
            self.demand_counts_s = 0.0
        self.state = new

    def _fault_reset(self) -> None:
        if self._fault_active:
            self.counters["resets_refused"] += 1
            self._send_emcy(self.error_code or self.mount.fault_emcy_code, self.error_register)
        else:
            self.state = DriveState.SWITCH_ON_DISABLED
            self.error_code = 0
            self.error_register = 0
            self._send_emcy(0, 0)  # "error reset / no error"

    def _enter_fault(self, code: int, register: int) -> None:
        self.state = DriveState.FAULT
        self.demand_counts_s = 0.0
        self.error_code = code
        self.error_register = register
        self._send_emcy(code, register)

    def _send_emcy(self, code: int, register: int) -> None:
        self.counters["emcy_sent"] += 1
        self.node.emcy.send(code, register)
        self._collect()

    def reboot(self, motor_position_rev: float, wheel_speed_rad_s: float = 0.0) -> None:
        """Restart as after a power cycle (boot-up frame, EDS defaults), 0x6064 counting from 0 here.

        motor_position_rev: the plant's motor position now (gear applied, direction not).
        """
        position_rev = mounting.motor_position_rev(self.mount, motor_position_rev)
        self._pos_origin_counts = math.floor(position_rev * self.mount.counts_per_rev + 1e-6)
        self.counters["reboots"] = self.counters.get("reboots", 0) + 1
        self._boot(reset_all=True)

    # --- NMT ------------------------------------------------------------------------
    def _nmt_code(self) -> int:
        return dictionary.nmt_code(self.node)

    def _boot(self, reset_all: bool = True) -> None:
        """Power-on / NMT reset: restore defaults, send boot-up, enter PRE-OPERATIONAL."""
        store = self.node.data_store
        for index in list(store):
            if reset_all or 0x1000 <= index <= 0x1FFF:
                del store[index]
        self._pdos.clear()
        self._pdos.reload_pending = False
        self._consumer.reset()
        if reset_all:
            self.state = DriveState.FAULT if self._fault_active else DriveState.SWITCH_ON_DISABLED
            self.demand_counts_s = 0.0
            self.target_counts_s = 0
            self.controlword = 0
            self.mode = 0
        self._producer.start(self.t_s, self._od_int(OD_PRODUCER_HEARTBEAT))
        self.network.send_message(COB_HEARTBEAT + self.mount.node_id, bytes((0,)))  # boot-up
        self._nmt_untyped.on_command(COB_NMT, bytearray((NMT_ENTER_PRE_OPERATIONAL, self.mount.node_id)), self.t_s)
        self._collect()

    # --- frames out ------------------------------------------------------------------------
    def _collect(self) -> None:
        """Move what canopen sent (SDO answers, EMCY, TPDOs, boot-up) into the frame list."""
        if self._pdos.reload_pending:
            self._pdos.load()
        out = self.network.outbox
        if not out:
            return
        for can_id, data in out:
            self._frames.append((can_id, data, can_id in self._pdos.feedback_ids))
        out.clear()

    def take_frames(self, until_s: float) -> list[tuple[int, bytes, bool]]:
        """Every frame the drive sends up to until_s [s]: (can id, data, carries feedback)."""
        for _ in range(self._producer.take_due(until_s)):
            self._frames.append((COB_HEARTBEAT + self.mount.node_id, bytes((self._nmt_code(),)), False))
        frames, self._frames = self._frames, []
        return frames
