//! The model's entry points: fly a waypoint polyline ([`simulate`]) and the steady radius
//! of a circle of waypoints ([`steady_circle_radius`]).

use super::aircraft::Aircraft;
use super::params::{AutopilotParams, NAV_PERIOD_S};
use super::track::{FlownTrack, ModelError, Sample, StartState, WaypointCompletion};
use crate::geometry::{Vec3, Vec3Ext};
use std::f64::consts::PI;

/// Simulated time allowed per metre of path (at 1 m/s), beyond a fixed margin, before a
/// waypoint counts as never reached.
const TIME_LIMIT_PER_M: f64 = 10.0;
const TIME_LIMIT_MARGIN_S: f64 = 600.0;

fn check(params: &AutopilotParams, start: &StartState, wind: Vec3, dt: f64) -> Result<(), ModelError> {
    if !(dt > 0.0 && dt <= NAV_PERIOD_S) {
        return Err(ModelError::BadTimeStep(dt));
    }
    if !start.position.is_finite() || !start.heading_rad.is_finite() || !start.eas.is_finite() {
        return Err(ModelError::NonFinite { what: "the start state" });
    }
    if !wind.is_finite() {
        return Err(ModelError::NonFinite { what: "the wind" });
    }
    for (what, value) in [
        ("start EAS", start.eas),
        ("airspeed_cruise", params.airspeed_cruise),
        ("navl1_period", params.navl1_period),
        ("navl1_damping", params.navl1_damping),
        ("roll_limit_deg", params.roll_limit_deg),
        ("tecs_clmb_max", params.tecs_clmb_max),
        ("tecs_sink_max", params.tecs_sink_max),
    ] {
        if value.is_nan() || value <= 0.0 {
            return Err(ModelError::NotPositive { what, value });
        }
    }
    Ok(())
}

/// Fly `waypoints` (ENU metres, z above the origin) as ArduPlane does in AUTO from `start`,
/// in a steady `wind` (m/s the air moves towards), with time step `dt` (0.02 s: its control
/// rate). `acceptance_radius_m`: each waypoint's param2 (0 = ArduPlane's turn distance from
/// WP_RADIUS), one for all or one per waypoint. Ends when the last waypoint completes.
pub fn simulate(
    waypoints: &[Vec3],
    acceptance_radius_m: &[f64],
    params: &AutopilotParams,
    start: StartState,
    wind: Vec3,
    dt: f64,
) -> Result<FlownTrack, ModelError> {
    let n = waypoints.len();
    if acceptance_radius_m.len() != 1 && acceptance_radius_m.len() != n {
        return Err(ModelError::RadiiCount { waypoints: n, radii: acceptance_radius_m.len() });
    }
    check(params, &start, wind, dt)?;
    if waypoints.iter().any(|w| !w.is_finite()) || acceptance_radius_m.iter().any(|r| !r.is_finite()) {
        return Err(ModelError::NonFinite { what: "a waypoint or acceptance radius" });
    }
    let radius =
        |i: usize| if acceptance_radius_m.len() == n { acceptance_radius_m[i] } else { acceptance_radius_m[0] };
    let mut path = 0.0;
    let mut last = start.position;
    for w in waypoints {
        path += last.metric_distance(w);
        last = *w;
    }
    let limit = TIME_LIMIT_MARGIN_S + TIME_LIMIT_PER_M * path / start.eas.max(1.0);
    let mut ac = Aircraft::new(params, start, wind);
    let mut samples = Vec::with_capacity((limit.min(path / start.eas.max(1.0) * 1.3 + 60.0) / dt) as usize);
    samples.push(Sample { t: 0.0, position: ac.position(), eas: ac.eas(), bank_rad: 0.0 });
    let mut done_wps = Vec::with_capacity(n);
    let (mut flown, mut t, mut k) = (0.0, 0.0, 0u64);
    let mut i = 0;
    if n > 0 {
        ac.begin_waypoint(waypoints[0], radius(0), waypoints.get(1).copied());
    }
    while i < n {
        if t > limit {
            return Err(ModelError::NotReached { index: i, after_s: limit });
        }
        let p0 = ac.position();
        let done = ac.step(dt);
        k += 1;
        t = k as f64 * dt;
        let p1 = ac.position();
        flown += p0.metric_distance(&p1);
        samples.push(Sample { t, position: p1, eas: ac.eas(), bank_rad: ac.bank });
        if let Some((how, distance_m)) = done {
            done_wps.push(WaypointCompletion { index: i, t, position: p1, how, distance_m });
            i += 1;
            if i < n {
                ac.begin_waypoint(waypoints[i], radius(i), waypoints.get(i + 1).copied());
            }
        }
    }
    Ok(FlownTrack { samples, waypoints: done_wps, length_m: flown, duration_s: t })
}

/// The steady radius ArduPlane flies on a circle of radius `radius_m` discretised into
/// waypoints `chord_m` apart (each with `acceptance_radius_m`), at airspeed `eas` with
/// `params` (its L1 period and damping, bank limit): the mean distance from the centre over
/// the second of two turns, entered on a tangent. ~24 m more than 150 m at 22 m/s, 20 m
/// chords and NAVL1_PERIOD 15 s; the flown arc's length is this radius x the angle.
pub fn steady_circle_radius(
    radius_m: f64,
    chord_m: f64,
    eas: f64,
    acceptance_radius_m: f64,
    params: &AutopilotParams,
) -> Result<f64, ModelError> {
    for (what, value) in [("radius_m", radius_m), ("chord_m", chord_m), ("eas", eas)] {
        if value.is_nan() || value <= 0.0 || !value.is_finite() {
            return Err(ModelError::NotPositive { what, value });
        }
    }
    let dth = 2.0 * (chord_m / (2.0 * radius_m)).min(1.0).asin();
    let per_turn = ((2.0 * PI / dth).round() as usize).max(3);
    let dth = 2.0 * PI / per_turn as f64;
    let z = 100.0;
    // a left-hand circle about (0, R), entered at the origin heading east
    let wps: Vec<Vec3> = (1..=2 * per_turn)
        .map(|k| {
            let a = k as f64 * dth;
            Vec3::new(radius_m * a.sin(), radius_m - radius_m * a.cos(), z)
        })
        .collect();
    let mut p = params.clone();
    p.airspeed_cruise = eas;
    let start = StartState { position: Vec3::new(-300.0, 0.0, z), heading_rad: PI / 2.0, eas };
    let mut lead = vec![Vec3::new(0.0, 0.0, z)];
    lead.extend(wps);
    let track = simulate(&lead, &[acceptance_radius_m], &p, start, Vec3::zeros(), 0.02)?;
    let t0 = track.waypoints[1 + per_turn].t;
    let centre = Vec3::new(0.0, radius_m, z);
    let (sum, count) = track
        .samples
        .iter()
        .filter(|s| s.t >= t0)
        .fold((0.0, 0usize), |(s, c), x| (s + (x.position - centre).horizontal().norm(), c + 1));
    Ok(sum / count.max(1) as f64)
}
