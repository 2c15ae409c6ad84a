"""The localization estimator: EKF prediction per tick, fixes at their capture time, gate, guard, modes. Pure.

# spec: calibration.md §1.6-1.9.
* predict(t, u_r, u_l) every control tick (nominal rim travels R dphi [m]).
* apply_fix(fix): the first pose comes from initial_fixes fixes that agree with each other and
  with the wheels' motion between them (agreement.py; a misdetected first fix starts nothing);
  later ones are applied at their capture time through the history (replay), after a chi-square
  gate at gate_probability.
* Transient guard: an accepted fix with d2 above the guard quantile freezes the parameters
  (pose-only, Schmidt update) for guard_hold_s; if the previous fix was also above it, or was
  rejected, the pose covariance is boosted first, so the pose re-converges without dragging the
  parameters. The guard is off for guard_off_after_init_s after a (re)initialisation.
* l_a turn rule: l_a is updated only if the encoders' heading (not the fixes' corrections: only a
  turn the wheels made carries information on l_a) changed by more than min_turn_rad over the last
  turn_window_s; no parameter update at all if the wheels rolled less than freeze_below_travel_m
  over the freeze_window_s before the fix (parked; a window of time: independent of the fix rate).
* Bounds: C in multiplier_bounds, l_a in track_bounds_fraction x l_a (the mean is clamped and
  counted: a clamp is a fault indicator).
* Modes: fused (a fix accepted within fused_timeout_s), dead_reckoning, lost (lost_after_rejects
  rejections in a row): then the fixes are collected until reacquire_fixes of them agree (the
  same test as the first pose); the pose is re-initialised there, the parameter covariance
  inflated x4 (means kept).
  Heading-less fixes (probe_distance_m > 0): first the heading probe (probe.py), still lost; a
  failed one stays lost (lost_reason), _PROBE_MAX_FAILURES in a row hold until set_pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from wmr_drive.core.angles import unwrap_near
from wmr_drive.core.localization import ekf
from wmr_drive.core.localization.agreement import Agreed, Candidate, agreed_pose
from wmr_drive.core.localization.ekf import CL, CR, LA, TH, Matrix
from wmr_drive.core.localization.fix import PoseFix, axle_from_fix, is_finite, usable_heading
from wmr_drive.core.localization.history import Applied, Decision, History, Tick
from wmr_drive.core.localization.params import GUARD_REFERENCE_INTERVAL_S, LocalizationParams
from wmr_drive.core.localization.probe import Probe, TrackPoint

__all__ = ["MODES", "Estimator"]

MODES = ("fused", "dead_reckoning", "lost")
_COUNTERS = ("accepted", "rejected", "too_old", "out_of_range", "clamped", "reacquired", "guard_holds", "failed",
             "probes", "probe_failures", "before_start")
_NIS_RECENT_WEIGHT = 0.05  # exponential average over about the last 20 fixes
_REACQUIRE_SPREAD_SIGMAS = 3.0
_PROBE_MAX_FAILURES = 3  # failed heading probes in a row before the robot holds until set_pose
GUARD_REFERENCE_MS = round(1000 * GUARD_REFERENCE_INTERVAL_S)
# What a replay does at the new fix's instant: (x, p) -> the new (x, p), or None to abandon the replay.
# The last two arguments: wheel travel and encoder turn so far at the fix's instant [m, rad].
_OnNew = Callable[[list[float], Matrix, float, float, float], tuple[list[float], Matrix] | None]


class Estimator:
    """The augmented-state EKF [x, y, theta, C_r, C_l, l_a] with its history, gate, guard and modes."""

    def __init__(self, params: LocalizationParams, start_pose: tuple[float, float, float]) -> None:
        self.params = params
        self._noise = params.noise
        pr = params.prior
        self.x = [start_pose[0], start_pose[1], start_pose[2],
                  pr.right_radius_multiplier, pr.left_radius_multiplier, pr.track_half_width_m]
        self.p: Matrix = [[0.0] * 6 for _ in range(6)]
        self.p[CR][CR] = pr.right_radius_multiplier_sigma ** 2
        self.p[CL][CL] = pr.left_radius_multiplier_sigma ** 2
        self.p[LA][LA] = pr.track_half_width_sigma_m ** 2
        self.history = History(params.history_s + max(params.turn_window_s, params.freeze_window_s) + 0.1)
        self.counters = dict.fromkeys(_COUNTERS, 0)
        self.initialized = False  # by a fix: before it, the pose is the odometry frame's
        self.lost = False
        self.lost_reason: str | None = None  # why lost (a sentence), or the probe's state
        self.probe: Probe | None = None  # the heading probe under way (lost, heading-less source)
        self._probe_failures_in_row = 0
        self.epoch_t_s = -math.inf  # the last (re)initialisation: older fixes are too old
        self.last_fix_t_s: float | None = None  # capture time of the newest accepted fix
        self.nis_per_dof = math.nan  # the last accepted fix's d2 / dof
        self.nis_per_dof_recent = math.nan  # exponential average
        self.dist_m = 0.0  # mean wheel travel so far [m]
        self.turn_rad = 0.0  # predicted heading change so far [rad]
        self._seq = 0
        self._last_fix_dist_m = -math.inf
        self._guard_until_s = -math.inf
        self._prev_big = False
        self._prev_rejected = False
        self._rejects_in_row = 0
        self._candidates: list[Candidate] = []  # fixes towards the first pose or a re-acquisition
        self._gate = {2: params.gate(2), 3: params.gate(3)}
        self._guard: dict[tuple[int, int], float] = {}  # (dof, fix interval [ms]) -> threshold
        p_lo, p_hi = params.multiplier_bounds
        a_lo, a_hi = params.track_bounds_m
        self._bounds = ((CR, p_lo, p_hi), (CL, p_lo, p_hi), (LA, a_lo, a_hi))

    # ------------------------------------------------------------------ per tick
    def predict(self, t_s: float, u_r_m: float, u_l_m: float) -> None:
        """One control tick ending at t_s [s] with nominal rim travels u_r_m, u_l_m [m]."""
        theta_before = self.x[TH]
        self.x, self.p = ekf.predict(self.x, self.p, u_r_m, u_l_m, self._noise)
        self.dist_m += 0.5 * (abs(self.x[CR] * u_r_m) + abs(self.x[CL] * u_l_m))
        self.turn_rad += self.x[TH] - theta_before
        self.history.append(Tick(t_s, u_r_m, u_l_m, self.x, self.p, self.dist_m, self.turn_rad))

    def mode(self, now_s: float) -> str:
        if self.lost:
            return "lost"
        if self.last_fix_t_s is not None and now_s - self.last_fix_t_s <= self.params.fused_timeout_s:
            return "fused"
        return "dead_reckoning"

    @property
    def distance_since_fix_m(self) -> float:
        """Wheel travel since the newest accepted fix [m] (since start when none)."""
        return self.dist_m - self._last_fix_dist_m if math.isfinite(self._last_fix_dist_m) else self.dist_m

    def sigma(self, index: int) -> float:
        return math.sqrt(max(0.0, self.p[index][index]))

    # ------------------------------------------------------------------ fixes
    def apply_fix(self, fix: PoseFix) -> str:
        """Apply one fix; the outcome: acquiring, initialized, accepted, rejected, too_old, out_of_range,
        before_start (no wheel reading yet), reacquiring, reacquired, probing or probe_failed."""
        if not is_finite(fix):
            return self._count("out_of_range")
        hist = self.history
        if not len(hist):  # before the first wheel reading (start-up), not a late fix
            return self._count("before_start")
        newest = hist.newest.t_s
        t_s = fix.t_capture_s
        if t_s > newest + self.params.future_tolerance_s:
            return self._count("out_of_range")
        t_s = min(t_s, newest)
        in_reach = t_s >= newest - self.params.history_s and t_s >= self.epoch_t_s
        at_s = hist.replay_instant(t_s) if in_reach else None  # None: no tick before it to replay from
        if at_s is None:  # before the first (still held) wheel reading, not re-initialised since: start-up
            start_up = not hist.trimmed and max(t_s, self.epoch_t_s) <= math.nextafter(hist.oldest_t_s, math.inf)
            return self._count("before_start" if start_up else "too_old")
        t_s = at_s
        if self.probe is not None:
            return self._probe_fix(fix, t_s)
        if self.lost:
            return self._collect_for_reacquire(fix, t_s)
        if not self.initialized:
            return self._collect_for_first_pose(fix, t_s)
        return self._fuse(fix, t_s)

    def _fuse(self, fix: PoseFix, t_s: float) -> str:
        outcome = ["rejected"]

        def on_new(x: list[float], p: Matrix, t: float, dist_m: float,
                   turn_rad: float) -> tuple[list[float], Matrix] | None:
            result = self._decide(fix, t, x, p, dist_m, turn_rad)
            if result is None:
                return None
            outcome[0] = "accepted"
            return result

        self._replay(t_s, on_new)
        return outcome[0]

    def _decide(self, fix: PoseFix, t_s: float, x: list[float], p: Matrix,
                dist_m: float, turn_rad: float) -> tuple[list[float], Matrix] | None:
        """Gate and guard a new fix at its capture time; apply it if accepted (None: rejected)."""
        prm = self.params
        inn = self._innovation(fix, x, p)
        dof = inn.dof
        big = t_s >= self.epoch_t_s + prm.guard_off_after_init_s and inn.d2 > self._guard_threshold(dof, t_s)
        boost = big and (self._prev_big or self._prev_rejected)
        if boost:
            p = self._boosted(p)
            inn = self._innovation(fix, x, p)
        if inn.d2 > self._gate[dof]:
            self._count("rejected")
            self._prev_rejected = True
            self._rejects_in_row += 1
            if self._rejects_in_row >= prm.lost_after_rejects:
                self.lost = True
                self.lost_reason = f"{self._rejects_in_row} fixes rejected in a row"
                self._candidates.clear()
            return None
        if big:
            if t_s >= self._guard_until_s:
                self._count("guard_holds")
            self._guard_until_s = max(self._guard_until_s, t_s + prm.guard_hold_s)
        self._prev_big, self._prev_rejected, self._rejects_in_row = big, False, 0
        parked = self._parked(t_s, dist_m)
        free = not parked and t_s >= self._guard_until_s
        decision = Decision(free, free and self._turning(t_s, turn_rad), boost)
        x, p = ekf.update(x, p, inn, update_multipliers=decision.update_multipliers,
                          update_track=decision.update_track)
        x = self._clamped(x, count=True)
        self._count("accepted")
        nis = inn.d2 / dof
        self.nis_per_dof = nis
        recent = self.nis_per_dof_recent
        self.nis_per_dof_recent = nis if math.isnan(recent) else recent + _NIS_RECENT_WEIGHT * (nis - recent)
        self.last_fix_t_s = t_s if self.last_fix_t_s is None else max(self.last_fix_t_s, t_s)
        self._last_fix_dist_m = dist_m
        self._seq += 1
        self.history.add_fix(Applied(t_s, self._seq, fix, decision))
        return x, p

    def _reapply(self, applied: Applied, x: list[float], p: Matrix) -> tuple[list[float], Matrix]:
        """A fix accepted earlier, applied again in a replay with the decision taken then."""
        d = applied.decision
        if d.boost:
            p = self._boosted(p)
        inn = self._innovation(applied.fix, x, p)
        x, p = ekf.update(x, p, inn, update_multipliers=d.update_multipliers, update_track=d.update_track)
        return self._clamped(x, count=False), p

    # ------------------------------------------------------------------ replay
    def _replay(self, t_s: float, on_new: _OnNew) -> bool:
        """Re-run the ticks after the last one before t_s, calling on_new at t_s and re-applying the
        fixes accepted since; commits the result unless on_new returns None."""
        hist = self.history
        ticks = hist.ticks
        j = hist.before(t_s)
        pending = hist.fixes_after(ticks[j].t_s)
        x, p = ticks[j].x, ticks[j].p
        replayed: list[Tick] = []
        new_done = False
        i = 0
        noise = self._noise
        for k in range(j + 1, len(ticks)):
            tick, t_prev = ticks[k], ticks[k - 1].t_s
            span = tick.t_s - t_prev
            done = 0.0
            while True:
                # The next event in this tick: a re-applied fix or the new one (stored ones first on ties).
                t_ev = pending[i].t_s if i < len(pending) else math.inf
                take_new = not new_done and t_s < t_ev if t_s <= tick.t_s else False
                if not take_new and t_ev > tick.t_s:
                    break
                t_at = t_s if take_new else t_ev
                frac = (t_at - t_prev) / span if span > 0.0 else 1.0
                if frac > done:
                    x, p = ekf.predict(x, p, (frac - done) * tick.u_r_m, (frac - done) * tick.u_l_m, noise)
                    done = frac
                if take_new:
                    new_done = True
                    before = ticks[k - 1]
                    dist_m = before.dist_m + frac * (tick.dist_m - before.dist_m)
                    turn_rad = before.turn_rad + frac * (tick.turn_rad - before.turn_rad)
                    result = on_new(x, p, t_s, dist_m, turn_rad)
                    if result is None:
                        return False
                    x, p = result
                else:
                    x, p = self._reapply(pending[i], x, p)
                    i += 1
            if done < 1.0:
                x, p = ekf.predict(x, p, (1.0 - done) * tick.u_r_m, (1.0 - done) * tick.u_l_m, noise)
            replayed.append(Tick(tick.t_s, tick.u_r_m, tick.u_l_m, x, p, tick.dist_m, tick.turn_rad))
        hist.replace_from(j + 1, replayed)
        self.x, self.p = x, p
        return True

    # ------------------------------------------------------------------ (re)initialisation
    def _reset_pose_at(self, t_s: float, fix: PoseFix, pose: tuple[float, float, float | None] | None,
                       inflate_params: float) -> None:
        """Put the pose at t_s from `pose` (axle centre; heading None: keep the filter's) or from the
        fix, reset the pose covariance, multiply the parameter covariance, replay to now."""
        prm = self.params

        def on_new(x: list[float], p: Matrix, t: float, dist_m: float, turn_rad: float) -> tuple[list[float], Matrix]:
            theta_src = fix.theta_rad if pose is None else pose[2]
            if theta_src is not None and fix.std_theta_rad is not None:
                theta = unwrap_near(theta_src - prm.yaw_offset_rad, x[TH])
                sig_th = fix.std_theta_rad
            else:  # no heading: keep the filter's, with at least the initial uncertainty
                theta = x[TH]
                sig_th = max(math.sqrt(max(0.0, p[TH][TH])), prm.initial_sigma_theta_rad)
            if pose is None:
                px, py = axle_from_fix(fix.x_m, fix.y_m, theta, prm.lever_arm_m)
            else:
                px, py = pose[0], pose[1]
            x = [px, py, theta, x[CR], x[CL], x[LA]]
            p_new: Matrix = [[0.0] * 6 for _ in range(6)]
            for i in (CR, CL, LA):
                for k in (CR, CL, LA):
                    p_new[i][k] = p[i][k] * inflate_params
            p_new[0][0] = p_new[1][1] = fix.std_xy_m ** 2
            p_new[TH][TH] = sig_th ** 2
            self._last_fix_dist_m = dist_m
            return x, p_new

        self.history.forget_fixes()
        self._replay(t_s, on_new)
        self.epoch_t_s = t_s
        self.last_fix_t_s = t_s
        self._guard_until_s = -math.inf
        self._prev_big = self._prev_rejected = False
        self._rejects_in_row = 0

    def _collect_for_first_pose(self, fix: PoseFix, t_s: float) -> str:
        """Start-up: the first pose from initial_fixes fixes that agree (agreement.py), not from one."""
        agreed = self._agreeing(fix, t_s, self.params.initial_fixes)
        if agreed is None:
            return "acquiring"
        t_last, (px, py, theta) = agreed
        heading = None if theta is None else theta + self.params.yaw_offset_rad
        self._reset_pose_at(t_last, fix, (px, py, heading), inflate_params=1.0)
        self.initialized = True
        return "initialized"

    def _collect_for_reacquire(self, fix: PoseFix, t_s: float) -> str:
        """Lost: when the last reacquire_fixes fixes agree, re-initialise where they put the robot."""
        prm = self.params
        agreed = self._agreeing(fix, t_s, prm.reacquire_fixes)
        if agreed is None:
            return "reacquiring"
        t_last, (px, py, theta) = agreed
        if theta is None and prm.probe_distance_m > 0.0:
            return self._start_probe()
        self.lost, self.lost_reason = False, None
        heading = None if theta is None else theta + prm.yaw_offset_rad
        self._reset_pose_at(t_last, fix, (px, py, heading), inflate_params=4.0)
        self._count("reacquired")
        return "reacquired"

    def _agreeing(self, fix: PoseFix, t_s: float, needed: int) -> tuple[float, Agreed] | None:
        """Keep the last `needed` fixes; (the newest one's time, the pose they agree on then) or None."""
        prm = self.params
        odo = self.history.pose_at(t_s)  # no fix is fused meanwhile: the filter's dead reckoning
        heading = usable_heading(fix)
        theta = odo[2] if heading is None else heading - prm.yaw_offset_rad
        px, py = axle_from_fix(fix.x_m, fix.y_m, theta, prm.lever_arm_m)
        cands = self._candidates
        cands.append(Candidate(t_s, px, py, None if heading is None else theta, fix.std_xy_m,
                               None if heading is None else fix.std_theta_rad, odo))
        del cands[:-needed]
        if len(cands) < needed:
            return None
        pose = agreed_pose(cands, _REACQUIRE_SPREAD_SIGMAS, max(self.sigma(CR), self.sigma(CL)))
        if pose is None:
            return None
        t_last = max(c.t_s for c in cands)
        cands.clear()
        return t_last, pose

    @property
    def acquiring(self) -> bool:
        """Start-up: fixes came, but not yet initial_fixes that agree (the filter has no pose yet)."""
        return not self.initialized and bool(self._candidates)

    # ------------------------------------------------------------------ the heading probe
    def _start_probe(self) -> str:
        if self._probe_failures_in_row >= _PROBE_MAX_FAILURES:
            self.lost_reason = f"{self._probe_failures_in_row} heading probes failed in a row: holding until cmd/pose"
            return "reacquiring"
        distance_m = self.params.probe_distance_m
        self.probe = Probe(distance_m, self.params.probe_speed_m_s, self.dist_m)
        self.lost_reason = f"probing: {distance_m:g} m straight ahead to find the heading"
        self._count("probes")
        return "probing"

    def _probe_fix(self, fix: PoseFix, t_s: float) -> str:
        """A fix during the probe: kept with the encoders' pose then; the last one after the drive ends it."""
        probe = self.probe
        assert probe is not None
        px, py, pth = self.history.pose_at(t_s)  # no fix is fused while probing: the encoders' pose
        probe.add(TrackPoint(t_s, fix.x_m, fix.y_m, fix.std_xy_m, px, py, pth))
        return self.finish_probe() if probe.done_s is not None and t_s >= probe.done_s else "probing"

    def tick_probe(self, now_s: float) -> str | None:
        """Per cycle while probing: done by travel or time; evaluated history_s after (no fix came)."""
        probe = self.probe
        settled = probe is not None and probe.settled(now_s, self.dist_m, self.params.history_s)
        return self.finish_probe() if settled else None

    def finish_probe(self) -> str:
        """Evaluate the probe: re-initialise on its heading (reacquired), or stay lost (probe_failed)."""
        probe, prm = self.probe, self.params
        assert probe is not None
        self.probe = None
        anchor = probe.result((self.x[0], self.x[1], self.x[TH]), self.history.newest.t_s, prm.lever_arm_m,
                              prm.yaw_offset_rad)
        if isinstance(anchor, str):
            self._probe_failures_in_row += 1
            self.lost_reason = anchor
            self._count("probe_failures")
            return "probe_failed"
        self.lost, self.lost_reason, self._probe_failures_in_row = False, None, 0
        self._reset_pose_at(anchor.t_capture_s, anchor, (anchor.x_m, anchor.y_m, anchor.theta_rad), inflate_params=4.0)
        self._count("reacquired")
        return "reacquired"

    def set_pose(self, x_m: float, y_m: float, theta_rad: float) -> None:
        """The operator set the pose (odometry frame): the next fix initialises the filter again."""
        self.x = [x_m, y_m, theta_rad, self.x[CR], self.x[CL], self.x[LA]]
        p = self.p
        self.p = [[p[i][k] if i >= CR and k >= CR else 0.0 for k in range(6)] for i in range(6)]
        self.initialized = False
        self.lost = False
        self._candidates.clear()
        self.lost_reason, self.probe, self._probe_failures_in_row = None, None, 0
        self.last_fix_t_s = None
        self.history.forget_fixes()
        self.epoch_t_s = self.history.newest.t_s if len(self.history) else -math.inf
        if len(self.history):
            self.history.newest.x, self.history.newest.p = self.x, self.p

    # ------------------------------------------------------------------ helpers
    def _innovation(self, fix: PoseFix, x: list[float], p: Matrix) -> ekf.Innovation:
        prm = self.params
        heading = usable_heading(fix)
        var_th = None if heading is None or fix.std_theta_rad is None else fix.std_theta_rad ** 2
        return ekf.innovation(x, p, (fix.x_m, fix.y_m, heading), fix.std_xy_m ** 2, var_th,
                              prm.lever_arm_m, prm.yaw_offset_rad)

    def _boosted(self, p: Matrix) -> Matrix:
        prm = self.params
        p = [list(row) for row in p]
        p[0][0] += prm.guard_boost_m ** 2
        p[1][1] += prm.guard_boost_m ** 2
        p[TH][TH] += prm.guard_boost_rad ** 2
        return p

    def _guard_threshold(self, dof: int, t_s: float) -> float:
        """The guard threshold for a fix at t_s, by the interval since the newest accepted fix (1 ms steps, cached)."""
        last = self.last_fix_t_s
        ms = GUARD_REFERENCE_MS if last is None else min(GUARD_REFERENCE_MS, max(1, round(1000.0 * (t_s - last))))
        key = (dof, ms)
        threshold = self._guard.get(key)
        if threshold is None:
            threshold = self._guard[key] = self.params.guard_threshold(dof, ms / 1000.0)
        return threshold

    def _parked(self, t_s: float, dist_now_m: float) -> bool:
        """The wheels rolled less than freeze_below_travel_m over the window before t_s (or the
        history does not reach back that far yet)."""
        then = self.history.at_or_before(t_s - self.params.freeze_window_s)
        return then is None or dist_now_m - then.dist_m < self.params.freeze_below_travel_m

    def _turning(self, t_s: float, turn_now_rad: float) -> bool:
        then = self.history.at_or_before(t_s - self.params.turn_window_s)
        return then is not None and abs(turn_now_rad - then.turn_rad) > self.params.min_turn_rad

    def _clamped(self, x: list[float], *, count: bool) -> list[float]:
        for i, lo, hi in self._bounds:
            v = x[i]
            if v < lo or v > hi:
                x[i] = min(max(v, lo), hi)
                if count:
                    self._count("clamped")
        return x

    def _count(self, name: str) -> str:
        self.counters[name] += 1
        return name
