"""The state machine's typed values: states, commands, and one cycle's inputs and outputs. Pure.

The runtime loop reads the drives into a `CycleInputs`, hands it with the commands taken from
its queue (`QueuedCommand`: a ticket the loop chose, and the typed command) to
`StateMachine.step`, and carries out the `CycleOutputs` in order: first `calls` (each on the
right drive, then the left), then `wheel_speeds_rad_s`, then the replies and the sample.

Units are in the names: seconds on the loop's clock (monotonic, or simulated time), wheel
speeds in rad/s, poses in m and rad.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Final, Protocol

from drivers.base import DriveStatus, LinkStatus, WheelFeedback
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization.fix import PoseFix
from wmr_drive.core.localization.params import LocalizationParams
from wmr_drive.core.samples import CycleSample
from wmr_drive.core.trajectories import MotionLimits, Trajectory

__all__ = [
    "ARMED_STATES",
    "STATES",
    "Accepted",
    "CmdVel",
    "Command",
    "CommandError",
    "CoreParams",
    "CycleInputs",
    "CycleOutputs",
    "DriveAction",
    "DriveCall",
    "EStop",
    "Pending",
    "PrebuiltTrajectory",
    "QueuedCommand",
    "Rejected",
    "Reply",
    "Reset",
    "SetPose",
    "StartTrajectory",
    "State",
    "Stop",
    "TrajectorySource",
    "WheelTest",
]


class State(StrEnum):
    """The daemon's states (docs/architecture.md, "States:"); a StrEnum, so `state == "FAULT"` holds."""

    STARTING = "STARTING"  # arming the drives
    IDLE = "IDLE"  # armed, standing still
    TRACKING = "TRACKING"  # following a trajectory (after its end, holding the final pose)
    TELEOP = "TELEOP"  # following cmd_vel
    FAULT = "FAULT"  # zero sent, drives IDLE, still reading and publishing; waits for reset
    ESTOP = "ESTOP"  # as FAULT, entered on an e-stop command
    STOPPING = "STOPPING"  # shutdown: zero and IDLE sent


ARMED_STATES = frozenset({State.IDLE, State.TRACKING, State.TELEOP})
STATES: tuple[str, ...] = tuple(s.value for s in State)


class CommandError(Exception):
    """A command was rejected; the message says what was wrong. A rejected command changes nothing."""


@dataclass(frozen=True, slots=True)
class CoreParams:
    """Plain values the core needs, taken from the config by the entry point."""

    rate_hz: float
    controller: str
    gains: Mapping[str, float]
    feedforward: bool | None  # None: the controller's default
    compensator: str
    wheel_speed_limit_rad_s: float
    wheel_accel_limit_rad_s2: float
    linear_speed_limit_m_s: float
    angular_speed_limit_rad_s: float
    feedback_timeout_s: float
    heartbeat_timeout_s: float
    cmd_vel_timeout_s: float  # 0 disables the teleop timeout
    arm_timeout_s: float
    loop_stall_timeout_s: float = 0.2  # a gap between cycles longer than this faults (supervisor was blind)
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    linear_accel_limit_m_s2: float = 0.5  # reference acceleration along the path (profiles, stop)
    localization: LocalizationParams | None = None  # None: no fixes, the controller tracks odometry


# ---------------------------------------------------------------------------- commands
class TrajectorySource(Protocol):
    """Something that builds a trajectory from the current pose and speed (a parsed spec, or a
    prebuilt one): start_pose (x_m, y_m, theta_rad), the motion limits of its speed profile, and the
    robot's speed now (start_v_m_s, start_omega_rad_s), so that the reference starts without a step."""

    def build(self, start_pose: tuple[float, float, float], limits: MotionLimits,
              start_v_m_s: float, start_omega_rad_s: float) -> Trajectory: ...


@dataclass(frozen=True, slots=True)
class PrebuiltTrajectory:
    """A trajectory built off the control thread; build() hands it over unchanged."""

    trajectory: Trajectory

    def build(self, start_pose: tuple[float, float, float], limits: MotionLimits,
              start_v_m_s: float, start_omega_rad_s: float) -> Trajectory:
        return self.trajectory


@dataclass(frozen=True, slots=True)
class StartTrajectory:
    """Track the trajectory built from the pose at the cycle that applies it (queued during STARTING)."""

    source: TrajectorySource


@dataclass(frozen=True, slots=True)
class Stop:
    """Decelerate to rest at the motion limits along the path being followed (TRACKING) or along
    the current arc (TELEOP), then IDLE; also drops a trajectory queued during start-up."""


@dataclass(frozen=True, slots=True)
class EStop:
    """Zero now, drives IDLE, state ESTOP until reset."""


@dataclass(frozen=True, slots=True)
class Reset:
    """Leave FAULT/ESTOP by re-arming, once the cause is gone; answered when arming ends."""


@dataclass(frozen=True, slots=True)
class SetPose:
    """Set the odometry pose [m, m, rad] (refused while TRACKING, TELEOP or STARTING)."""

    x_m: float
    y_m: float
    theta_rad: float


@dataclass(frozen=True, slots=True)
class CmdVel:
    """A teleop setpoint [m/s, rad/s], stamped on arrival [s, loop clock] for the cmd_vel timeout."""

    v_m_s: float
    omega_rad_s: float
    stamp_s: float

    def wheel_speeds(self, geometry: DiffDriveGeometry) -> tuple[float, float]:
        """The wheel speeds (right, left) [rad/s] the limiter is asked for."""
        return geometry.inverse(self.v_m_s, self.omega_rad_s)


# A wheel test turns one wheel at a time, slowly: at most this rim speed [m/s] (commissioning).
WHEEL_TEST_MAX_RIM_SPEED_M_S: Final = 0.15


@dataclass(frozen=True, slots=True)
class WheelTest:
    """Per-wheel target speeds [rad/s] (commissioning: one wheel turning, the other held at zero),
    stamped on arrival [s, loop clock]. Applied as a teleop setpoint (state TELEOP): through the
    limiter, under every safety check, ended by the cmd_vel timeout; a stop ramps both to zero."""

    right_rad_s: float
    left_rad_s: float
    stamp_s: float

    def wheel_speeds(self, geometry: DiffDriveGeometry) -> tuple[float, float]:
        return self.right_rad_s, self.left_rad_s


Command = StartTrajectory | Stop | EStop | Reset | SetPose | CmdVel | WheelTest
# The commands' names in replies and logs (a table, not ClassVars: mypyc's dataclasses, `make
# fast`, take a ClassVar for a field).
COMMAND_NAMES: Final[dict[type, str]] = {
    StartTrajectory: "trajectory", Stop: "stop", EStop: "estop", Reset: "reset", SetPose: "pose",
    CmdVel: "cmd_vel", WheelTest: "wheel_test",
}


@dataclass(frozen=True, slots=True)
class QueuedCommand:
    """A command with the ticket the loop gave it; replies name the ticket."""

    ticket: int
    command: Command


# ---------------------------------------------------------------------------- replies
@dataclass(frozen=True, slots=True)
class Accepted:
    """Applied; `data` is the JSON-able reply."""

    data: dict[str, Any]


@dataclass(frozen=True, slots=True)
class Rejected:
    """Not applied (or, for a pending reset, arming failed); `reason` names why."""

    reason: str


@dataclass(frozen=True, slots=True)
class Pending:
    """Answered later, by a step that names the same ticket (a reset: when arming ends)."""


Reply = Accepted | Rejected | Pending


# ---------------------------------------------------------------------------- one cycle
class DriveAction(StrEnum):
    """What the loop does to both drives (right, then left), in the order the step lists them."""

    REQUEST_ENABLE = "request_enable"
    FORGET_COMMANDS = "forget_commands"  # drop commands queued but not yet sent
    ZERO = "zero"  # set_wheel_speed(0)
    DISABLE = "disable"


@dataclass(frozen=True, slots=True)
class DriveCall:
    """One drive action; `ticket` names the reset that asked for it (a drive raising fails that reset)."""

    action: DriveAction
    ticket: int | None = None


@dataclass(init=False, slots=True)
class CycleInputs:
    """What the loop read this cycle: feedback and status are each drive's latest.

    Read-only by convention, not frozen: one is built every cycle, and a frozen dataclass
    sets each field through object.__setattr__ (about four times the cost of this one, 2 µs).
    """

    now_s: float
    gap_s: float | None  # since the previous cycle's now_s; None on the first cycle
    right_feedback: WheelFeedback | None
    left_feedback: WheelFeedback | None
    right_status: DriveStatus
    left_status: DriveStatus
    shutdown: bool = False
    fixes: tuple[PoseFix, ...] = ()  # pose fixes taken from the queue this cycle (localization)
    links: tuple[LinkStatus, ...] = ()  # every port's link, in the loop's port order

    def __init__(self, now_s: float, gap_s: float | None, right_feedback: WheelFeedback | None,
                 left_feedback: WheelFeedback | None, right_status: DriveStatus, left_status: DriveStatus,
                 shutdown: bool = False, fixes: tuple[PoseFix, ...] = (), links: tuple[LinkStatus, ...] = ()) -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        self.now_s = now_s
        self.gap_s = gap_s
        self.right_feedback = right_feedback
        self.left_feedback = left_feedback
        self.right_status = right_status
        self.left_status = left_status
        self.shutdown = shutdown
        self.fixes = fixes
        self.links = links


@dataclass(init=False, slots=True)
class CycleOutputs:
    """What the loop must do, in order: `calls`, then `wheel_speeds_rad_s`, then answer and publish."""

    calls: list[DriveCall] = field(default_factory=list)
    wheel_speeds_rad_s: tuple[float, float] | None = None  # (right, left); None: send none this cycle
    replies: list[tuple[int, Reply]] = field(default_factory=list)  # (ticket, reply)
    sample: CycleSample = field(default_factory=CycleSample)  # seq and wall_time_s are the loop's
    state_changed: bool = False  # the state changed at least once in this step
    stopped: bool = False  # shutdown done: zero and disable are in `calls`

    def __init__(self, calls: list[DriveCall] | None = None,
                 wheel_speeds_rad_s: tuple[float, float] | None = None,
                 replies: list[tuple[int, Reply]] | None = None, sample: CycleSample | None = None,
                 state_changed: bool = False, stopped: bool = False) -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        self.calls = [] if calls is None else calls
        self.wheel_speeds_rad_s = wheel_speeds_rad_s
        self.replies = [] if replies is None else replies
        self.sample = CycleSample() if sample is None else sample
        self.state_changed = state_changed
        self.stopped = stopped
