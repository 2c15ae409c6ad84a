"""The plant's true track, random slip noise and timed slip events (sim_bus/ground.py)."""

from __future__ import annotations

import math
import statistics

import pytest

from sim_bus.ground import Ground, GroundParams, SlipEvent
from sim_bus.plant import Plant, WheelParams


def _spin(track_m: float, ground: GroundParams | None = None, seconds: float = 2.0) -> Plant:
    """Wheels at +-5 rad/s (on the spot) for `seconds` in 10 ms steps."""
    plant = Plant(WheelParams(), WheelParams(), track_m, ground=ground)
    plant.set_wheel_command(5.0, -5.0)
    for _ in range(round(seconds / 0.01)):
        plant.step(0.01)
    return plant


def test_the_plant_turns_by_its_own_track_not_the_believed_one() -> None:
    # Rim travel 0.11 m * 10 rad each way: heading = (d_r - d_l) / (2 l_a) for the plant's l_a.
    for track in (0.32, 0.3296):
        plant = _spin(track)
        assert plant.theta_rad == pytest.approx(2.0 * 0.11 * 10.0 / (2.0 * track), rel=1e-12)


def test_an_inactive_ground_leaves_the_plant_bit_for_bit_unchanged() -> None:
    def drive(ground: GroundParams | None) -> tuple[float, float, float]:
        plant = Plant(WheelParams(radius_m=0.09), WheelParams(), 0.32, ground=ground)
        for k in range(300):
            plant.set_wheel_command(1.0 + 0.01 * k, 0.9)
            plant.step(0.01 if k % 3 else 0.004)
        return plant.pose

    assert drive(GroundParams()) == drive(None)  # exact equality: the golden CSVs depend on it
    assert not GroundParams().active


def test_slip_noise_variance_grows_with_the_distance_rolled() -> None:
    k = 2.5e-5
    errors: dict[float, list[float]] = {1.0: [], 4.0: []}
    for seed in range(400):
        ground = Ground(GroundParams(slip_noise_m=k, seed=seed))
        for distance in errors:
            # 1 mm rim steps: the ground travel is the sum of the steps' noisy travels.
            n = round(distance / 0.001)
            travelled = sum(ground.ground_travel_m("right", 0.001, i * 0.01, 0.01) for i in range(n))
            errors[distance].append(travelled - distance)
    for distance, errs in errors.items():
        assert abs(statistics.fmean(errs)) < 4.0 * math.sqrt(k * distance / len(errs))
        var = statistics.pvariance(errs)
        # 400 draws: the sample variance is within +-20 % of k d (about 3 sigma of its spread).
        assert var == pytest.approx(k * distance, rel=0.2), distance


def test_slip_noise_is_seeded_and_per_wheel_independent() -> None:
    def path(seed: int) -> tuple[float, float, float]:
        plant = Plant(WheelParams(), WheelParams(), 0.32, ground=GroundParams(slip_noise_m=1e-4, seed=seed))
        plant.set_wheel_command(2.0, 2.0)
        for _ in range(500):
            plant.step(0.01)
        return plant.pose

    assert path(1) == path(1)
    assert path(1) != path(2)
    # Equal commands, independent noise per wheel: the robot does not go exactly straight.
    assert path(1)[2] != 0.0


def test_a_slip_event_takes_its_fraction_of_the_travel_for_its_duration_only() -> None:
    event = SlipEvent("right", start_s=1.005, duration_s=2.0, fraction=0.3)
    ground = Ground(GroundParams(slip_events=(event,)))
    # 1 m/s rim speed in 10 ms steps over 5 s: the event covers 2 s, boundaries inside steps.
    right = sum(ground.ground_travel_m("right", 0.01, i * 0.01, 0.01) for i in range(500))
    left = sum(ground.ground_travel_m("left", 0.01, i * 0.01, 0.01) for i in range(500))
    assert right == pytest.approx(5.0 - 0.3 * 2.0, abs=1e-9)
    assert left == pytest.approx(5.0, abs=1e-12)


def test_a_slip_event_turns_the_robot_toward_the_slipping_wheel() -> None:
    ground = GroundParams(slip_events=(SlipEvent("right", 0.5, 1.0, 0.3),))
    plant = Plant(WheelParams(), WheelParams(), 0.32, ground=ground)
    plant.set_wheel_command(1.0, 1.0)
    for _ in range(300):
        plant.step(0.01)
    # The right wheel lost 0.3 * 1 s * 0.11 m/s of travel: heading change -0.033 / 0.64 rad.
    assert plant.theta_rad == pytest.approx(-0.3 * 0.11 / 0.64, rel=1e-9)


@pytest.mark.parametrize(("field", "value"), [("wheel", "middle"), ("start_s", -1.0), ("duration_s", 0.0),
                                              ("fraction", 1.5), ("fraction", math.nan)])
def test_slip_event_rejects_bad_values(field: str, value: object) -> None:
    kwargs: dict[str, object] = {"wheel": "right", "start_s": 1.0, "duration_s": 1.0, "fraction": 0.3, field: value}
    with pytest.raises(ValueError, match=field):
        SlipEvent(**kwargs)  # type: ignore[arg-type]
