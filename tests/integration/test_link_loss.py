"""Link loss and recovery on python-can buses, in lock-step with the faults python-can really raises.

The daemon's bus sits behind a simulated adapter (sim_bus/can_adapter.py) that raises ENOBUFS,
"Transmit buffer full", ENETDOWN, ENODEV/ENXIO and BrokenPipeError, delivers bus-off,
error-passive and restarted error frames, and refuses to open while unplugged. Each fault
while tracking: FAULT naming the link and the error, zero from then on, the link rebuilt with
backoff, no non-zero setpoint before an explicit reset, then reset re-arms and a trajectory
drives again.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from tests.integration.link_rig import Rig, config, odrive_speeds
from wmr_drive.runtime.api import CommandError

Inject = Callable[[Rig], None]


def _enobufs(rig: Rig) -> None:
    assert rig.adapter is not None
    rig.adapter.enobufs(1)


def _tx_full(rig: Rig) -> None:
    assert rig.adapter is not None
    rig.adapter.tx_full(1)


def _broken_pipe(rig: Rig) -> None:
    assert rig.adapter is not None
    rig.adapter.broken_pipe()


def _netdown(rig: Rig) -> None:
    assert rig.adapter is not None
    rig.adapter.netdown()


def _unplug(rig: Rig) -> None:
    assert rig.adapter is not None
    rig.adapter.unplug()


def _bus_off(rig: Rig) -> None:
    assert rig.adapter is not None
    rig.adapter.error_frame("bus-off")


def _error_passive(rig: Rig) -> None:
    assert rig.adapter is not None
    rig.adapter.error_frame("error-passive")


def _netup(rig: Rig) -> None:
    assert rig.adapter is not None
    rig.adapter.netup()


def _replug(rig: Rig) -> None:
    assert rig.adapter is not None
    rig.adapter.replug()


def _nothing(rig: Rig) -> None:
    pass


# name, inject, clear (0.5 s later), what the fault names, cycles to detect (a send error shows
# in the cycle after the one whose write failed; a receive error or an error frame in its own)
FAULTS: list[tuple[str, Inject, Inject, str, int]] = [
    ("enobufs", _enobufs, _nothing, "No buffer space available [Error Code 105] (ENOBUFS)", 2),
    ("tx-full", _tx_full, _nothing, "Transmit buffer full (transmit queue full)", 2),
    ("broken-pipe", _broken_pipe, _nothing, "BrokenPipeError: [Errno 32] Broken pipe", 2),
    ("netdown", _netdown, _netup, "Error receiving: Network is down [Error Code 100] (ENETDOWN)", 1),
    ("unplugged", _unplug, _replug, "Error receiving: No such device [Error Code 19] (ENODEV)", 1),
    ("bus-off", _bus_off, _nothing, "bus-off (error frame CAN_ERR_BUSOFF)", 1),
    ("error-passive", _error_passive, _nothing, "error-passive, transmitter stalled", 1),
]


@pytest.mark.parametrize(("name", "inject", "clear", "names", "cycles"), FAULTS, ids=[f[0] for f in FAULTS])
def test_a_link_fault_while_tracking_faults_at_once_reconnects_and_re_arms_only_on_reset(
    name: str, inject: Inject, clear: Inject, names: str, cycles: int
) -> None:
    with Rig(config("sim")) as rig:
        rig.track()
        rig.run_until(2.0)
        assert rig.core.state == "TRACKING" and max(odrive_speeds(rig.sent, 1.9), default=0.0) > 0.05
        t_fault = rig.t_s
        inject(rig)
        rig.run_until(t_fault + 0.05, lambda: rig.core.state == "FAULT")
        t_detect = rig.t_s
        assert round((t_detect - t_fault) * 100) <= cycles, rig.log[-6:]
        fault = rig.core.fault or ""
        assert fault.startswith(f"link {rig.link().name} ") and names in fault, fault
        sample = rig.core.latest_sample()
        assert sample is not None and (sample.right_cmd_rad_s, sample.left_cmd_rad_s) == (0.0, 0.0)
        status = rig.core.status()
        assert status.link in ("lost", "reconnecting") and status.links[0]["error"] == rig.link().error

        rig.run_until(t_fault + 0.5)
        clear(rig)
        # Back at the next attempt: 0.2 s, 0.6 s, 1.4 s after the loss (backoff 0.2 s doubling).
        assert rig.run_until(t_fault + 1.6, lambda: rig.link().state == "connected"), rig.link()
        assert rig.core.state == "FAULT" and rig.core.status().link == "connected"
        rig.run_until(rig.t_s + 1.0)  # the link is back: still FAULT, zero only
        assert {s for t, s, _ in rig.log if t > t_detect} == {"FAULT"}
        t_reset = rig.t_s
        assert rig.reset() == {"ok": True, "state": "IDLE"}
        # Nothing but zero reached the drives from the fault to the reset (nothing queued went out later).
        assert all(v == 0.0 for v in odrive_speeds(rig.sent, t_fault + 0.011, t_reset)), name
        assert rig.link().losses == 1 and rig.link().reconnects == 1
        rig.track()
        rig.run_until(rig.t_s + 1.0)
        assert rig.core.state == "TRACKING" and max(odrive_speeds(rig.sent, t_reset + 0.5)) > 0.05


def test_a_reset_is_refused_while_the_link_is_down_and_names_it() -> None:
    with Rig(config("sim")) as rig:
        rig.track()
        rig.run_until(1.0)
        assert rig.adapter is not None
        rig.adapter.unplug()
        rig.run_until(1.5)
        with pytest.raises(CommandError, match=r"cannot reset: link CAN virtual \S+ reconnecting: rebuild: "
                                               r"OSError: \[Errno 19\] No such device \(ENODEV\)"):
            rig.reset()
        assert rig.core.state == "FAULT"


def test_the_link_is_rebuilt_with_backoff_from_0_2_s_doubling_to_2_s() -> None:
    with Rig(config("sim")) as rig:
        rig.run_until(1.0)
        assert rig.adapter is not None
        rig.adapter.unplug()
        t_loss = rig.t_s + 0.01  # the next cycle's receive finds the adapter gone
        rig.run_until(9.5)
        attempts = [round(t - t_loss, 2) for t, _ in rig.adapter.opens[1:]]
        assert attempts == [0.2, 0.6, 1.4, 3.0, 5.0, 7.0], attempts
        assert rig.link().state == "reconnecting"
        rig.adapter.replug()
        assert rig.run_until(12.0, lambda: rig.link().state == "connected")
        assert round(rig.adapter.opens[-1][0] - t_loss, 2) == 9.0  # the next due attempt: 2 s after the last
        assert rig.adapter.opens[-1][1]


def test_a_restarted_controller_never_resumes_motion_and_three_bus_offs_in_60_s_latch_a_fault() -> None:
    with Rig(config("sim")) as rig:
        assert rig.adapter is not None
        rig.track()
        rig.run_until(1.0)
        for k in range(3):
            rig.adapter.error_frame("bus-off")
            rig.run_until(rig.t_s + 0.3)
            rig.adapter.error_frame("restarted")  # on the rebuilt bus: the controller is back
            rig.run_until(rig.t_s + 0.7)
            assert rig.core.state == "FAULT" and rig.link().state == "connected"
            assert rig.link().bus_offs == k + 1 and rig.link().restarts == k + 1
            t_back = rig.t_s
            rig.run_until(t_back + 0.5)
            assert all(v == 0.0 for v in odrive_speeds(rig.sent, t_back - 0.7)), "motion after RESTARTED"
            if k < 2:
                assert rig.reset()["ok"]
                rig.track()
                rig.run_until(rig.t_s + 0.5)
                assert rig.core.state == "TRACKING"
        with pytest.raises(CommandError, match="3 bus-offs within 60 s; latched until the daemon is restarted"):
            rig.reset()
        rig.run_until(rig.t_s + 2.0)
        with pytest.raises(CommandError, match="latched until the daemon is restarted"):
            rig.reset()
        assert rig.core.state == "FAULT"
