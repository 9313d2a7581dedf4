//! Closed-loop arrival-time control: while the aircraft fly, each one's airspeed is set so
//! that its predicted arrival converges on the common time.
//!
//! Equal path lengths give a common arrival only in still air, with a perfect start and
//! perfect tracking. ArduPlane holds airspeed, so wind changes ground speed leg by leg; a
//! start a second late stays a second late; corners flown wider than planned add length.
//! The controller closes that loop with the one input every autopilot obeys in AUTO:
//! MAV_CMD_DO_CHANGE_SPEED.
//!
//! The law is a re-plan, not a PID: at each decision the airspeed that makes the rest of
//! the path (flown leg by leg in the estimated wind, [`PlannedPath::time_to_go`]) take
//! exactly the time left is solved for, and commanded when it differs from the last
//! command by more than a dead band, at most once per `min_interval_s`. Because the
//! prediction is made with the commanded airspeed, a command that has been sent already
//! accounts for itself: nothing integrates, so nothing winds up or oscillates; what the
//! prediction gets wrong (tracking, transients) shows up as a new error next time and is
//! corrected then, on a shorter remaining path. Near the end a small time error would
//! need a large speed change, and the autopilot needs time to reach it: control stops
//! within `stop_before_s` of the target (it runs on the last leg until then: with few
//! corners that leg is most of the flight).
//!
//! Wind comes from the autopilot where it sends an estimate, otherwise from the wind
//! triangle: ground velocity minus true airspeed along the heading, low-pass filtered.

use super::progress::{PlannedPath, eas2tas};
use crate::geometry::Vec3;
use crate::scenario::{ControlSettings, OnInfeasible};

/// Time constant of the wind filter, seconds of vehicle time.
pub const WIND_TAU_S: f64 = 10.0;
/// When the common time has to move, it moves this much beyond the latest aircraft's
/// earliest arrival, so that one aircraft falling further behind by a few tenths does not
/// move it again at every decision; seconds.
pub const MOVE_MARGIN_S: f64 = 1.0;
/// Each further later move in a row doubles the margin, up to this: an aircraft that keeps
/// falling behind its prediction (a lost speed command, an airspeed it cannot reach) moves
/// the common time a few times, not at every decision; seconds.
pub const MAX_MOVE_MARGIN_S: f64 = 8.0;
/// Later moves more than this apart (vehicle seconds) are not "in a row": the margin starts
/// again from [`MOVE_MARGIN_S`].
pub const MOVE_RUN_GAP_S: f64 = 30.0;
/// A move's margin is at most this share of the time left to the common time: near the end
/// a large margin would make the late aircraft slow down for nothing.
pub const MOVE_MARGIN_SHARE_OF_LEFT: f64 = 0.1;
/// A reported wind (WIND_COV) older than this is not used, vehicle seconds.
pub const REPORTED_WIND_MAX_AGE_S: f64 = 5.0;

/// Low-pass wind estimate from the wind triangle, or the autopilot's own estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WindEstimator {
    est: Option<Vec3>,
    last_t: Option<f64>,
    reported: Option<(f64, Vec3)>,
}

impl WindEstimator {
    /// A sample at vehicle time `t_s`: ground velocity (ENU, with its vertical part),
    /// heading (deg from north), equivalent airspeed and height above mean sea level.
    pub fn sample(&mut self, t_s: f64, ground: Vec3, heading_deg: f64, eas_mps: f64, h_amsl_m: f64) {
        if !(ground.x.is_finite()
            && ground.y.is_finite()
            && ground.z.is_finite()
            && heading_deg.is_finite()
            && eas_mps.is_finite())
        {
            return;
        }
        let tas = eas_mps.max(0.0) * eas2tas(h_amsl_m);
        // Climbing, the air velocity is partly vertical (and the wind, nearly all
        // horizontal, is not): only the horizontal part of the true airspeed is along the
        // heading.
        let horizontal = (tas * tas - ground.z * ground.z).max(0.0).sqrt();
        let (s, c) = heading_deg.to_radians().sin_cos();
        let w = Vec3::new(ground.x - horizontal * s, ground.y - horizontal * c, 0.0);
        match (self.est, self.last_t) {
            (Some(e), Some(t0)) if t_s > t0 => {
                let k = 1.0 - (-(t_s - t0) / WIND_TAU_S).exp();
                self.est = Some(e + (w - e) * k);
                self.last_t = Some(t_s);
            }
            (Some(_), Some(t0)) if t_s <= t0 => {}
            _ => {
                self.est = Some(w);
                self.last_t = Some(t_s);
            }
        }
    }

    /// The autopilot's own wind estimate (ENU, m/s, the direction it blows to).
    pub fn reported(&mut self, t_s: f64, wind: Vec3) {
        if wind.x.is_finite() && wind.y.is_finite() {
            self.reported = Some((t_s, Vec3::new(wind.x, wind.y, 0.0)));
        }
    }

    /// The best estimate at vehicle time `t_s` (calm until anything is known).
    pub fn wind(&self, t_s: f64) -> Vec3 {
        match self.reported {
            Some((t, w)) if t_s - t <= REPORTED_WIND_MAX_AGE_S => w,
            _ => self.est.unwrap_or(Vec3::new(0.0, 0.0, 0.0)),
        }
    }
}

/// What the controller decided for one aircraft at one moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Predicted arrival (plan time) at the airspeed last commanded.
    pub predicted_arrival_s: f64,
    /// The airspeed that would make the common time, clamped to the aircraft's range.
    pub needed_mps: f64,
    /// The airspeed to command now, if any.
    pub command: Option<f64>,
    /// Earliest and latest arrival the aircraft can still make (at its maximum and
    /// minimum airspeed); both the predicted arrival when no further command can be sent
    /// before control stops.
    pub earliest_s: f64,
    pub latest_s: f64,
}

/// One aircraft's speed controller.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedController {
    settings: ControlSettings,
    min_mps: f64,
    max_mps: f64,
    /// Airspeed in force (the mission's, until a command of ours was accepted).
    commanded: f64,
    last_command_t: Option<f64>,
    /// Every accepted command: (plan time, equivalent airspeed).
    pub history: Vec<(f64, f64)>,
}

impl SpeedController {
    pub fn new(settings: ControlSettings, min_mps: f64, max_mps: f64, mission_mps: f64) -> Self {
        SpeedController {
            settings,
            min_mps,
            max_mps,
            commanded: mission_mps,
            last_command_t: None,
            history: Vec::new(),
        }
    }

    pub fn commanded(&self) -> f64 {
        self.commanded
    }

    /// Decide at plan time `t_s`, `s` metres along `path`, in `wind`, for arrival at
    /// `target_s`; `active` is false outside the controlled part of the flight (before
    /// the start point, past the target), where only the prediction is made.
    pub fn decide(&self, t_s: f64, s: f64, path: &PlannedPath, wind: Vec3, target_s: f64, active: bool) -> Decision {
        let predicted = t_s + path.time_to_go(s, self.commanded, wind);
        let next_command_s = self.last_command_t.map_or(t_s, |t0| (t0 + self.settings.min_interval_s).max(t_s));
        // An aircraft that can be sent no further command before control stops will
        // arrive when it is predicted to: its window is that one time, whatever its speed
        // range (a common time moved away from it would leave it behind).
        let (earliest_s, latest_s) = if next_command_s < target_s - self.settings.stop_before_s {
            (t_s + path.time_to_go(s, self.max_mps, wind), t_s + path.time_to_go(s, self.min_mps, wind))
        } else {
            (predicted, predicted)
        };
        let needed = path.airspeed_for(s, target_s - t_s, wind, self.min_mps, self.max_mps);
        let due = next_command_s <= t_s;
        let time_left = target_s - t_s;
        let command = (active
            && due
            && time_left > self.settings.stop_before_s
            && (needed - self.commanded).abs() >= self.settings.deadband_mps)
            .then_some(needed);
        Decision { predicted_arrival_s: predicted, needed_mps: needed, command, earliest_s, latest_s }
    }

    /// A command was acknowledged (ACCEPTED) at plan time `t_s`.
    pub fn accepted(&mut self, t_s: f64, mps: f64) {
        self.commanded = mps;
        self.last_command_t = Some(t_s);
        self.history.push((t_s, mps));
    }

    /// A command was refused or lost for good: do not retry before the next interval.
    pub fn failed(&mut self, t_s: f64) {
        self.last_command_t = Some(t_s);
    }
}

/// What the flight does when the common time cannot be met.
#[derive(Debug, Clone, PartialEq)]
pub struct CommonTime {
    pub target_s: f64,
    /// The plan's common time.
    pub planned_s: f64,
    pub policy: OnInfeasible,
    /// Aircraft already reported late under `let_late` (reported once each).
    reported: Vec<String>,
    /// Later moves in a row (the margin doubles with each), and when the last was.
    later_moves: i32,
    last_later_at_s: f64,
}

/// A change of the common time or an infeasibility, for the log and the report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TimeEvent {
    /// Plan time of the decision (the latest of the aircraft's clocks).
    pub at_s: f64,
    pub message: String,
    pub target_s: f64,
}

impl CommonTime {
    pub fn new(planned_s: f64, policy: OnInfeasible) -> Self {
        CommonTime {
            target_s: planned_s,
            planned_s,
            policy,
            reported: Vec::new(),
            later_moves: 0,
            last_later_at_s: f64::NEG_INFINITY,
        }
    }

    /// Given every active aircraft's feasible window `(id, earliest, latest)`, keep or
    /// move the common time. Returns what changed, with the aircraft and amounts to name.
    /// Under `move_time` it moves later when someone cannot make it at its maximum
    /// airspeed, and earlier (to the latest time all can make) when someone cannot be that
    /// late at its minimum; where no time suits all, only later, so two aircraft can never
    /// make it oscillate. A move's margin never takes it beyond the window of anyone: an
    /// aircraft that can no longer be commanded before control stops has a window of one
    /// time ([`SpeedController::decide`]), and the time moves to it rather than past it.
    /// `let_late` keeps it and lets the late ones fly at their limit.
    pub fn update(&mut self, at_s: f64, windows: &[(&str, f64, f64)], tol_s: f64) -> Option<TimeEvent> {
        let (late_id, earliest) = windows
            .iter()
            .filter(|(_, e, _)| e.is_finite())
            .map(|(id, e, _)| (*id, *e))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        // The latest time all can make, and whose window ends there.
        let soonest_latest = windows
            .iter()
            .filter(|(_, _, l)| l.is_finite())
            .map(|(id, _, l)| (*id, *l))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if earliest <= self.target_s + tol_s {
            // Someone who cannot be as late as the common time even at its minimum airspeed
            // (a tailwind): under move_time the time moves earlier, to the latest time all
            // can make, but never before what the latest of them can make at its maximum.
            let (early_id, latest) = soonest_latest?;
            if self.policy != OnInfeasible::MoveTime || latest >= self.target_s - tol_s || latest < earliest {
                return None;
            }
            let old = self.target_s;
            self.later_moves = 0;
            // Never before what anyone can make: an aircraft that can no longer be
            // commanded (its window one time) keeps the time at its arrival.
            self.target_s = (latest - MOVE_MARGIN_S.max(tol_s)).max(earliest);
            return Some(TimeEvent {
                at_s,
                message: format!(
                    "{early_id} cannot arrive as late as {old:.1} s even at its minimum airspeed ({:.1} s early): common time moved to {:.1} s for every UAV",
                    old - latest,
                    self.target_s
                ),
                target_s: self.target_s,
            });
        }
        let by = earliest - self.target_s;
        match self.policy {
            OnInfeasible::MoveTime => {
                let old = self.target_s;
                if at_s - self.last_later_at_s > MOVE_RUN_GAP_S {
                    self.later_moves = 0;
                }
                let left = (earliest - at_s).max(0.0);
                let margin = (MOVE_MARGIN_S * 2f64.powi(self.later_moves))
                    .min(MAX_MOVE_MARGIN_S)
                    .min(MOVE_MARGIN_SHARE_OF_LEFT * left);
                self.later_moves += 1;
                self.last_later_at_s = at_s;
                // The margin never takes the time beyond what anyone can make as late: an
                // aircraft at its minimum airspeed, or one that can no longer be commanded
                // (its window one time), would be left early by it.
                let latest = soonest_latest.map_or(f64::INFINITY, |(_, l)| l);
                self.target_s = (earliest + margin.max(tol_s)).min(latest).max(earliest);
                Some(TimeEvent {
                    at_s,
                    message: format!(
                        "{late_id} cannot arrive at {old:.1} s even at its maximum airspeed ({by:.1} s late): common time moved to {:.1} s for every UAV",
                        self.target_s
                    ),
                    target_s: self.target_s,
                })
            }
            OnInfeasible::LetLate if self.reported.iter().any(|r| r == late_id) => None,
            OnInfeasible::LetLate => {
                self.reported.push(late_id.to_string());
                Some(TimeEvent {
                    at_s,
                    message: format!(
                        "{late_id} cannot arrive at {:.1} s even at its maximum airspeed: {by:.1} s late (on_infeasible = let_late)",
                        self.target_s
                    ),
                    target_s: self.target_s,
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> ControlSettings {
        ControlSettings::default()
    }

    /// True per equivalent airspeed at sea level (the tests' height).
    fn k() -> f64 {
        eas2tas(0.0)
    }

    /// A line that takes `len / v` seconds at equivalent airspeed `v`.
    fn line(len: f64) -> PlannedPath {
        PlannedPath::new(vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(len * k(), 0.0, 0.0)], 0.0)
    }

    #[test]
    fn the_wind_triangle_estimate_converges() {
        let mut w = WindEstimator::default();
        // Heading east at 20 m/s air, wind 4 m/s towards the north: ground (20, 4).
        for i in 0..200 {
            w.sample(i as f64 * 0.5, Vec3::new(20.0, 4.0, 0.0), 90.0, 20.0 / k(), 0.0);
        }
        let e = w.wind(100.0);
        assert!((e - Vec3::new(0.0, 4.0, 0.0)).norm() < 1e-6, "{e:?}");
        // Climbing at 12 m/s with 20 m/s of true airspeed, only 16 m/s is horizontal.
        let mut climb = WindEstimator::default();
        climb.sample(0.0, Vec3::new(16.0, 4.0, 12.0), 90.0, 20.0 / k(), 0.0);
        assert!((climb.wind(0.0) - Vec3::new(0.0, 4.0, 0.0)).norm() < 1e-9);
        // A reported wind wins while fresh.
        w.reported(100.0, Vec3::new(-3.0, 0.0, 0.0));
        assert_eq!(w.wind(102.0), Vec3::new(-3.0, 0.0, 0.0));
        assert!((w.wind(200.0) - Vec3::new(0.0, 4.0, 0.0)).norm() < 1e-6);
    }

    #[test]
    fn a_late_aircraft_is_sped_up_once_then_left_alone() {
        // 2000 m at 20 m/s = 100 s; it is 4 s late at the start.
        let p = line(2000.0);
        let mut c = SpeedController::new(settings(), 15.0, 25.0, 20.0);
        let calm = Vec3::new(0.0, 0.0, 0.0);
        let d = c.decide(4.0, 0.0, &p, calm, 100.0, true);
        assert!((d.predicted_arrival_s - 104.0).abs() < 1e-9);
        let v = d.command.expect("a command");
        assert!((v - 2000.0 / 96.0).abs() < 1e-6, "{v}");
        c.accepted(4.0, v);
        // Flying at the new speed, the prediction is on time: no further command.
        let d = c.decide(28.0, v * k() * 24.0, &p, calm, 100.0, true);
        assert!((d.predicted_arrival_s - 100.0).abs() < 1e-6 && d.command.is_none(), "{d:?}");
        // Inactive (before the start point): prediction only.
        let d = c.decide(40.0, 0.0, &p, calm, 100.0, false);
        assert!(d.command.is_none() && d.earliest_s < d.latest_s);
    }

    #[test]
    fn commands_respect_the_interval_and_the_dead_band() {
        let p = line(2000.0);
        let mut c = SpeedController::new(settings(), 15.0, 25.0, 20.0);
        let calm = Vec3::new(0.0, 0.0, 0.0);
        c.accepted(0.0, 20.0);
        // 2 s late right after a command: not yet due.
        assert!(c.decide(2.0, 0.0, &p, calm, 100.0, true).command.is_none());
        let later = settings().min_interval_s + 1.0;
        // Within the dead band: nothing.
        let tiny = c.decide(later, 20.0 * k() * later - 1.0, &p, calm, 100.0, true);
        assert!(tiny.command.is_none(), "{tiny:?}");
        // Beyond the speed range: clamped to it.
        let d = c.decide(later + 14.0, 0.0, &p, calm, 100.0, true);
        assert_eq!(d.command, Some(25.0));
        assert!(d.earliest_s > 100.0);
    }

    #[test]
    fn an_aircraft_that_cannot_be_commanded_again_has_one_possible_arrival() {
        // 2000 m at 20 m/s = 100 s; commands 15 s apart, none in the last 15 s. A command at
        // 80 s: the next could come at 95 s, within stop_before_s of the target, so the
        // aircraft will arrive when it is predicted to.
        let p = line(2000.0);
        let calm = Vec3::new(0.0, 0.0, 0.0);
        let slow = ControlSettings { min_interval_s: 15.0, stop_before_s: 15.0, ..settings() };
        let mut c = SpeedController::new(slow, 15.0, 25.0, 20.0);
        let free = c.decide(70.0, 20.0 * k() * 70.0, &p, calm, 100.0, true);
        assert!(free.earliest_s < free.predicted_arrival_s && free.predicted_arrival_s < free.latest_s, "{free:?}");
        c.accepted(80.0, 20.0);
        let d = c.decide(81.0, 20.0 * k() * 81.0, &p, calm, 100.0, true);
        assert!(d.command.is_none());
        assert_eq!((d.earliest_s, d.latest_s), (d.predicted_arrival_s, d.predicted_arrival_s), "{d:?}");
        // Before the stop, with an interval that has run out, the range is back.
        let mut early = SpeedController::new(slow, 15.0, 25.0, 20.0);
        early.accepted(10.0, 20.0);
        let d = early.decide(30.0, 20.0 * k() * 30.0, &p, calm, 100.0, true);
        assert!(d.earliest_s < d.latest_s);
    }

    #[test]
    fn a_common_time_move_never_leaves_behind_an_aircraft_that_cannot_follow() {
        // a and c fly at their minimum and can no longer be commanded (their windows are
        // their predictions, 86.1 s and 86.0 s); b can: c cannot be as late as 86.4 s, but
        // no time suits a and c both, so nothing moves (b alone keeps to 86.4 s).
        let mut t = CommonTime::new(86.4, OnInfeasible::MoveTime);
        let w = [("a", 86.1, 86.1), ("b", 80.0, 95.0), ("c", 86.0, 86.0)];
        assert!(t.update(68.0, &w, 0.3).is_none());
        // c alone fixed and early: the time moves to c's arrival, with no margin.
        let w = [("b", 80.0, 95.0), ("c", 85.5, 85.5)];
        t.update(68.0, &w, 0.3).unwrap();
        assert!((t.target_s - 85.5).abs() < 1e-9, "{}", t.target_s);
        // A fixed aircraft late: the time moves to its arrival, with no margin.
        let mut t = CommonTime::new(86.4, OnInfeasible::MoveTime);
        t.update(68.0, &[("b", 80.0, 95.0), ("c", 87.0, 87.0)], 0.3).unwrap();
        assert!((t.target_s - 87.0).abs() < 1e-9, "{}", t.target_s);
        // b late and commandable, a and c fixed and earlier (arriving at 76.0 s): the time
        // moves only to b's earliest, not a margin beyond it (which would leave a and c 1.3 s
        // early where they could be 0.3 s).
        let mut t = CommonTime::new(76.0, OnInfeasible::MoveTime);
        let w = [("a", 76.0, 76.0), ("b", 76.3, 90.0), ("c", 76.0, 76.0)];
        let e = t.update(55.0, &w, 0.2).unwrap();
        assert!(e.message.contains("b cannot arrive at 76.0 s"), "{}", e.message);
        assert!((t.target_s - 76.3).abs() < 1e-9, "{}", t.target_s);
        // With room (a and c can still be as late as 80 s), the margin applies, up to it.
        let mut t = CommonTime::new(76.0, OnInfeasible::MoveTime);
        t.update(55.0, &[("a", 70.0, 80.0), ("b", 76.3, 90.0), ("c", 70.0, 76.8)], 0.2).unwrap();
        assert!((t.target_s - 76.8).abs() < 1e-9, "{}", t.target_s);
    }

    #[test]
    fn the_common_time_moves_later_only_when_someone_cannot_make_it() {
        let mut t = CommonTime::new(100.0, OnInfeasible::MoveTime);
        assert!(t.update(10.0, &[("a", 95.0, 120.0), ("b", 99.9, 130.0)], 0.2).is_none());
        let e = t.update(11.0, &[("a", 95.0, 120.0), ("b", 104.0, 130.0)], 0.2).unwrap();
        assert!(e.message.contains("b cannot arrive") && e.message.contains("4.0 s late"), "{}", e.message);
        assert!((t.target_s - 105.0).abs() < 1e-9);
        // Falling a little further behind stays within the margin.
        assert!(t.update(12.0, &[("b", 104.9, 130.0)], 0.2).is_none());
        // Falling behind again: the margin doubles (2 s), and again (4 s), up to 8 s.
        let mut again = t.clone();
        again.update(12.5, &[("b", 106.0, 130.0)], 0.2).unwrap();
        assert!((again.target_s - 108.0).abs() < 1e-9, "{}", again.target_s);
        again.update(13.0, &[("b", 108.5, 130.0)], 0.2).unwrap();
        assert!((again.target_s - 112.5).abs() < 1e-9, "{}", again.target_s);
        for _ in 0..5 {
            let e = again.target_s + 0.5;
            again.update(14.0, &[("b", e, 130.0)], 0.2).unwrap();
            assert!((again.target_s - e).abs() <= MAX_MOVE_MARGIN_S + 1e-9);
        }
        // Much later (beyond MOVE_RUN_GAP_S), the margin starts again from 1 s; near the
        // end it is at most a tenth of the time left.
        let mut later = again.clone();
        let e = later.target_s + 0.5;
        later.update(14.0 + MOVE_RUN_GAP_S + 1.0, &[("b", e, 200.0)], 0.2).unwrap();
        assert!((later.target_s - e - MOVE_MARGIN_S).abs() < 1e-9, "{} {e}", later.target_s);
        let mut end = again.clone();
        let e = end.target_s + 0.5;
        end.update(e - 5.0, &[("b", e, 200.0)], 0.2).unwrap();
        assert!((end.target_s - e - 0.5).abs() < 1e-9, "near the end: {} {e}", end.target_s);
        // A tailwind: b cannot be as late as 105 s even at its minimum; the time moves
        // earlier, to what all can make, with the margin, but not before a's earliest.
        let e = t.update(13.0, &[("a", 95.0, 120.0), ("b", 90.0, 101.0)], 0.2).unwrap();
        assert!(e.message.contains("b cannot arrive as late") && e.message.contains("4.0 s early"), "{}", e.message);
        assert!((t.target_s - 100.0).abs() < 1e-9, "{}", t.target_s);
        assert!(t.update(14.0, &[("a", 99.5, 120.0), ("b", 90.0, 100.5)], 0.2).is_none());
        // No common time at all: the late side wins (the time only moves later then).
        assert!(t.update(15.0, &[("a", 99.0, 120.0), ("b", 90.0, 97.0)], 0.2).is_none());
        let mut keep = CommonTime::new(100.0, OnInfeasible::LetLate);
        assert!(keep.update(11.0, &[("b", 104.0, 130.0)], 0.2).unwrap().message.contains("let_late"));
        assert!(keep.update(12.0, &[("b", 104.5, 130.0)], 0.2).is_none(), "reported once");
        assert_eq!(keep.target_s, 100.0);
    }
}
