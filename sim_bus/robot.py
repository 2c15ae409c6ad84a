"""SimRobot: the plant and two emulated drives (ODrive or CiA 402, per wheel) on one python-can bus.

Lock-step use (deterministic: the same frames in give the same frames out)::

    sim_bus = can.Bus(interface="virtual", channel="wmr")   # the simulator's end
    robot = SimRobot(SimParams(), sim_bus)
    host = can.Bus(interface="virtual", channel="wmr")      # the daemon's own end
    for k in range(1, 6001):                                # 60 s at 100 Hz
        ... read host frames, send commands on host ...
        robot.advance_to(k * 0.01)

`advance_to(t_s)` first takes in every frame the devices received (bus.recv(0) until None)
and applies it at the current simulated time, then integrates the plant to t_s in steps no
longer than the encoder period, stopping at every instant something happens (a cyclic frame
is due, a delayed frame is released, a watchdog expires) and sending each cyclic frame with
the state at that instant, up to and including t_s. A host that reads right after
advance_to(t) therefore sees feedback sampled at t. Cyclic frames are due at k * period
(k = 0, 1, ...), so the first advance_to(0) sends the t = 0 heartbeat and estimates.
The bus is the caller's: SimRobot never shuts it down.

Drives: each wheel's axis is an emulated ODrive (`right_axis` / `left_axis` an `AxisMount`,
cyclic heartbeat and encoder frames at the periods here) or an emulated CiA 402 drive
(a `sim_bus.cia402.Cia402Mount`: it answers SDO requests, NMT, RPDOs and SYNC, and sends
its own heartbeat and EMCY frames). Frames of both kinds go through the same fault injection;
CiA 402 position/velocity are integers, so corrupt_mode "nan" breaks the length of those TPDOs.

Units: times s (simulated), wheel speeds rad/s, motor quantities rev and rev/s on the wire.
Thread safety: advance_to, set_pose and truth_pose take one lock, so a real-time runner thread
and readers on other threads can share a SimRobot.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import can

from sim_bus.cia402 import Cia402DriveSim, Cia402Mount
from sim_bus.delay_queue import DelayQueue
from sim_bus.device_frame import device_frame as _frame
from sim_bus.faults import WHEELS, FaultInjector, FaultParams
from sim_bus.ground import GroundParams
from sim_bus.odrive import ODRIVE_0_5_ERRORS, AxisErrorBits, AxisMount, AxisSettings, OdriveAxisSim
from sim_bus.odrive.axis06 import Odrive06Mount, OdriveAxis06Sim
from sim_bus.odrive.measurements import ElectricalModel
from sim_bus.plant import Plant, WheelParams
from sim_bus.pose_fixes import PoseFixParams, PoseFixSource, SimFix
from sim_bus.sampling import SampleFn, motor_sampler

log = logging.getLogger(__name__)

_EPS_S = 1e-9  # a frame due within this of "now" is due now (float rounding of k * period)
_LOG_INTERVAL_S = 5.0
_ODRIVE_NAN_ESTIMATES = OdriveAxisSim.encoder_payload(math.nan, math.nan)
@dataclass(frozen=True, slots=True)
class SimParams:
    """Everything SimRobot needs, as plain values (the CLI maps the config onto this)."""

    right_wheel: WheelParams = field(default_factory=WheelParams)
    left_wheel: WheelParams = field(default_factory=WheelParams)
    track_half_width_m: float = 0.32
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x_m, y_m, theta_rad
    right_axis: AxisMount | Cia402Mount = field(default_factory=lambda: AxisMount(node_id=0, direction=1))
    left_axis: AxisMount | Cia402Mount = field(default_factory=lambda: AxisMount(node_id=1, direction=-1))
    heartbeat_period_s: float = 0.1
    encoder_period_s: float = 0.01
    watchdog_timeout_s: float = 0.5  # 0 disables
    vel_ramp_rate_rev_s2: float = 1.0  # VEL_RAMP input mode rate [motor rev/s²]
    vel_limit_rev_s: float = math.inf  # initial velocity limit [motor rev/s] until Set_Limits
    bus_voltage_v: float = 24.0  # the ODrives' DC bus [V], as Get_Bus_Voltage_Current reports it
    error_bits: AxisErrorBits = ODRIVE_0_5_ERRORS
    faults: FaultParams = field(default_factory=FaultParams)
    ground: GroundParams = field(default_factory=GroundParams)  # slip noise and slip events
    pose_fixes: PoseFixParams | None = None  # a simulated external pose reference (take_fixes)

    def wheel(self, name: str) -> WheelParams:
        return self.right_wheel if name == "right" else self.left_wheel

    def axis(self, name: str) -> AxisMount | Cia402Mount:
        return self.right_axis if name == "right" else self.left_axis


def _check_params(p: SimParams) -> None:
    for name in WHEELS:
        wheel, mount = p.wheel(name), p.axis(name)
        if not math.isclose(wheel.gear_ratio, mount.gear_ratio, rel_tol=1e-12):
            raise ValueError(
                f"{name}: wheel gear_ratio {wheel.gear_ratio} differs from axis gear_ratio "
                f"{mount.gear_ratio}; they are the same physical gear"
            )
    if p.right_axis.node_id == p.left_axis.node_id:
        raise ValueError(f"right and left axes share node_id {p.right_axis.node_id}")
    for key in ("heartbeat_period_s", "encoder_period_s"):
        value = getattr(p, key)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{key} must be > 0, got {value}")
    if not (math.isfinite(p.watchdog_timeout_s) and p.watchdog_timeout_s >= 0.0):
        raise ValueError(f"watchdog_timeout_s must be >= 0, got {p.watchdog_timeout_s}")


class SimRobot:
    """The simulated robot: plant + emulated axes "right" and "left" on `bus`."""

    def __init__(self, params: SimParams, bus: can.BusABC, faults: FaultInjector | None = None) -> None:
        _check_params(params)
        self.params = params
        self.bus = bus
        self.faults = faults if faults is not None else FaultInjector(params.faults)
        self.plant = Plant(params.right_wheel, params.left_wheel, params.track_half_width_m, params.start_pose,
                           params.ground)
        self._fixes = PoseFixSource(params.pose_fixes) if params.pose_fixes is not None else None
        if self._fixes is not None:
            self._fixes.observe(0.0, self.plant.pose)
        settings = AxisSettings(
            watchdog_timeout_s=params.watchdog_timeout_s,
            vel_ramp_rate_rev_s2=params.vel_ramp_rate_rev_s2,
            vel_limit_rev_s=params.vel_limit_rev_s,
            error_bits=params.error_bits,
            electrical=ElectricalModel(bus_voltage_v=params.bus_voltage_v),
        )
        self._wheels = {name: self.plant.wheel(name) for name in WHEELS}
        # What each drive reads of its wheel: (motor position [rev], gear applied; wheel speed [rad/s]).
        self._samplers: dict[str, SampleFn] = {name: motor_sampler(self.plant, name) for name in WHEELS}
        self.axes: dict[str, OdriveAxisSim | OdriveAxis06Sim | Cia402DriveSim] = {}
        for name in WHEELS:
            mount = params.axis(name)
            if isinstance(mount, Cia402Mount):
                self.axes[name] = Cia402DriveSim(name, mount, self._samplers[name])
            elif isinstance(mount, Odrive06Mount):
                self.axes[name] = OdriveAxis06Sim(name, mount, settings)
            else:
                self.axes[name] = OdriveAxisSim(name, mount, settings)
        self._odrive_axes = {n: a for n, a in self.axes.items() if isinstance(a, OdriveAxisSim | OdriveAxis06Sim)}
        for name, odrive_axis in self._odrive_axes.items():
            odrive_axis.sample = self._samplers[name]  # read when a measurement (Get_Iq...) is requested
        self._replies_due = False  # a request reached a 0.5 axis: take its replies at the next emission
        self._cia402_axes = {n: a for n, a in self.axes.items() if isinstance(a, Cia402DriveSim)}
        self._by_node = {axis.mount.node_id: axis for axis in self._odrive_axes.values()}
        self._right, self._left = self.axes["right"], self.axes["left"]
        self._axis_list = tuple(self.axes.items())
        self._faults_in_force = False  # some axis holds an injected error (see _sync_faults)
        self._t_s = 0.0
        # The ODrive axes' next heartbeat and encoder frame: k, due at k * period (k = 0, 1, ...),
        # and the earlier of the two due times [s] (inf without ODrive axes).
        self._hb_k = 0
        self._enc_k = 0
        self._cyclic_next_s = 0.0 if self._odrive_axes else math.inf
        self._odrive_list = tuple(self._odrive_axes.values())
        self._has_odrive06 = any(isinstance(a, OdriveAxis06Sim) for a in self._odrive_list)  # replies to take
        # What _emit_odrive walks for every cyclic frame: (wheel, axis, its sampler, 0.6 replies to take).
        self._odrive_emitters = tuple((name, axis, self._samplers[name], isinstance(axis, OdriveAxis06Sim))
                                      for name, axis in self._odrive_axes.items())
        self._cia402_list = tuple(self._cia402_axes.values())
        # Frames the robot builds are handed over, not copied, where the bus allows it
        # (virtual_fast.FastVirtualBus.send_owned): the robot never touches a frame it sent.
        self._bus_send = getattr(bus, "send_owned", bus.send)
        self._pending: DelayQueue[can.Message] = DelayQueue()  # frames held by the delay_s fault
        self._lock = threading.RLock()
        self._last_log_s = -math.inf
        self._counters: dict[str, int] = {
            "rx_frames": 0,  # frames addressed to an axis and applied
            "rx_other": 0,  # frames for nobody here (other nodes, other clients)
            "rx_dropped": 0,
            "rx_stopped": 0,
            "rx_deaf": 0,
            "tx_frames": 0,
            "tx_dropped": 0,
            "tx_silenced": 0,
            "tx_stopped": 0,
            "tx_corrupted": 0,
            "tx_delayed": 0,
            "send_errors": 0,
        }

    # --- observation -------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Simulated time [s]."""
        return self._t_s

    @property
    def truth_pose(self) -> tuple[float, float, float]:
        """Ground-truth pose (x_m, y_m, theta_rad), theta unwrapped."""
        with self._lock:
            return self.plant.pose

    def set_pose(self, x_m: float, y_m: float, theta_rad: float) -> None:
        """Move the robot (ground truth) to a pose."""
        with self._lock:
            self.plant.set_pose(x_m, y_m, theta_rad)
            if self._fixes is not None:
                self._fixes.moved(self._t_s, self.plant.pose)

    @property
    def has_fix_source(self) -> bool:
        """A simulated pose reference is configured (`take_fixes` can return fixes)."""
        return self._fixes is not None

    def take_fixes(self) -> list[SimFix]:
        """The simulated pose fixes that have arrived by now (sim time), oldest arrival first; [] without a source."""
        with self._lock:
            return [] if self._fixes is None else self._fixes.take_due(self._t_s)

    def counters(self) -> dict[str, int]:
        """Robot counters plus each axis's, prefixed ("right.bad_length")."""
        with self._lock:
            out = dict(self._counters)
            for name, axis in self.axes.items():
                out.update({f"{name}.{k}": v for k, v in axis.counters.items()})
            return out

    def next_event_s(self) -> float:
        """When the robot next sends a frame or changes by itself [s] (for real-time pacing)."""
        with self._lock:
            return self._next_event_s()

    # --- stepping ------------------------------------------------------------------------------
    def advance(self, dt_s: float) -> None:
        """advance_to(t_s + dt_s)."""
        self.advance_to(self._t_s + dt_s)

    def advance_to(self, t_s: float) -> None:
        """Take in received frames, then simulate up to t_s [s], sending every frame due."""
        with self._lock:
            self._sync_faults()
            self._take_in()
            self._emit_due()
            max_step = self.params.encoder_period_s
            plant, right, left, fixes, faults = self.plant, self._right, self._left, self._fixes, self.faults
            while self._t_s < t_s:
                nxt = min(t_s, self._next_event_s(), self._t_s + max_step)
                if nxt > t_s - _EPS_S:
                    nxt = t_s  # no sliver step left over from rounding (0.29 + 0.01 < 0.3)
                elif nxt <= self._t_s:  # cannot happen (due events are > now + _EPS_S); never spin
                    nxt = min(t_s, self._t_s + max_step)
                plant.set_wheel_command(right.wheel_command_rad_s, left.wheel_command_rad_s)
                plant.step(nxt - self._t_s)
                self._t_s = nxt
                if fixes is not None:
                    fixes.observe(nxt, plant.pose)
                right.update(nxt)
                left.update(nxt)
                if not faults.quiet or self._faults_in_force:  # (_sync_faults' own first test, without its call)
                    self._sync_faults()
                self._emit_due()
            # Hold the command the axes give now until the next step.
            plant.set_wheel_command(right.wheel_command_rad_s, left.wheel_command_rad_s)

    def _next_event_s(self) -> float:
        nxt = self._cyclic_next_s
        for axis in self._odrive_list:
            watchdog_s = axis.next_event_s()
            if watchdog_s < nxt:
                nxt = watchdog_s
        for cia_axis in self._cia402_list:
            nxt = min(nxt, cia_axis.next_event_s())
        return min(nxt, self._pending.next_due_s()) if self._pending else nxt

    def _sync_faults(self) -> None:
        faults = self.faults
        if faults.quiet and not self._faults_in_force:
            return  # nothing injected or pending now nor before: nothing to (re)assert or lift
        for name in faults.take_reboots():
            axis = self.axes[name]
            axis.reboot(*self._samplers[name]())  # its position counter restarts where the wheel stands
            log.info("sim robot: %s drive rebooted at t = %.3f s", name, self._t_s)
        errored = faults.error
        if not errored and not self._faults_in_force:
            return  # nothing injected now nor before: nothing to (re)assert or lift
        for name, axis in self._axis_list:
            active = name in errored
            if active or axis.fault_active:
                axis.set_fault(active)
        self._faults_in_force = any(axis.fault_active for _, axis in self._axis_list)

    # --- frames in ---------------------------------------------------------------------------
    def _take_in(self) -> None:
        faults = self.faults
        counters = self._counters
        recv = self.bus.recv
        cia_axes = self._cia402_list
        by_node = self._by_node
        while True:
            try:
                msg = recv(0)
            except can.CanError as exc:
                self._log_rate_limited("receive failed: %s", exc)
                return
            if msg is None:
                return
            if msg.is_error_frame or msg.is_extended_id:
                counters["rx_other"] += 1
                continue
            can_id = msg.arbitration_id
            cia_targets = [a for a in cia_axes if a.accepts(can_id)] if cia_axes else None
            axis = None if cia_targets else by_node.get(can_id >> 5)
            if axis is None and not cia_targets:
                counters["rx_other"] += 1
                continue
            if not faults.quiet and self._refused_in(axis, faults):
                continue
            counters["rx_frames"] += 1
            data = bytes(msg.data)
            if cia_targets:
                for cia_axis in cia_targets:  # SYNC and NMT broadcasts reach every CiA 402 drive
                    cia_axis.handle_frame(can_id, data, self._t_s, is_remote_frame=msg.is_remote_frame)
            if axis is not None:
                if msg.is_remote_frame:
                    axis.handle_frame(can_id, data, self._t_s, is_remote_frame=True)
                    self._replies_due = True  # a request (Get_Iq...): its answer goes out now
                else:
                    axis.handle_frame(can_id, data, self._t_s)  # a standard data frame: the defaults

    def _refused_in(self, axis: OdriveAxisSim | OdriveAxis06Sim | None, faults: FaultInjector) -> bool:
        """True (and counted) if the faults in force keep this received frame from its device."""
        counters = self._counters
        if axis is not None and faults.is_deaf(axis.name):
            counters["rx_deaf"] += 1  # its receiver hears nothing: an enabled watchdog expires
            return True
        if faults.bus_stopped:
            counters["rx_stopped"] += 1
            return True
        if faults.drop_fraction > 0.0 and faults.should_drop():  # no draw without the fault
            counters["rx_dropped"] += 1
            return True
        return False

    # --- frames out --------------------------------------------------------------------------
    def _emit_due(self) -> None:
        limit = self._t_s + _EPS_S
        if limit >= self._cyclic_next_s or self._has_odrive06 or self._replies_due:
            self._emit_odrive(limit)
        if self._cia402_list:
            for name, cia_axis in self._cia402_axes.items():
                for can_id, data, is_feedback in cia_axis.take_frames(limit):
                    self._emit(name, can_id, data, is_encoder=is_feedback, nan_payload=None)
        if self._pending:
            for msg in self._pending.pop_due(limit):
                if self.faults.bus_stopped:
                    self._counters["tx_stopped"] += 1
                    continue
                self._send(msg)

    def _emit_odrive(self, limit: float) -> None:
        """The ODrive axes' frames due at or before `limit` [s], axis by axis: heartbeats, encoder
        estimates, then (0.6) the replies to requests. Every axis has the same two periods, so one
        count of each cyclic frame is due for all of them."""
        p = self.params
        hb_period_s, enc_period_s = p.heartbeat_period_s, p.encoder_period_s
        hb_k = hb_k0 = self._hb_k
        enc_k = enc_k0 = self._enc_k
        while hb_k * hb_period_s <= limit:
            hb_k += 1
        while enc_k * enc_period_s <= limit:
            enc_k += 1
        self._hb_k, self._enc_k = hb_k, enc_k
        self._cyclic_next_s = min(hb_k * hb_period_s, enc_k * enc_period_s)
        replies_due, self._replies_due = self._replies_due, False
        if self.faults.quiet:  # no fault in force: each frame straight onto the bus (what _emit does then)
            self._emit_odrive_quiet(hb_k - hb_k0, enc_k - enc_k0, replies_due)
            return
        emit = self._emit
        for name, axis, sample, is06 in self._odrive_emitters:
            for _ in range(hb_k - hb_k0):
                emit(name, axis.heartbeat_id, axis.heartbeat_payload(), is_encoder=False)
            for _ in range(enc_k - enc_k0):
                pos, vel = axis.encoder_estimates(*sample())
                emit(name, axis.encoder_id, axis.encoder_payload(pos, vel), is_encoder=True)
            if is06 or replies_due:
                for can_id, data in axis.take_replies():  # Get_Version, Get_Error, TxSdo, measurement answers
                    emit(name, can_id, data, is_encoder=False)

    def _emit_odrive_quiet(self, hb_n: int, enc_n: int, replies_due: bool) -> None:
        """_emit_odrive's frames without faults: the same frames in the same order, no fault checks."""
        send, t_s = self._send, self._t_s
        for _, axis, sample, is06 in self._odrive_emitters:
            for _ in range(hb_n):
                send(_frame(axis.heartbeat_id, axis.heartbeat_payload(), t_s))
            for _ in range(enc_n):
                send(_frame(axis.encoder_id, axis.encoder_frame_payload(*sample()), t_s))
            if is06 or replies_due:
                for can_id, data in axis.take_replies():
                    send(_frame(can_id, data, t_s))

    def _emit(self, wheel: str, arbitration_id: int, data: bytes, *, is_encoder: bool,
              nan_payload: bytes | None = _ODRIVE_NAN_ESTIMATES) -> None:
        """Send one device frame through the faults; nan_payload: what "nan" corruption sends
        (None: a frame one byte short, for devices whose feedback has no NaN)."""
        faults = self.faults
        if faults.quiet:  # no fault in force: every frame goes out as it is, at once
            self._send(_frame(arbitration_id, data, self._t_s))
            return
        if faults.bus_stopped:
            self._counters["tx_stopped"] += 1
            return
        # Without silence, drop or corruption in force every frame goes out as it is (tx_fate
        # would say "send" and draw no random number): skip asking.
        if faults.silence or faults.drop_fraction > 0.0 or faults.corrupt_fraction > 0.0:
            mode = faults.corrupt_mode
            fate = faults.tx_fate(silenced=faults.is_silenced(wheel), corruptible=mode == "length" or is_encoder)
            if fate != "send":
                self._counters[f"tx_{fate}"] += 1
            if fate in ("silenced", "dropped"):
                return
            if fate == "corrupted":
                # "length": one byte short (a wrong DLC); "nan": NaN estimates.
                data = data[:-1] if mode == "length" or nan_payload is None else nan_payload
        msg = _frame(arbitration_id, data, self._t_s)
        delay = faults.delay_s
        if delay > 0.0:
            self._counters["tx_delayed"] += 1
            self._pending.push(self._t_s + delay, msg)
            return
        self._send(msg)

    def _send(self, msg: can.Message) -> None:
        try:
            self._bus_send(msg)
        except can.CanError as exc:
            self._counters["send_errors"] += 1
            self._log_rate_limited("send failed: %s", exc)
            return
        self._counters["tx_frames"] += 1

    def _log_rate_limited(self, fmt: str, *args: object) -> None:
        now = time.monotonic()
        if now - self._last_log_s >= _LOG_INTERVAL_S:
            self._last_log_s = now
            log.warning("sim robot: " + fmt, *args)

    @property
    def wheel_states(self) -> Mapping[str, tuple[float, float]]:
        """Ground truth per wheel: (angle_rad, speed_rad_s) at the wheel."""
        with self._lock:
            return {n: (w.angle_rad, w.speed_rad_s) for n, w in self._wheels.items()}
