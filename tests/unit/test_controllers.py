"""Controllers (docs/controllers.md §6): registry, hand-computed single steps, anti-windup, finiteness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_drive.core.controllers import CONTROLLER_NAMES, DEFAULT_GAINS, Controller, make_controller
from wmr_drive.core.controllers.proposed import ProposedController
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.limits import Limiter, measurement_fault
from wmr_drive.core.tracking import TrackingErrors
from wmr_drive.core.trajectories import Reference, hold_at
from wmr_drive.runtime.trajectory_specs import parse_trajectory

R, LA = 0.11, 0.32
GEO = DiffDriveGeometry(R, LA)
ORIGIN = (0.0, 0.0, 0.0)
LINE = parse_trajectory({"kind": "line", "end": [10, 10], "speed": 0.1}).build(ORIGIN)


def _step(ctrl: Controller, e_t: float, e_th: float, e_n: float = 0.0, ref: Reference | None = None,
          speeds: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:  # fmt: skip
    ref = ref or Reference(0.0, 0.0, 0.0, 0.0, 0.0)
    errors = TrackingErrors(e_t, e_n, math.hypot(e_t, e_n), e_th)
    return ctrl.update(0.01, ORIGIN, ref, errors, 0.0, 0.0, *speeds)


def test_registry_knows_the_four_laws_and_the_paper_defaults() -> None:
    assert set(CONTROLLER_NAMES) == {"conventional", "position_orientation", "proposed", "kanayama"}
    assert DEFAULT_GAINS["conventional"] == {"K": 90.0}
    assert DEFAULT_GAINS["position_orientation"] == {"Kp": 20.0, "Ko": 14.0}
    # The paper's Table VI, plus the cross-track gain of the repaired law (0 is the paper).
    assert DEFAULT_GAINS["proposed"] == {"Kp": 4.0, "Ko": 3.0, "K1": 1.0, "K2": 1.0, "K3": 1.0, "K4": 1.0, "Kn": 0.4}
    assert DEFAULT_GAINS["kanayama"] == {"Kx": 5.0, "Ky": 100.0, "Ktheta": 20.0}
    for name in CONTROLLER_NAMES:
        ctrl = make_controller(name, GEO, {})
        assert ctrl.name == name
        assert ctrl.gains == DEFAULT_GAINS[name]


def test_given_gains_override_only_their_symbols() -> None:
    ctrl = make_controller("position_orientation", GEO, {"Kp": 7})
    assert ctrl.gains == {"Kp": 7.0, "Ko": 14.0}


def test_unknown_controller_is_an_error_naming_it() -> None:
    with pytest.raises(ValueError, match="'pid'"):
        make_controller("pid", GEO, {})


@pytest.mark.parametrize(
    ("name", "gains", "match"),
    [
        ("conventional", {"Kp": 1.0}, "gains.Kp"),
        ("kanayama", {"Kq": 1.0}, "gains.Kq"),
        ("proposed", {"K4": math.nan}, "gains.K4"),
        ("position_orientation", {"Ko": -1.0}, "gains.Ko"),
    ],
)
def test_bad_gain_is_an_error_naming_the_symbol(name: str, gains: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_controller(name, GEO, gains)


def test_unknown_compensator_is_an_error() -> None:
    with pytest.raises(ValueError, match="compensator"):
        make_controller("proposed", GEO, {}, compensator="magic")


def test_conventional_law_is_k_times_both_errors() -> None:
    right, left = _step(make_controller("conventional", GEO, {}), e_t=0.01, e_th=0.1)
    # v = 90 * 0.01 = 0.9 m/s, omega = 90 * 0.1 = 9 rad/s; wheels (v +- l_a omega) / R.
    assert right == pytest.approx((0.9 + 0.32 * 9.0) / 0.11)  # 34.36 rad/s
    assert left == pytest.approx((0.9 - 0.32 * 9.0) / 0.11)  # -18.0 rad/s


def test_position_orientation_law_uses_kp_and_ko_and_optional_feedforward() -> None:
    ref = Reference(0.0, 0.0, 0.0, 0.1, 0.05)
    right, left = _step(make_controller("position_orientation", GEO, {}), 0.01, 0.1, ref=ref)
    # v = 20 * 0.01 = 0.2, omega = 14 * 0.1 = 1.4 (no ff: the reference velocity is ignored).
    assert right == pytest.approx((0.2 + 0.32 * 1.4) / 0.11)
    assert left == pytest.approx((0.2 - 0.32 * 1.4) / 0.11)
    right, left = _step(make_controller("position_orientation", GEO, {}, feedforward=True), 0.01, 0.1, ref=ref)
    # With ff: v = 0.2 + 0.1 = 0.3, omega = 1.4 + 0.05 = 1.45.
    assert right == pytest.approx((0.3 + 0.32 * 1.45) / 0.11)
    assert left == pytest.approx((0.3 - 0.32 * 1.45) / 0.11)


def test_kanayama_law_adds_cross_track_feedback_scaled_by_v_r() -> None:
    ref = Reference(0.0, 0.0, 0.0, 0.1, 0.02)
    right, left = _step(make_controller("kanayama", GEO, {}), e_t=0.01, e_th=0.2, e_n=0.03, ref=ref)
    v = 0.1 * math.cos(0.2) + 5.0 * 0.01  # v_r cos e_th + Kx e_t = 0.14801
    omega = 0.02 + 0.1 * (100.0 * 0.03 + 20.0 * math.sin(0.2))  # = 0.71734
    assert right == pytest.approx((v + 0.32 * omega) / 0.11)
    assert left == pytest.approx((v - 0.32 * omega) / 0.11)


def test_proposed_first_step_integrates_the_wheel_acceleration_once() -> None:
    ctrl = make_controller("proposed", GEO, {})
    ctrl.start(LINE, ORIGIN, 0.0, 0.0)
    ref = Reference(0.0, 0.0, 0.0, 0.0, 0.0)  # theta_d = theta_0: E_ref = 0
    right, left = _step(ctrl, e_t=0.01, e_th=0.1, ref=ref)
    # u_1 = (4 * 0.01 + 0.32 * 3 * 0.1) / 0.11 = 1.2364, u_2 = (0.04 - 0.096) / 0.11 = -0.5091;
    # E = 0 (no wheel travel), w^ = 0: w_cmd = u * dt.
    assert right == pytest.approx(0.01 * (0.04 + 0.096) / 0.11)
    assert left == pytest.approx(0.01 * (0.04 - 0.096) / 0.11)


def test_proposed_wheel_travel_pi_opposes_a_travel_difference() -> None:
    ctrl = ProposedController(GEO)
    ctrl.start(LINE, ORIGIN, 0.0, 0.0)
    errors = TrackingErrors(0.0, 0.0, 0.0, 0.0)
    ref = Reference(0.0, 0.0, 0.0, 0.0, 0.0)
    right, left = ctrl.update(0.01, ORIGIN, ref, errors, 1.0, 0.0, 0.0, 0.0)
    # d_1 - d_2 = 0.11 m, E_ref = 0: E = 0.11; int = 0.11 * 0.01; CVW3 = 0.11 + 0.0011 = 0.1111.
    assert ctrl.wheel_travel_error_m == pytest.approx((0.11, 0.0011))
    assert right == pytest.approx(-0.01 * 0.1111)  # alpha_1 = -CVW3: slow the wheel that ran ahead
    assert left == pytest.approx(+0.01 * 0.1111)


def test_proposed_reference_compensator_expects_the_travel_the_reference_turns() -> None:
    ctrl = ProposedController(GEO)
    ctrl.start(LINE, (0.0, 0.0, 0.0), 0.0, 0.0)
    turned = 0.5  # theta_d - theta_0 [rad]: E_ref = 2 l_a * 0.5 = 0.32 m
    phi = 0.32 / R  # right wheel forward by exactly E_ref
    ctrl.update(0.01, ORIGIN, Reference(0.0, 0.0, turned), TrackingErrors(), phi, 0.0, 0.0, 0.0)
    assert ctrl.wheel_travel_error_m[0] == pytest.approx(0.0, abs=1e-15)


def test_proposed_literal_compensator_scales_the_inner_wheel_by_eq_19() -> None:
    circle = parse_trajectory({"kind": "circle", "radius": 2.0, "speed": 0.1}).build(ORIGIN)
    ctrl = ProposedController(GEO, compensator="literal")
    ctrl.start(circle, ORIGIN, 0.0, 0.0)
    # A ccw arc of angle a: right (outer) wheel travels (D + l_a) a, left (inner) (D - l_a) a;
    # eq. 19 (1 + l_a/D) / (1 - l_a/D) on the left travel makes E = 0.
    a = 0.3
    ctrl.update(0.01, ORIGIN, Reference(), TrackingErrors(), 2.32 * a / R, 1.68 * a / R, 0.0, 0.0)
    assert ctrl.wheel_travel_error_m[0] == pytest.approx(0.0, abs=1e-12)


def test_proposed_literal_compensator_rejects_circles_tighter_than_the_track() -> None:
    circle = parse_trajectory({"kind": "circle", "radius": 0.3, "speed": 0.1}).build(ORIGIN)
    with pytest.raises(ValueError, match="track_half_width_m"):
        ProposedController(GEO, compensator="literal").start(circle, ORIGIN, 0.0, 0.0)


def test_proposed_continues_from_the_limited_command_after_notify_applied() -> None:
    ctrl = ProposedController(GEO)
    ctrl.start(LINE, ORIGIN, 0.0, 0.0)
    for _ in range(100):  # a large along-track error winds w_cmd up
        right, _left = _step(ctrl, e_t=1.0, e_th=0.0)
    assert right > 3.0  # ~ 100 * 0.01 * 4 / 0.11 = 3.6 rad/s (minus the K1 loop, w^ = 0 here)
    ctrl.notify_applied(0.5, 0.5)  # the limiter passed only 0.5 rad/s
    right, _left = _step(ctrl, e_t=1.0, e_th=0.0)
    # Next step starts from 0.5: 0.5 + dt * (u - K1 w^) with u = 4 / 0.11 and w^ = 0.
    assert right == pytest.approx(0.5 + 0.01 * 4.0 / 0.11)


def test_proposed_starts_from_the_measured_wheel_speeds() -> None:
    ctrl = ProposedController(GEO)
    ctrl.start(LINE, ORIGIN, 0.0, 0.0)
    right, left = _step(ctrl, 0.0, 0.0, speeds=(2.0, 1.0))
    # w_cmd seeded at (2, 1); alpha = -K1 w^ = (-2, -1): w = (2 - 0.02, 1 - 0.01).
    assert (right, left) == pytest.approx((1.98, 0.99))


@pytest.mark.parametrize("name", ["conventional", "position_orientation", "proposed", "kanayama"])
@pytest.mark.parametrize("feedforward", [False, True])
def test_every_controller_output_is_finite_for_random_finite_inputs(name: str, feedforward: bool) -> None:
    rng = np.random.default_rng(20240601)
    circle = parse_trajectory({"kind": "circle", "radius": 2.0, "speed": 0.1}).build(ORIGIN)
    for compensator in ("reference", "literal"):
        for trajectory in (LINE, circle, hold_at(ORIGIN)):
            ctrl = make_controller(name, GEO, {}, feedforward=feedforward, compensator=compensator)
            ctrl.start(trajectory, ORIGIN, 0.0, 0.0)
            for _ in range(300):
                big = 10.0 ** rng.uniform(-6, 6, size=12) * rng.choice([-1.0, 1.0], size=12)
                pose = (float(big[0]), float(big[1]), float(big[2]))
                ref = Reference(float(big[3]), float(big[4]), float(big[5]), float(big[6]), float(big[7]))
                errors = TrackingErrors(float(big[8]), float(big[9]), abs(float(big[8])), float(rng.uniform(-4, 4)))
                out = ctrl.update(float(10 ** rng.uniform(-4, 0)), pose, ref, errors, float(big[10]),
                                  float(big[11]), float(big[0]), float(big[1]))  # fmt: skip
                assert all(math.isfinite(w) for w in out), (name, out)
                if rng.random() < 0.5:
                    ctrl.notify_applied(*(float(x) for x in rng.uniform(-20, 20, size=2)))


@pytest.mark.parametrize("name", ["conventional", "position_orientation", "proposed", "kanayama"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("where", ["speed", "angle", "error", "pose"])
def test_a_non_finite_input_faults_in_the_limiter_and_never_becomes_a_command(
    name: str, bad: float, where: str
) -> None:
    ctrl = make_controller(name, GEO, {})
    ctrl.start(LINE, ORIGIN, 0.0, 0.0)
    limiter = Limiter(GEO, 20.0, 100.0, 1.5, 6.0)
    limiter.reset(5.0, 5.0)  # moving: the fault must zero at once, not ramp
    errors = TrackingErrors(bad if where == "error" else 0.1, 0.0, 0.1, 0.0)
    pose = (bad, 0.0, 0.0) if where == "pose" else ORIGIN
    angle = bad if where == "angle" else 0.0
    speed = bad if where == "speed" else 0.0
    raw = ctrl.update(0.01, pose, LINE.sample(1.0), errors, 0.0, angle, 0.0, speed)
    assert all(math.isnan(w) for w in raw)  # no infinite error is clamped into a full-speed command
    result = limiter.apply(*raw, 0.01)
    assert result.fault is not None and result.fault.startswith("non-finite wheel command")
    assert (result.right_rad_s, result.left_rad_s) == (0.0, 0.0)
    ctrl.notify_applied(result.right_rad_s, result.left_rad_s)
    # The bad cycle left no trace in the state: good inputs give finite commands again.
    again = ctrl.update(0.01, ORIGIN, LINE.sample(1.0), TrackingErrors(0.1, 0.0, 0.1, 0.0), 0.0, 0.0, 0.0, 0.0)
    assert all(math.isfinite(w) for w in again)


def test_measurement_fault_is_none_for_finite_values_and_names_each_field() -> None:
    assert measurement_fault(1.0, 2.0, 3.0, 4.0) is None
    assert measurement_fault(math.nan, 0, 0, 0) == "right_angle_rad: non-finite measurement nan"
    assert measurement_fault(0, math.inf, 0, 0) == "left_angle_rad: non-finite measurement inf"
    assert measurement_fault(0, 0, 0, -math.inf) == "left_speed_rad_s: non-finite measurement -inf"


def test_feedforward_is_on_by_default_for_proposed_only() -> None:
    assert make_controller("proposed", GEO).feedforward is True
    assert make_controller("proposed", GEO, feedforward=False).feedforward is False
    for name in ("conventional", "position_orientation", "kanayama"):
        assert make_controller(name, GEO).feedforward is False
        assert make_controller(name, GEO, feedforward=True).feedforward is True


def test_proposed_feedforward_adds_the_reference_wheel_speed_and_acceleration() -> None:
    ctrl = make_controller("proposed", GEO, {"Kn": 0.0})
    ctrl.start(LINE, ORIGIN, 0.0, 0.0)
    ref = Reference(0.0, 0.0, 0.0, 0.1, 0.05, 0.5, 0.2)  # v_r, omega_r, a_r, alpha_r
    right, left = _step(ctrl, 0.0, 0.0, ref=ref)
    # No error, w^ = 0, K1 = K2 = 1: alpha_i = K_i w_ff,i + accel_ff,i, integrated once.
    w_ff = ((0.1 + 0.32 * 0.05) / 0.11, (0.1 - 0.32 * 0.05) / 0.11)
    a_ff = ((0.5 + 0.32 * 0.2) / 0.11, (0.5 - 0.32 * 0.2) / 0.11)
    assert right == pytest.approx(0.01 * (w_ff[0] + a_ff[0]))
    assert left == pytest.approx(0.01 * (w_ff[1] + a_ff[1]))


def test_proposed_cross_track_term_steers_the_heading_toward_the_path() -> None:
    kn, e_n, v_r = 0.4, 0.05, 0.1
    ctrl = make_controller("proposed", GEO, {"Kn": kn}, feedforward=False)
    ctrl.start(LINE, ORIGIN, 0.0, 0.0)
    ref = Reference(0.0, 0.0, 0.0, v_r, 0.0)
    right, left = _step(ctrl, 0.0, 0.0, e_n=e_n, ref=ref)
    # delta = atan(Kn e_n v_r / (v_r^2 + V_F^2)), V_F = 0.02 m/s: the reference to the left
    # (e_n > 0) turns the heading target left by delta; the orientation term is Ko * delta and the
    # compensator's reference 2 l_a delta (E = -2 l_a delta: CVW3 = K3 E + K4 E dt).
    delta = math.atan(kn * e_n * v_r / (v_r**2 + 0.02**2))
    assert delta == pytest.approx(0.18999, abs=1e-5)  # 10.9 degrees for 5 cm at 0.1 m/s
    e = -2 * 0.32 * delta
    cvw3 = e + e * 0.01
    turn = 0.32 * 3.0 * delta / 0.11
    assert right == pytest.approx(0.01 * (turn - cvw3))
    assert left == pytest.approx(0.01 * (-turn + cvw3))
    assert right > 0 > left  # turn left, toward the path
    assert ctrl.wheel_travel_error_m[0] == pytest.approx(e)


@pytest.mark.parametrize("v_r", [0.0, -0.1])
def test_proposed_cross_track_term_vanishes_at_rest_and_reverses_when_backing(v_r: float) -> None:
    ctrl = make_controller("proposed", GEO, {}, feedforward=False)
    ctrl.start(LINE, ORIGIN, 0.0, 0.0)
    right, left = _step(ctrl, 0.0, 0.0, e_n=0.05, ref=Reference(0.0, 0.0, 0.0, v_r, 0.0))
    if v_r == 0.0:
        assert (right, left) == (0.0, 0.0)  # at rest a lateral error is not corrected
    else:
        assert right < 0 < left  # backing: the heading turns the other way to close e_n


def _paper_law(dt: float, e_t: float, e_th: float, phi: tuple[float, float], w_hat: tuple[float, float],
               state: list[float]) -> tuple[float, float]:
    """Eqs. 15-23 as printed (docs/controllers.md §6C, literal: E_ref = 0, C1 = C2 = 1), written out here."""
    kp, ko, k1, k2, k3, k4 = 4.0, 3.0, 1.0, 1.0, 1.0, 1.0
    u1 = (kp * e_t + LA * ko * e_th) / R
    u2 = (kp * e_t - LA * ko * e_th) / R
    e = R * phi[0] - R * phi[1]
    state[2] += e * dt  # int E dt
    cvw3 = k3 * e + k4 * state[2]
    state[0] += (u1 - cvw3 - k1 * w_hat[0]) * dt
    state[1] += (u2 + cvw3 - k2 * w_hat[1]) * dt
    return (state[0], state[1])


def test_literal_without_cross_track_and_feedforward_is_the_paper_law_exactly() -> None:
    rng = np.random.default_rng(16)
    ctrl = make_controller("proposed", GEO, {"Kn": 0.0}, feedforward=False, compensator="literal")
    ctrl.start(LINE, ORIGIN, 0.0, 0.0)
    state = [math.nan, math.nan, 0.0]  # w_cmd (right, left), int E dt
    for _ in range(500):
        e_t, e_n, e_th = rng.uniform(-0.5, 0.5, size=3)
        phi = (float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50)))
        w_hat = (float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5)))
        ref = Reference(*rng.uniform(-5, 5, size=3), *rng.uniform(-0.5, 0.5, size=4))  # ignored by this law
        got = ctrl.update(0.01, ORIGIN, ref, TrackingErrors(e_t, e_n, math.hypot(e_t, e_n), e_th),
                          phi[0], phi[1], w_hat[0], w_hat[1])
        if math.isnan(state[0]):  # docs/controllers.md §6C leaves w_cmd's start open: both start from w^
            state[0], state[1] = w_hat
        want = _paper_law(0.01, e_t, e_th, phi, w_hat, state)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
        ctrl.notify_applied(*got)
