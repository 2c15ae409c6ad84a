"""The shared drive base (drivers.common): scaling, the counter unwrapper, the enable latch, the first status.

Expected values are written out from the definitions (2π per wheel turn, modular arithmetic on
the register width), not computed with the code under test.
"""

from __future__ import annotations

import math
import uuid

import can
import pytest

from drivers.base import DriveStatus, WheelDrive
from drivers.can_port import CanPort
from drivers.cia402 import Cia402Drive
from drivers.common import STATUS_BEFORE_CONTACT, CounterUnwrapper, EnableLatch, WheelScaling
from drivers.odrive import OdriveAxis
from drivers.roboclaw import InProcessTransport, RoboclawMotor, RoboclawPort

TWO_PI = 2.0 * math.pi


# ------------------------------------------------------------------------------ WheelScaling
def test_motor_turns_scale_to_wheel_rad_through_the_gear_and_back() -> None:
    s = WheelScaling("right", 10.0, 1)
    assert s.to_wheel(10.0) == pytest.approx(TWO_PI)  # ten motor turns = one wheel turn
    assert s.to_wheel(-2.5) == pytest.approx(-TWO_PI / 4)  # also speeds: rev/s -> rad/s
    assert s.to_motor(TWO_PI) == pytest.approx(10.0)
    assert s.to_motor(s.to_wheel(3.75)) == pytest.approx(3.75, rel=1e-15)


def test_encoder_counts_scale_to_wheel_rad_and_a_mirrored_wheel_flips_the_sign() -> None:
    s = WheelScaling("left", 2.0, -1, counts_per_rev=4096)
    assert s.to_wheel(8192) == pytest.approx(-TWO_PI)  # 4096 counts * gear 2 = one wheel turn, backwards
    assert s.to_wheel(-2048) == pytest.approx(TWO_PI / 4)
    assert s.to_motor(TWO_PI) == pytest.approx(-8192.0)
    assert round(s.to_motor(-math.pi)) == 4096


@pytest.mark.parametrize("reciprocal", [None, "to_wheel", "to_motor"])
def test_each_factor_order_keeps_the_drivers_historic_bits(reciprocal: str | None) -> None:
    cpr, gear, direction = 4096, 13.7, -1
    s = WheelScaling("right", gear, direction, counts_per_rev=cpr, reciprocal=reciprocal)  # type: ignore[arg-type]
    direct_rad_per_count = 2.0 * math.pi * direction / (cpr * gear)  # the CiA 402 driver's formula
    direct_counts_per_rad = cpr * gear * direction / (2.0 * math.pi)  # the RoboClaw driver's formula
    if reciprocal == "to_motor":
        assert (s.rad_per_unit, s.units_per_rad) == (direct_rad_per_count, 1.0 / direct_rad_per_count)
    elif reciprocal == "to_wheel":
        assert (s.rad_per_unit, s.units_per_rad) == (1.0 / direct_counts_per_rad, direct_counts_per_rad)
    else:
        assert (s.rad_per_unit, s.units_per_rad) == (direct_rad_per_count, direct_counts_per_rad)
    assert s.rad_per_unit * s.units_per_rad == pytest.approx(1.0, rel=1e-15)


def test_motor_turns_use_the_odrive_formulas_bit_for_bit() -> None:
    s = WheelScaling("right", 7.3, -1)
    assert s.rad_per_unit == 2.0 * math.pi * -1 / 7.3
    assert s.units_per_rad == 7.3 * -1 / (2.0 * math.pi)
    assert (s.gear_ratio, s.direction, s.counts_per_rev) == (7.3, -1, None)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gear_ratio": 0.0}, "right: gear_ratio must be finite and > 0, got 0.0"),
        ({"gear_ratio": -3.0}, "right: gear_ratio must be finite and > 0, got -3.0"),
        ({"gear_ratio": math.inf}, "right: gear_ratio must be finite and > 0, got inf"),
        ({"gear_ratio": math.nan}, "right: gear_ratio must be finite and > 0, got nan"),
        ({"direction": 0}, "right: direction must be +1 or -1, got 0"),
        ({"direction": 2}, "right: direction must be +1 or -1, got 2"),
        ({"counts_per_rev": 0}, "right: counts_per_rev must be >= 1, got 0"),
        # several bad at once: counts_per_rev first, then gear_ratio, then direction (the drivers' order)
        ({"counts_per_rev": 0, "gear_ratio": 0.0, "direction": 0}, "right: counts_per_rev must be >= 1, got 0"),
        ({"gear_ratio": 0.0, "direction": 0}, "right: gear_ratio must be finite and > 0, got 0.0"),
    ],
)
def test_bad_scaling_arguments_are_refused_naming_the_drive(kwargs: dict[str, float], message: str) -> None:
    args: dict[str, float] = {"gear_ratio": 1.0, "direction": 1} | kwargs
    counts = args.pop("counts_per_rev", None)
    with pytest.raises(ValueError) as info:
        WheelScaling("right", args["gear_ratio"], int(args["direction"]),
                     counts_per_rev=None if counts is None else int(counts))
    assert str(info.value) == message


def test_the_drivers_refuse_a_bad_gear_with_the_shared_text() -> None:
    bus = can.Bus(interface="virtual", channel=f"test-common-{uuid.uuid4().hex}")
    port = CanPort(bus)
    try:
        with pytest.raises(ValueError, match=r"^left: gear_ratio must be finite and > 0, got -1.0$"):
            OdriveAxis("left", port, 1, gear_ratio=-1.0)
        with pytest.raises(ValueError, match=r"^left: direction must be \+1 or -1, got 3$"):
            Cia402Drive("left", port, 2, direction=3)
    finally:
        port.close()
    rc_port = RoboclawPort(InProcessTransport(lambda request: b"", 115200), 115200, threaded=False)
    with pytest.raises(ValueError, match=r"^left: counts_per_rev must be >= 1, got 0$"):
        RoboclawMotor("left", rc_port, 0x80, "M1", counts_per_rev=0)
    rc_port.close()


# ------------------------------------------------------------------------------ CounterUnwrapper
def test_the_first_reading_is_taken_as_is() -> None:
    u = CounterUnwrapper(32)
    assert not u.started
    assert u.update(0xDEADBEEF) == 0xDEADBEEF
    assert u.started
    assert (u.wraps, u.last_wrap) == (0, 0)


def test_an_unsigned_counter_unwraps_forward_through_the_top() -> None:
    u = CounterUnwrapper(32)
    u.update(0xFFFF_FF00)
    assert u.update(0x0000_0100) == 0x1_0000_0100  # +0x200 across 2**32
    assert (u.wraps, u.last_wrap) == (1, 1)
    assert u.update(0x0000_0180) == 0x1_0000_0180  # no wrap this step
    assert u.last_wrap == 0


def test_an_unsigned_counter_unwraps_backward_through_zero() -> None:
    u = CounterUnwrapper(32)
    u.update(0x10)
    assert u.update(0xFFFF_FFF0) == -0x10  # -0x20 across 0
    assert (u.wraps, u.last_wrap) == (1, -1)


def test_a_signed_counter_unwraps_across_its_ends_in_both_directions() -> None:
    u = CounterUnwrapper(32, signed=True)
    i32_max, i32_min = (1 << 31) - 1, -(1 << 31)
    u.update(i32_max - 5)
    assert u.update(i32_min + 4) == i32_max + 5  # +10 through the top of the i32 range
    assert u.last_wrap == 1
    assert u.update(i32_max - 1) == i32_max - 1  # -6 back through it
    assert u.last_wrap == -1
    assert u.wraps == 2
    near_zero = CounterUnwrapper(32, signed=True)
    near_zero.update(-3)
    assert near_zero.update(3) == 3  # crossing zero is no wrap for a signed register
    assert (near_zero.wraps, near_zero.last_wrap) == (0, 0)


def test_signed_and_unsigned_views_of_the_same_register_give_the_same_steps() -> None:
    readings = [0x7FFF_FFF0, 0x8000_0010, 0xFFFF_FFF0, 0x0000_0020, 0x7FFF_FFFF, 0x8000_0000]
    unsigned, signed = CounterUnwrapper(32), CounterUnwrapper(32, signed=True)
    first_u, first_s = unsigned.update(readings[0]), signed.update(readings[0])
    for raw in readings[1:]:
        as_i32 = raw - (1 << 32) if raw >= 1 << 31 else raw
        assert unsigned.update(raw) - first_u == signed.update(as_i32) - first_s


def test_large_counts_accumulate_over_many_wraps_both_ways() -> None:
    u = CounterUnwrapper(32)
    step = 0x4000_0000  # a quarter of the register per reading (below the 2**31 limit)
    raw = 0
    u.update(raw)
    for _ in range(40):  # 10 full turns of the register forward
        raw = (raw + step) & 0xFFFF_FFFF
        total = u.update(raw)
    assert total == 40 * step == 10 * 2**32
    assert u.wraps == 10
    for _ in range(100):  # 25 turns back: 15 turns below the start
        raw = (raw - step) & 0xFFFF_FFFF
        total = u.update(raw)
    assert total == -15 * 2**32
    assert u.wraps == 10 + 25


def test_a_reading_outside_the_register_range_is_reduced_to_it() -> None:
    u = CounterUnwrapper(16)
    u.update(0xFFFE)
    assert u.update(0x1_0003) == 0x1_0003  # 0x0003 after reduction: +5 across 2**16
    assert u.wraps == 1


def test_a_counter_needs_two_bits() -> None:
    with pytest.raises(ValueError, match="at least 2 bits"):
        CounterUnwrapper(1)


# ------------------------------------------------------------------------------ EnableLatch
def test_a_request_arms_on_the_first_ok_report_and_a_bad_report_drops_it() -> None:
    latch = EnableLatch()
    assert (latch.requested, latch.armed) == (False, False)
    assert latch.update(True) is False  # nothing requested: an ok report does not arm
    assert not latch.armed
    latch.request()
    assert (latch.requested, latch.armed) == (True, False)
    assert latch.update(False) is False  # not ok while arming: keeps waiting
    assert latch.requested
    assert latch.update(True) is False
    assert latch.armed
    assert latch.update(True) is False  # stays armed
    assert latch.update(False) is True  # fell out: dropped, and says so
    assert (latch.requested, latch.armed) == (False, False)
    assert latch.update(True) is False  # does not come back by itself
    assert not latch.armed


def test_may_arm_holds_arming_without_dropping_an_armed_drive() -> None:
    latch = EnableLatch()
    latch.request()
    assert latch.update(True, may_arm=False) is False
    assert (latch.requested, latch.armed) == (True, False)
    latch.update(True)
    assert latch.armed
    assert latch.update(True, may_arm=False) is False  # may_arm only gates arming
    assert latch.armed


def test_drop_and_a_new_request_both_disarm() -> None:
    latch = EnableLatch()
    latch.request()
    latch.update(True)
    latch.request()  # re-arming (reset) starts over: not armed until confirmed again
    assert (latch.requested, latch.armed) == (True, False)
    latch.update(True)
    latch.drop()
    assert (latch.requested, latch.armed) == (False, False)


# ------------------------------------------------------------------------------ status before contact
def test_the_status_before_contact_is_unarmed_unknown_and_never_heard() -> None:
    st = STATUS_BEFORE_CONTACT
    assert (st.armed, st.state, st.error_code, st.error_text, st.alive_stamp_s) == (False, "UNKNOWN", 0, "", None)
    assert isinstance(st, DriveStatus)


def test_every_drive_reports_the_status_before_contact_until_it_hears_from_the_hardware() -> None:
    bus = can.Bus(interface="virtual", channel=f"test-common-{uuid.uuid4().hex}")
    port = CanPort(bus)
    rc_port = RoboclawPort(InProcessTransport(lambda request: b"", 115200), 115200, threaded=False)
    try:
        drives: list[WheelDrive] = [OdriveAxis("right", port, 1), Cia402Drive("left", port, 2),
                  RoboclawMotor("right", rc_port, 0x80, "M1", counts_per_rev=2048)]
        for drive in drives:
            assert drive.status() == STATUS_BEFORE_CONTACT
            assert drive.feedback() is None
        rc_port.poll(0.0)  # a controller that never answers: still nothing heard
        assert drives[2].status() == STATUS_BEFORE_CONTACT
    finally:
        port.close()
        rc_port.close()
