//! The mission as it stands in the air: each UAV's state predicted to the common start.
//!
//! The aircraft keep flying while the plan is made and uploaded, so the plan starts where
//! each one *will be* at the start moment: its motion fitted to its recent track (a loiter
//! circle flown at its airspeed in the wind, or straight on) carried on for the lead time
//! (on its own clock, which runs faster than the wall clock in SITL).
//! Also what the stages read of a vehicle's state: its track, its clock, a wait for a state.

use crate::geometry::Vec3;
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::scenario::Scenario;
use crate::vehicle::{Position, VehicleHandle, VehicleState};
use tokio::time::Instant;

/// Below this ground speed the velocity says nothing about the course.
pub const MIN_COURSE_SPEED_MPS: f64 = 2.0;
/// How much recent track a motion fit looks at (vehicle seconds).
pub const FIT_WINDOW_S: f64 = 12.0;
/// A track counts as circling when it is fitted by a circle this well (RMS of the radial
/// misfit, at least `CIRCLE_FIT_TOL_M` or this share of the radius) over at least
/// `MIN_CIRCLE_SWEEP_RAD` of arc, turning one way throughout.
pub const CIRCLE_FIT_TOL_M: f64 = 2.0;
pub const CIRCLE_FIT_TOL_SHARE: f64 = 0.03;
pub const MIN_CIRCLE_SWEEP_RAD: f64 = 1.0;
/// Circles outside this radius range are taken for straight flight (GPS noise on a line
/// fits huge circles; nothing flies tighter than the low end).
pub const CIRCLE_RADIUS_RANGE_M: (f64, f64) = (10.0, 3000.0);

/// Largest vertical speed that counts as level flight, m/s.
pub const MAX_LEVEL_VZ_MPS: f64 = 1.0;

/// One position sample in the mission's ENU frame, on the vehicle's own clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    pub t_s: f64,
    pub p: Vec3,
    /// ENU velocity, m/s.
    pub v: Vec3,
}

/// How an aircraft is moving, fitted to its recent track, for predicting where it will be
/// at the start: an aircraft waiting for a plan is loitering (`fly` holds it in LOITER),
/// and a straight-line prediction of a loiter is off by a circle's diameter within seconds.
/// Heights are held: `fly` only plans from level flight ([`MAX_LEVEL_VZ_MPS`]), and an
/// autopilot waiting for a plan holds its altitude, where extrapolating a small climb rate
/// over the lead time would invent one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// Straight on at the last sample's horizontal velocity, at its height.
    Straight { last: TrackPoint },
    /// On a horizontal circle about `center` (its z is ignored), phase `phase` at `t_s`, at
    /// height `z`. The autopilot holds its airspeed round the circle, so in wind the ground
    /// speed, and with it the angular rate, changes with the phase: the aircraft flies
    /// `airspeed` (m/s, horizontal) through the air moving at `wind` (east, north, m/s; the
    /// direction it blows to). `omega` is the mean angular rate over the fit (rad/s,
    /// positive = counter-clockwise seen from above, ENU): its sign is the direction.
    Circling { center: Vec3, radius: f64, omega: f64, phase: f64, t_s: f64, z: f64, airspeed: f64, wind: [f64; 2] },
}

/// Largest step of the phase integration of a circling motion, seconds.
const PHASE_STEP_S: f64 = 0.1;
/// The phase a circling motion is anchored at: the mean over the samples of this last
/// stretch of the track, each carried to the last sample's time (vehicle seconds).
const PHASE_ANCHOR_S: f64 = 1.0;
/// A wind fitted from the velocities (the ground velocities of a constant airspeed lie on a
/// circle about the wind) is trusted when they fit that circle this well (RMS, m/s) and
/// the wind is below this share of the airspeed; otherwise the circle is flown at the mean
/// ground speed.
const WIND_FIT_TOL_MPS: f64 = 1.0;
const MAX_WIND_SHARE: f64 = 0.8;

impl Motion {
    /// Fit the samples of the last [`FIT_WINDOW_S`] (oldest first). `None` without samples.
    pub fn fit(track: &[TrackPoint]) -> Option<Motion> {
        let last = *track.last()?;
        let window: Vec<TrackPoint> =
            track.iter().copied().filter(|s| s.t_s >= last.t_s - FIT_WINDOW_S && s.t_s <= last.t_s).collect();
        Some(circle_fit(&window).unwrap_or(Motion::Straight { last }))
    }

    /// Position and velocity at vehicle time `t_s`.
    pub fn at(&self, t_s: f64) -> (Vec3, Vec3) {
        match *self {
            Motion::Straight { last } => {
                let v = Vec3::new(last.v.x, last.v.y, 0.0);
                (last.p + v * (t_s - last.t_s), v)
            }
            Motion::Circling { center, radius, z, .. } => {
                let a = self.phase_at(t_s);
                let p = Vec3::new(center.x + radius * a.cos(), center.y + radius * a.sin(), z);
                let (tx, ty) = self.tangent(a);
                let vg = self.ground_speed(a);
                (p, Vec3::new(tx * vg, ty * vg, 0.0))
            }
        }
    }

    /// The unit tangent in the direction of flight at phase `a` (circling only).
    fn tangent(&self, a: f64) -> (f64, f64) {
        let dir = match *self {
            Motion::Circling { omega, .. } => omega.signum(),
            Motion::Straight { .. } => 1.0,
        };
        (-a.sin() * dir, a.cos() * dir)
    }

    /// Ground speed at phase `a` of a circle flown at constant airspeed in the wind: the
    /// ground velocity is along the tangent, airspeed x heading + wind, so
    /// `vg = w_t + sqrt(va^2 - w_n^2)` (w_t, w_n: the wind along the tangent and across it).
    fn ground_speed(&self, a: f64) -> f64 {
        let Motion::Circling { airspeed, wind, .. } = *self else { return 0.0 };
        let (tx, ty) = self.tangent(a);
        let wt = wind[0] * tx + wind[1] * ty;
        let wn = wind[0] * a.cos() + wind[1] * a.sin();
        let across = (airspeed * airspeed - wn * wn).max(0.0).sqrt();
        (wt + across).max(0.1 * airspeed)
    }

    /// The phase at vehicle time `t_s` (circling only): the angular rate is the ground speed
    /// over the radius, integrated (RK4) from the fit's time.
    fn phase_at(&self, t_s: f64) -> f64 {
        let Motion::Circling { radius, omega, phase, t_s: t0, .. } = *self else { return 0.0 };
        let dir = omega.signum();
        let rate = |a: f64| dir * self.ground_speed(a) / radius;
        let span = t_s - t0;
        let steps = (span.abs() / PHASE_STEP_S).ceil().max(1.0);
        let h = span / steps;
        let mut a = phase;
        for _ in 0..steps as usize {
            let k1 = rate(a);
            let k2 = rate(a + 0.5 * h * k1);
            let k3 = rate(a + 0.5 * h * k2);
            let k4 = rate(a + h * k3);
            a += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        a
    }
}

/// A circle through the horizontal track (algebraic least squares), with the angular rate
/// from a least-squares line through the unwrapped phase; `None` unless it fits well.
fn circle_fit(w: &[TrackPoint]) -> Option<Motion> {
    if w.len() < 6 {
        return None;
    }
    let n = w.len() as f64;
    let pts: Vec<(f64, f64)> = w.iter().map(|s| (s.p.x, s.p.y)).collect();
    let (cx, cy, radius) = kasa(&pts)?;
    if !radius.is_finite() || radius < CIRCLE_RADIUS_RANGE_M.0 || radius > CIRCLE_RADIUS_RANGE_M.1 {
        return None;
    }
    let center = Vec3::new(cx, cy, 0.0);
    let misfit =
        (w.iter().map(|s| ((s.p.x - center.x).hypot(s.p.y - center.y) - radius).powi(2)).sum::<f64>() / n).sqrt();
    if misfit > CIRCLE_FIT_TOL_M.max(CIRCLE_FIT_TOL_SHARE * radius) {
        return None;
    }
    // Unwrapped phases; every step must turn the same way.
    let mut phases = Vec::with_capacity(w.len());
    let mut prev: Option<f64> = None;
    let mut sign = 0.0;
    for s in w {
        let raw = (s.p.y - center.y).atan2(s.p.x - center.x);
        let a = match prev {
            None => raw,
            Some(p) => {
                let mut d = raw - p.rem_euclid(std::f64::consts::TAU);
                d = (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
                if d.abs() > 1e-9 {
                    if sign == 0.0 {
                        sign = d.signum();
                    } else if d.signum() != sign {
                        return None;
                    }
                }
                p + d
            }
        };
        phases.push(a);
        prev = Some(a);
    }
    let sweep = (phases.last()? - phases[0]).abs();
    if sweep < MIN_CIRCLE_SWEEP_RAD {
        return None;
    }
    // phase = a + omega t, least squares.
    let t0 = w.last()?.t_s;
    let (st, sp) = (w.iter().map(|s| s.t_s - t0).sum::<f64>() / n, phases.iter().sum::<f64>() / n);
    let (mut num, mut den) = (0.0, 0.0);
    for (s, a) in w.iter().zip(&phases) {
        num += (s.t_s - t0 - st) * (a - sp);
        den += (s.t_s - t0 - st).powi(2);
    }
    if den <= 0.0 {
        return None;
    }
    let omega = num / den;
    let (airspeed, wind) = wind_fit(w);
    let z = w.last()?.p.z;
    let from = |phase: f64, t_s: f64| Motion::Circling { center, radius, omega, phase, t_s, z, airspeed, wind };
    // The phase at t0: the mean of the last stretch's phases, each carried to t0.
    let carried: Vec<f64> = w
        .iter()
        .zip(&phases)
        .filter(|(s, _)| s.t_s >= t0 - PHASE_ANCHOR_S)
        .map(|(s, &a)| from(a, s.t_s).phase_at(t0))
        .collect();
    Some(from(carried.iter().sum::<f64>() / carried.len() as f64, t0))
}

/// The airspeed and the wind of a circling track: its horizontal ground velocities, at a
/// constant airspeed, lie on a circle about the wind whose radius is the airspeed (a fit
/// like the track's). Without a good fit: the mean ground speed in still air.
fn wind_fit(w: &[TrackPoint]) -> (f64, [f64; 2]) {
    let n = w.len() as f64;
    let mean_speed = w.iter().map(|s| s.v.x.hypot(s.v.y)).sum::<f64>() / n;
    let still = (mean_speed, [0.0, 0.0]);
    let pts: Vec<(f64, f64)> = w.iter().map(|s| (s.v.x, s.v.y)).collect();
    let Some((cx, cy, va)) = kasa(&pts) else { return still };
    let misfit = (pts.iter().map(|(x, y)| ((x - cx).hypot(y - cy) - va).powi(2)).sum::<f64>() / n).sqrt();
    if !va.is_finite() || misfit > WIND_FIT_TOL_MPS || cx.hypot(cy) > MAX_WIND_SHARE * va {
        return still;
    }
    (va, [cx, cy])
}

/// A circle through points (algebraic least squares, Kasa): centre and radius.
fn kasa(pts: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    let n = pts.len() as f64;
    // Centred coordinates keep the normal equations well conditioned far from the origin.
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    // Minimise sum (x^2 + y^2 + D x + E y + F)^2 over D, E, F.
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for &(x, y) in pts {
        let (x, y) = (x - mx, y - my);
        let row = [x, y, 1.0];
        let b = -(x * x + y * y);
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += row[i] * row[j];
            }
            r[i] += row[i] * b;
        }
    }
    let [d, e, f] = solve3(m, r)?;
    let (cx, cy) = (-d / 2.0, -e / 2.0);
    let radius = (cx * cx + cy * cy - f).sqrt();
    radius.is_finite().then_some((cx + mx, cy + my, radius))
}

/// Solve a 3x3 linear system by Cramer's rule; `None` if singular.
fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    let scale = m.iter().flatten().fold(0.0f64, |a, b| a.max(b.abs()));
    if d.abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut a = m;
        for i in 0..3 {
            a[i][k] = r[i];
        }
        *o = det(a) / d;
    }
    Some(out)
}

/// The vehicle's recent track in the mission frame.
pub fn track_of(enu: &EnuFrame, s: &VehicleState) -> Vec<TrackPoint> {
    s.track.iter().map(|p| track_point(enu, &fix_of(p), p.time_boot_ms as f64 / 1e3)).collect()
}

/// Vehicle time (s since boot) now, from its latest position sample and the clock rate.
pub fn vehicle_now(s: &VehicleState, rate: f64, at: std::time::Instant) -> Option<f64> {
    let p = s.position.as_ref()?;
    Some(p.time_boot_ms as f64 / 1e3 + rate * at.saturating_duration_since(p.received).as_secs_f64())
}

/// Wait until `ok` holds of the vehicle's state, or `deadline`; whether it held.
pub async fn wait_until(h: &VehicleHandle, deadline: Instant, ok: impl Fn(&VehicleState) -> bool) -> bool {
    let mut rx = h.state();
    loop {
        if ok(&rx.borrow_and_update()) {
            return true;
        }
        match tokio::time::timeout_at(deadline, rx.changed()).await {
            Ok(Ok(())) => continue,
            _ => return ok(&rx.borrow()),
        }
    }
}

/// The ENU track point of a position sample.
pub fn track_point(enu: &EnuFrame, fix: &LiveFix, t_s: f64) -> TrackPoint {
    let p = enu.to_enu(Geodetic::new(fix.lat_deg, fix.lon_deg, fix.alt_amsl_m));
    let [n, e, d] = fix.vel_ned_mps;
    TrackPoint { t_s, p, v: Vec3::new(e, n, -d) }
}

/// What telemetry says of one UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveFix {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_amsl_m: f64,
    /// North, east, down, m/s.
    pub vel_ned_mps: [f64; 3],
    /// Heading from the autopilot, if it reports one.
    pub heading_deg: Option<f64>,
}

/// What a position sample says of a vehicle's position and course.
pub fn fix_of(p: &Position) -> LiveFix {
    LiveFix {
        lat_deg: p.lat_deg,
        lon_deg: p.lon_deg,
        alt_amsl_m: p.alt_amsl_m,
        vel_ned_mps: [p.vel_ned_m_s[0] as f64, p.vel_ned_m_s[1] as f64, p.vel_ned_m_s[2] as f64],
        heading_deg: p.heading_deg.map(f64::from),
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LiveError {
    #[error(
        "uav \"{uav}\" will be at [{x:.1}, {y:.1}, {z:.1}] (ENU) at the start, outside the mission bounds",
        x = at.x, y = at.y, z = at.z
    )]
    OutOfBounds { uav: String, at: Vec3 },
    #[error(
        "uav \"{uav}\" will be {distance_m:.1} m from obstacle[{obstacle}] at the start, closer than its clearance"
    )]
    TooClose { uav: String, obstacle: usize, distance_m: f64 },
}

/// Course over ground (degrees from north, clockwise) of an ENU velocity; below
/// [`MIN_COURSE_SPEED_MPS`] the autopilot's heading, if it reports one.
pub fn course_deg(v: Vec3, heading_deg: Option<f64>) -> Option<f64> {
    if v.x.hypot(v.y) >= MIN_COURSE_SPEED_MPS {
        Some(v.x.atan2(v.y).to_degrees().rem_euclid(360.0))
    } else {
        heading_deg
    }
}

/// A copy of `scenario` with the given UAVs moved to their predicted start states
/// (`None` keeps the file's position and heading), checked against bounds and obstacles.
pub fn live_scenario(scenario: &Scenario, starts: &[Option<(Vec3, Option<f64>)>]) -> Result<Scenario, LiveError> {
    let mut s = scenario.clone();
    for (u, start) in s.uavs.iter_mut().zip(starts) {
        let Some((p, course)) = *start else { continue };
        if !scenario.bounds.contains(p) {
            return Err(LiveError::OutOfBounds { uav: u.id.clone(), at: p });
        }
        for (i, o) in scenario.obstacles.iter().enumerate() {
            let d = o.distance_to_point(p);
            if d < u.aircraft.clearance_m {
                return Err(LiveError::TooClose { uav: u.id.clone(), obstacle: i, distance_m: d });
            }
        }
        u.position = p;
        if let Some(c) = course {
            u.heading_deg = c;
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle_track(center: Vec3, r: f64, omega: f64, n: usize, dt: f64, noise: f64) -> Vec<TrackPoint> {
        let mut rng = 12345u64;
        let mut jitter = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * noise
        };
        (0..n)
            .map(|i| {
                let t = 100.0 + i as f64 * dt;
                let a = 0.3 + omega * (t - 100.0);
                TrackPoint {
                    t_s: t,
                    p: Vec3::new(center.x + r * a.cos() + jitter(), center.y + r * a.sin() + jitter(), 200.0),
                    v: Vec3::new(-a.sin() * r * omega, a.cos() * r * omega, 0.0),
                }
            })
            .collect()
    }

    #[test]
    fn a_loiter_is_predicted_along_its_circle() {
        // 80 m loiter at 22 m/s, clockwise, 10 Hz samples with 0.5 m noise: 40 s ahead
        // (one and a half turns) the prediction is within a few metres.
        let (c, r) = (Vec3::new(3000.0, -2000.0, 0.0), 80.0);
        let omega = -22.0 / r;
        let track = circle_track(c, r, omega, 120, 0.1, 0.5);
        let m = Motion::fit(&track).unwrap();
        assert!(matches!(m, Motion::Circling { .. }), "{m:?}");
        let t = track.last().unwrap().t_s + 40.0;
        let a = 0.3 + omega * (t - 100.0);
        let truth = Vec3::new(c.x + r * a.cos(), c.y + r * a.sin(), 200.0);
        let (p, v) = m.at(t);
        assert!(p.metric_distance(&truth) < 3.0, "{p:?} vs {truth:?}");
        assert!((v.norm() - 22.0).abs() < 0.2, "{v:?}");
        // Straight flight stays straight.
        let line: Vec<TrackPoint> = (0..50)
            .map(|i| TrackPoint {
                t_s: i as f64 * 0.2,
                p: Vec3::new(10.0 * i as f64 * 0.2, 5.0, 100.0),
                v: Vec3::new(10.0, 0.0, 0.0),
            })
            .collect();
        let m = Motion::fit(&line).unwrap();
        assert!(matches!(m, Motion::Straight { .. }), "{m:?}");
        assert!(m.at(20.0).0.metric_distance(&Vec3::new(200.0, 5.0, 100.0)) < 1e-9);
        // A short arc (less than a radian) is not trusted as a circle.
        let short = circle_track(c, r, omega, 30, 0.1, 0.0);
        assert!(matches!(Motion::fit(&short).unwrap(), Motion::Straight { .. }));
    }

    /// A loiter flown at constant airspeed in a steady wind, sampled at 10 Hz: the ground
    /// track is the circle, the ground speed `w_t + sqrt(va^2 - w_n^2)` (integrated here in
    /// fine steps, independently of the model).
    fn windy_loiter(c: Vec3, r: f64, va: f64, wind: [f64; 2], cw: bool, seconds: f64) -> Vec<(f64, f64, Vec3, Vec3)> {
        let dir = if cw { -1.0 } else { 1.0 };
        let (mut a, mut t, dt) = (0.7f64, 0.0, 0.001);
        let mut out = Vec::new();
        let mut next = 0.0;
        while t <= seconds + 1e-9 {
            let (tx, ty) = (-a.sin() * dir, a.cos() * dir);
            let wt = wind[0] * tx + wind[1] * ty;
            let wn = wind[0] * a.cos() + wind[1] * a.sin();
            let vg = wt + (va * va - wn * wn).sqrt();
            if t >= next - 1e-9 {
                let p = Vec3::new(c.x + r * a.cos(), c.y + r * a.sin(), 150.0);
                out.push((t, a, p, Vec3::new(tx * vg, ty * vg, 0.0)));
                next += 0.1;
            }
            a += dir * vg / r * dt;
            t += dt;
        }
        out
    }

    #[test]
    fn a_loiter_in_wind_is_predicted_with_its_ground_speed_round_the_circle() {
        // What ArduPlane SITL flew in 6 m/s of wind from the north: WP_LOITER_RAD 80 flown
        // at about 103 m, 23 m/s, ground speed 17..30 m/s round the circle.
        let (c, r, va, wind) = (Vec3::new(450.0, 320.0, 0.0), 103.0, 23.1, [0.3, -6.4]);
        let truth = windy_loiter(c, r, va, wind, true, 60.0);
        let mut rng = 99u64;
        let mut jitter = |amp: f64| {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * amp
        };
        // Fit on every 12.8 s window of the first 20 s, predict 40 s ahead (a 4 s lead at
        // 10x): within a few metres, where a constant angular rate is off by tens of metres.
        for end in [128usize, 150, 170, 200] {
            let track: Vec<TrackPoint> = truth[end - 128..end]
                .iter()
                .map(|&(t, _, p, v)| TrackPoint {
                    t_s: t,
                    p: p + Vec3::new(jitter(0.3), jitter(0.3), 0.0),
                    v: v + Vec3::new(jitter(0.1), jitter(0.1), 0.0),
                })
                .collect();
            let m = Motion::fit(&track).unwrap();
            let Motion::Circling { center, radius, omega, airspeed, wind: w, .. } = m else { panic!("{m:?}") };
            assert!(omega < 0.0, "clockwise: {omega}");
            assert!(center.metric_distance(&c) < 1.0 && (radius - r).abs() < 1.0, "{center:?} {radius}");
            assert!((airspeed - va).abs() < 0.3 && (w[0] - wind[0]).hypot(w[1] - wind[1]) < 0.3, "{airspeed} {w:?}");
            let last = track.last().unwrap();
            let (t_truth, _, p_truth, v_truth) = truth[end - 1 + 400];
            let (p, v) = m.at(t_truth);
            let err = p.metric_distance(&p_truth);
            assert!(err < 5.0, "window ending {:.1} s: {err:.1} m off", last.t_s);
            assert!((v - v_truth).norm() < 0.5, "{v:?} vs {v_truth:?}");
            let a_last = (last.p.y - center.y).atan2(last.p.x - center.x) + omega * (t_truth - last.t_s);
            let constant_rate = Vec3::new(center.x + radius * a_last.cos(), center.y + radius * a_last.sin(), 150.0);
            assert!(constant_rate.metric_distance(&p_truth) > 20.0, "the wind matters here");
        }
    }

    #[test]
    fn prediction_follows_the_velocity() {
        let enu = EnuFrame::new(Geodetic::new(22.3, 87.3, 50.0));
        let g = enu.to_geodetic(Vec3::new(100.0, 200.0, 150.0));
        let fix = LiveFix {
            lat_deg: g.lat,
            lon_deg: g.lon,
            alt_amsl_m: g.alt,
            vel_ned_mps: [10.0, 10.0, -1.0],
            heading_deg: None,
        };
        let tp = track_point(&enu, &fix, 5.0);
        let (p, v) = Motion::Straight { last: tp }.at(15.0);
        assert!(p.metric_distance(&Vec3::new(200.0, 300.0, 150.0)) < 1e-3, "{p:?}");
        assert!((course_deg(v, None).unwrap() - 45.0).abs() < 1e-9);
        assert_eq!(course_deg(Vec3::new(0.0, 0.1, 0.0), Some(270.0)), Some(270.0));
    }
}
