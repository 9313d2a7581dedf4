//! Missions an autopilot in AUTO flies as planned (`guidance = "autopilot"`).
//!
//! ArduPlane flies a waypoint polyline with its L1 law, leg by leg: on a curve of
//! waypoints it settles on a circle *outside* them, about `sqrt(R^2 + (k P V)^2)` for
//! waypoints on radius `R` (`P` = NAVL1_PERIOD, `V` = true airspeed, `k` =
//! [`L1_CIRCLE_OFFSET_PER_PV`], measured on the 4.5.6 SITL binary; see `sitl/README.md`).
//! So the waypoints of a planned arc of radius `Rf` go on the circle of radius
//! `sqrt(Rf^2 - (k P V)^2)` about the same centre ([`waypoint_radius`]): the aircraft then
//! flies the planned arc. The offset builds up only as the aircraft settles on the curve,
//! so the waypoints move inward gradually, over [`ARC_BLEND_PER_L1`] L1 distances from each
//! end of the arc: with the full offset at once, the first leg of the arc turns so sharply
//! that the aircraft overshoots it and loops back (measured with the model: at 110-220 m
//! flown radius and 20 m/s the flown track then stays within -13..+14 m of the planned
//! arc and the time within 0.3 s of its length's). Lines keep their ends.
//!
//! The timing does not trust lengths at all: every UAV's mission is flown by the model of
//! ArduPlane's guidance ([`crate::plan::apmodel`]: L1, waypoint completion, TECS,
//! true airspeed = EAS x EAS2TAS), and each UAV's commanded (equivalent) airspeed is trimmed
//! until all complete the target waypoint at the same simulated time. The planned time of
//! every item is the time the model completes it, and the length the model flew on each
//! leg is kept for the in-flight arrival prediction.

use super::discretise::DiscretiseError;
use crate::geometry::{Arc, Path, Segment, Vec3};
use crate::plan::apmodel::{self, AutopilotParams, ModelError, StartState};
use crate::scenario::Aircraft;

pub use crate::plan::flyable::envelope::L1_CIRCLE_OFFSET_PER_PV;
/// Length over which arc waypoints move from the planned arc to the offset circle, in L1
/// distances (`NAVL1_DAMPING x NAVL1_PERIOD x V / pi`).
pub const ARC_BLEND_PER_L1: f64 = 1.3;
/// Chord between the waypoints of an arc, metres: 10 to 40 m fly alike (sitl/README.md).
pub const ARC_CHORD_M: f64 = 20.0;
/// Step of the flight model, seconds (every waypoint within one navigation tick of the
/// control-rate result).
pub const MODEL_DT_S: f64 = 0.05;
/// Simulated arrival times agree within this after trimming, seconds: one tick of
/// ArduPlane's 10 Hz navigation, which is when it completes a waypoint (the model's
/// completion times are on those ticks, so a finer match does not exist).
pub const TIME_MATCH_TOL_S: f64 = 0.1 + 1e-9;
/// Trim iterations (each one re-flies every mission; two are nearly always enough).
const TRIM_ITERATIONS: usize = 4;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AutopilotMissionError {
    #[error(transparent)]
    Discretise(#[from] DiscretiseError),
    #[error(
        "an arc of radius {radius_m:.1} m is tighter than ArduPlane's L1 law tracks at {tas_mps:.1} m/s true airspeed with NAVL1_PERIOD {period_s} s (it flies at least {min_m:.1} m)"
    )]
    TooTight { radius_m: f64, tas_mps: f64, period_s: f64, min_m: f64 },
    #[error("the flight model: {0}")]
    Model(#[from] ModelError),
}

/// The radius to put waypoints on for ArduPlane to fly a circle of radius `flown_m`, or
/// `None` if no circle of waypoints is flown that tight.
pub fn waypoint_radius(flown_m: f64, period_s: f64, tas_mps: f64) -> Option<f64> {
    crate::plan::flyable::envelope::waypoint_circle_radius(flown_m, period_s, tas_mps)
}

/// The model's parameters for an aircraft with the plan's limits (ArduPilot SITL's
/// airframe and the rest of its `plane.parm` otherwise).
pub fn model_params(a: &Aircraft, origin_alt_amsl_m: f64) -> AutopilotParams {
    AutopilotParams {
        airspeed_cruise: a.airspeed_mps,
        airspeed_min: a.min_airspeed_mps,
        airspeed_max: a.max_airspeed_mps,
        roll_limit_deg: a.max_bank_deg,
        tecs_clmb_max: a.max_climb_mps,
        tecs_sink_max: a.max_sink_mps,
        navl1_period: a.l1_period_s,
        navl1_damping: a.l1_damping,
        origin_alt_amsl_m,
        ..AutopilotParams::default()
    }
}

/// The waypoint polyline of an autopilot path flown at `eas_mps`: the start, the end of
/// every line, and on every arc waypoints about [`ARC_CHORD_M`] apart on its
/// [`waypoint_radius`], the arc's own end last.
pub fn discretise_for_autopilot(
    path: &Path,
    period_s: f64,
    damping: f64,
    eas_mps: f64,
    origin_alt_amsl_m: f64,
) -> Result<Vec<Vec3>, AutopilotMissionError> {
    let segs = &path.segments;
    let first = segs.first().ok_or(DiscretiseError::Empty)?;
    let mut out = vec![first.start()];
    for s in segs {
        match s {
            Segment::Line { end, .. } => out.push(*end),
            Segment::Arc { .. } => {
                let a: Arc = s.as_arc().expect("an arc");
                let z = a.center.z;
                let tas = eas_mps * apmodel::eas2tas(origin_alt_amsl_m + z);
                let r = waypoint_radius(a.radius, period_s, tas).ok_or(AutopilotMissionError::TooTight {
                    radius_m: a.radius,
                    tas_mps: tas,
                    period_s,
                    min_m: L1_CIRCLE_OFFSET_PER_PV * period_s * tas,
                })?;
                let n = ((a.length() / ARC_CHORD_M).ceil() as usize).max(1);
                let blend = ARC_BLEND_PER_L1 * damping * period_s * tas / std::f64::consts::PI;
                for k in 1..n {
                    let th = a.sweep * k as f64 / n as f64;
                    let rk = a.radius + (r - a.radius) * offset_share(th * a.radius, a.length(), blend);
                    let on = Arc { radius: rk, start: a.center + (a.start - a.center) * (rk / a.radius), ..a };
                    out.push(on.point_at_angle(th));
                }
                out.push(a.end());
            }
        }
    }
    out.dedup_by(|b, a| a.metric_distance(b) < 1e-6);
    Ok(out)
}

/// Share of the full inward offset at arc length `s` along an arc of length `len`. It
/// rises from 0 at each end to 1 over `blend` with zero slope at both ends of the rise (a
/// kink in the offset is a kink in the waypoint polyline, which L1 turns into an
/// overshoot); an arc shorter than two blends never settles, so it gets a smooth bump of
/// the height the rise reaches at its middle.
fn offset_share(s: f64, len: f64, blend: f64) -> f64 {
    let smooth = |u: f64| {
        let u = u.clamp(0.0, 1.0);
        u * u * (3.0 - 2.0 * u)
    };
    if len >= 2.0 * blend {
        smooth(s.min(len - s) / blend)
    } else {
        let height = smooth(0.5 * len / blend);
        height * (std::f64::consts::PI * s / len).sin().powi(2)
    }
}

/// One mission as the model flies it.
#[derive(Debug, Clone, PartialEq)]
pub struct Flown {
    pub eas_mps: f64,
    /// Completion time of every polyline vertex after the start (0 for the start).
    pub times_s: Vec<f64>,
    /// Ground distance flown on each leg (vertex k to k + 1), metres.
    pub leg_flown_m: Vec<f64>,
}

impl Flown {
    pub fn arrival_s(&self) -> f64 {
        *self.times_s.last().expect("a start and an end")
    }
}

/// Fly `poly` (start first) with the model at `eas_mps`, starting along `course`.
pub fn fly_model(
    poly: &[Vec3],
    course: Vec3,
    eas_mps: f64,
    acceptance_radius_m: f64,
    params: &AutopilotParams,
) -> Result<Flown, AutopilotMissionError> {
    let start = StartState { position: poly[0], heading_rad: course.x.atan2(course.y), eas: eas_mps };
    // The mission's DO_CHANGE_SPEED sets the airspeed flown: the model's cruise.
    let params = AutopilotParams { airspeed_cruise: eas_mps, ..params.clone() };
    let track = apmodel::simulate(&poly[1..], &[acceptance_radius_m], &params, start, Vec3::zeros(), MODEL_DT_S)?;
    let mut times_s = vec![0.0];
    times_s.extend(track.waypoints.iter().map(|w| w.t));
    // Ground distance between consecutive completions.
    let mut leg_flown_m = Vec::with_capacity(times_s.len() - 1);
    let mut k = 0;
    let mut acc = 0.0;
    for w in track.samples.windows(2) {
        while k + 1 < times_s.len() && w[0].t >= times_s[k + 1] {
            leg_flown_m.push(acc);
            acc = 0.0;
            k += 1;
        }
        acc += w[0].position.metric_distance(&w[1].position);
    }
    while leg_flown_m.len() < times_s.len() - 1 {
        leg_flown_m.push(acc);
        acc = 0.0;
    }
    Ok(Flown { eas_mps, times_s, leg_flown_m })
}

/// The matched flights and their common arrival, or the index and needed airspeed of a
/// UAV that would have to fly slower than its floor.
pub type Matched = Result<(Vec<Flown>, f64), (usize, f64)>;

/// A leg counts as missed when the model flies more than this many times its chord plus
/// [`MISSED_LEG_SLACK_M`] on it: it passed the waypoint's finish line and looped back.
pub const MISSED_LEG_FACTOR: f64 = 1.5;
pub const MISSED_LEG_SLACK_M: f64 = 30.0;

/// Remove the waypoints the model misses (and loops back for) at `eas_mps`, one at a time,
/// re-flying after each: on short back-to-back turns of opposite sense the L1 law cuts the
/// curve, finds the next waypoint behind its finish line and circles for it; without that
/// waypoint it flies the S cleanly. Returns how many were removed, and the model's flight
/// of what is left at `eas_mps` (its last flight: the callers need no other).
pub fn prune_missed(
    poly: &mut Vec<Vec3>,
    course: Vec3,
    eas_mps: f64,
    acceptance_radius_m: f64,
    params: &AutopilotParams,
) -> Result<(usize, Flown), AutopilotMissionError> {
    let mut removed = 0;
    loop {
        let f = fly_model(poly, course, eas_mps, acceptance_radius_m, params)?;
        if poly.len() <= 2 {
            return Ok((removed, f));
        }
        let missed = (0..poly.len() - 1).find(|&k| {
            f.leg_flown_m[k] > MISSED_LEG_FACTOR * poly[k].metric_distance(&poly[k + 1]) + MISSED_LEG_SLACK_M
        });
        let Some(k) = missed else { return Ok((removed, f)) };
        // The waypoint that ends the missed leg, unless it is the target; then the one before.
        let drop = if k + 1 < poly.len() - 1 { k + 1 } else { k };
        if drop == 0 {
            return Ok((removed, f));
        }
        poly.remove(drop);
        removed += 1;
    }
}

/// Fly every mission with the model and trim each one's airspeed (down from `eas_mps[i]`,
/// never below `floor[i]`) until all arrive together; the common arrival is the latest
/// at the nominal airspeeds. Returns the flights and that time, or the index and needed
/// airspeed of a UAV that would have to fly slower than its floor.
pub fn match_times(
    polys: &[Vec<Vec3>],
    courses: &[Vec3],
    eas_mps: &[f64],
    floor_mps: &[f64],
    acceptance_radius_m: &[f64],
    params: &[AutopilotParams],
) -> Result<Matched, AutopilotMissionError> {
    let fly = |i: usize, v: f64| fly_model(&polys[i], courses[i], v, acceptance_radius_m[i], &params[i]);
    let mut flown: Vec<Flown> = (0..polys.len()).map(|i| fly(i, eas_mps[i])).collect::<Result<_, _>>()?;
    let target = flown.iter().map(Flown::arrival_s).fold(0.0, f64::max);
    for _ in 0..TRIM_ITERATIONS {
        let mut done = true;
        for i in 0..polys.len() {
            let t = flown[i].arrival_s();
            if (t - target).abs() <= TIME_MATCH_TOL_S {
                continue;
            }
            done = false;
            // Time is nearly inversely proportional to the airspeed on a fixed track.
            let v = (flown[i].eas_mps * t / target).min(eas_mps[i]);
            if v < floor_mps[i] - 1e-9 {
                return Ok(Err((i, v)));
            }
            flown[i] = fly(i, v)?;
        }
        if done {
            break;
        }
    }
    Ok(Ok((flown, target)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Line, UnitVec3};

    fn arc_path(radius: f64) -> Path {
        // 500 m east, a left quarter turn, 500 m north, at 100 m.
        let c = Vec3::new(500.0, radius, 100.0);
        let a =
            Arc::new(c, UnitVec3::new_normalize(Vec3::z()), Vec3::new(500.0, 0.0, 100.0), std::f64::consts::FRAC_PI_2);
        Path::new(vec![
            Segment::from(Line::new(Vec3::new(0.0, 0.0, 100.0), Vec3::new(500.0, 0.0, 100.0))),
            Segment::from(a),
            Segment::from(Line::new(a.end(), a.end() + Vec3::new(0.0, 500.0, 0.0))),
        ])
    }

    #[test]
    fn arc_waypoints_sit_inside_so_that_the_flown_circle_is_the_planned_one() {
        let p = arc_path(150.0);
        let poly = discretise_for_autopilot(&p, 15.0, 0.75, 22.0, 50.0).unwrap();
        let tas = 22.0 * apmodel::eas2tas(150.0);
        let r = waypoint_radius(150.0, 15.0, tas).unwrap();
        let c = Vec3::new(500.0, 150.0, 100.0);
        // From the arc's radius at its ends to the offset circle in its middle.
        let radii: Vec<f64> = poly[1..poly.len() - 1].iter().map(|q| q.metric_distance(&c)).collect();
        assert!((radii[0] - 150.0).abs() < 1e-6 && (radii[radii.len() - 1] - 150.0).abs() < 1e-6, "{radii:?}");
        let mid = radii[radii.len() / 2];
        assert!(r < 150.0 && r > 100.0 && mid < 150.0 && mid >= r - 1e-6, "{radii:?} vs {r}");
        assert!(radii.windows(2).take(radii.len() / 2).all(|w| w[1] <= w[0] + 1e-9), "{radii:?}");
        // The model flies the turn close to the planned 150 m (the table's tolerance).
        let ac = Aircraft { airspeed_mps: 22.0, min_airspeed_mps: 16.0, max_airspeed_mps: 26.0, ..Aircraft::default() };
        let params = model_params(&ac, 50.0);
        let track = apmodel::simulate(
            &poly[1..],
            &[2.0],
            &AutopilotParams { navl1_period: 15.0, ..params },
            StartState { position: poly[0], heading_rad: std::f64::consts::FRAC_PI_2, eas: 22.0 },
            Vec3::zeros(),
            MODEL_DT_S,
        )
        .unwrap();
        let worst = track
            .samples
            .iter()
            .filter(|s| s.position.x > 520.0 && s.position.y > 20.0 && s.position.y < 130.0)
            .map(|s| (s.position.xy() - c.xy()).norm())
            .fold(0.0, |m: f64, d| m.max((d - 150.0).abs()));
        assert!(worst < 15.0, "flown radius off by {worst:.1} m");
        // Too tight for the L1 law.
        assert!(matches!(
            discretise_for_autopilot(&arc_path(40.0), 15.0, 0.75, 22.0, 50.0),
            Err(AutopilotMissionError::TooTight { .. })
        ));
    }

    #[test]
    fn trimmed_missions_arrive_together_in_the_model() {
        let a = arc_path(150.0);
        // About 1000 m where the other is 1236 m.
        let short =
            Path::new(vec![Segment::from(Line::new(Vec3::new(0.0, 0.0, 100.0), Vec3::new(1000.0, 0.0, 100.0)))]);
        let ac = Aircraft { airspeed_mps: 20.0, min_airspeed_mps: 16.0, max_airspeed_mps: 24.0, ..Aircraft::default() };
        let params = model_params(&ac, 50.0);
        let polys = vec![
            discretise_for_autopilot(&a, 17.0, 0.75, 20.0, 50.0).unwrap(),
            discretise_for_autopilot(&short, 17.0, 0.75, 20.0, 50.0).unwrap(),
        ];
        let courses = [Vec3::x(), Vec3::x()];
        let (flown, t) =
            match_times(&polys, &courses, &[20.0, 20.0], &[16.0, 16.0], &[2.0, 2.0], &[params.clone(), params.clone()])
                .unwrap()
                .unwrap();
        for f in &flown {
            assert!((f.arrival_s() - t).abs() <= TIME_MATCH_TOL_S, "{} vs {t}", f.arrival_s());
            assert_eq!(f.leg_flown_m.len(), f.times_s.len() - 1);
        }
        assert!(
            flown[1].eas_mps < 20.0 && flown[0].eas_mps == 20.0,
            "{:?}",
            flown.iter().map(|f| f.eas_mps).collect::<Vec<_>>()
        );
        // A floor above what the short path needs: it cannot be made to wait.
        let r = match_times(&polys, &courses, &[20.0, 20.0], &[16.0, 19.5], &[2.0, 2.0], &[params.clone(), params])
            .unwrap();
        assert!(matches!(r, Err((1, _))), "{r:?}");
    }
}
