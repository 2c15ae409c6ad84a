"""The supervisor's checks name the root cause first: a refusal, then a drive error, then liveness, then feedback."""

from __future__ import annotations

from drivers.base import DriveStatus, WheelFeedback
from wmr_drive.core.safety import SafetyLimits, arming_failure, drive_fault, refusal

LIMITS = SafetyLimits(feedback_timeout_s=0.05, heartbeat_timeout_s=0.3)
FRESH = WheelFeedback(angle_rad=0.0, speed_rad_s=0.0, stamp_s=9.99)
OK = DriveStatus(armed=True, state="OPERATION_ENABLED", error_code=0, error_text="", alive_stamp_s=9.99)
SILENT = DriveStatus(armed=False, state="UNKNOWN", error_code=0, error_text="", alive_stamp_s=None)
STALE = DriveStatus(armed=False, state="CONFIGURING", error_code=0, error_text="", alive_stamp_s=7.06)
EMCY = DriveStatus(armed=False, state="FAULT", error_code=0x2310, error_text="node 2: EMCY 0x2310", alive_stamp_s=9.99)
REFUSED = DriveStatus(armed=False, state="BRING_UP_FAILED", error_code=0x06040041,
                      error_text="node 1: bring-up failed: SDO abort 0x06040041 (object cannot be mapped to the PDO) "
                                 "on write 0x1A01:02 (TPDO2 entry 2)",
                      alive_stamp_s=7.06, refused=True)
NOW_S = 10.0


def test_refused_defaults_to_false_so_existing_drives_need_not_set_it() -> None:
    assert DriveStatus(armed=False, state="X", error_code=0, error_text="", alive_stamp_s=None).refused is False


def test_refusal_reports_only_a_definitive_refusal() -> None:
    assert refusal("right", REFUSED) == (
        "right drive: error 0x06040041 (node 1: bring-up failed: SDO abort 0x06040041 (object cannot be mapped "
        "to the PDO) on write 0x1A01:02 (TPDO2 entry 2)), state BRING_UP_FAILED")
    assert refusal("left", EMCY) is None
    assert refusal("left", OK) is None


def test_a_drive_error_is_named_before_its_missing_heartbeat() -> None:
    # The refused drive never started its heartbeat: 2.94 s old. The abort is what to fix.
    cause = drive_fault("right", NOW_S, REFUSED, LIMITS, armed_expected=True)
    assert cause is not None and cause.startswith("right drive: error 0x06040041")
    assert drive_fault("right", NOW_S, STALE, LIMITS, armed_expected=True) == (
        "right drive: heartbeat missing for 2.94 s (limit 0.30 s)")


def test_arming_failure_orders_refusal_then_error_then_liveness_then_feedback_across_both_wheels() -> None:
    assert arming_failure(NOW_S, [("right", None, SILENT), ("left", FRESH, REFUSED)], LIMITS) == refusal(
        "left", REFUSED)
    cause = arming_failure(NOW_S, [("right", None, STALE), ("left", FRESH, EMCY)], LIMITS)
    assert cause is not None and cause.startswith("left drive: error 0x00002310")
    assert arming_failure(NOW_S, [("right", FRESH, OK), ("left", None, SILENT)], LIMITS) == (
        "left drive: no heartbeat received")
    assert arming_failure(NOW_S, [("right", None, OK), ("left", FRESH, OK)], LIMITS) == (
        "right wheel: no feedback received")
    assert arming_failure(NOW_S, [("right", FRESH, OK), ("left", FRESH, OK)], LIMITS) is None
