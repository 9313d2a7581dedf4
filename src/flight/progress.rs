//! Where an aircraft is on its planned path, and when it will arrive there.
//!
//! The planned path is the mission's waypoint polyline (what the autopilot flies). The
//! aircraft's position is projected onto the leg the autopilot says it is flying
//! (MISSION_CURRENT names the waypoint it flies to), so the corner overshoot of a real
//! autopilot, which swings the aircraft wide of the next leg, never makes the projection
//! jump to the wrong leg; and the arc length flown only ever grows.
//!
//! The arrival prediction flies the rest of the polyline leg by leg at the commanded
//! airspeed (true airspeed from equivalent airspeed at each leg's height), in the
//! estimated wind: ground speed along a leg is the along-track wind plus what is left of
//! the true airspeed after crabbing against the cross wind (in 3D: the ground velocity is
//! along the leg and differs from the air velocity by the wind).

use crate::geometry::Vec3;

/// Below this along-track ground speed a leg counts as unflyable in the wind (the
/// prediction is then infinite: the aircraft cannot make headway).
pub const MIN_GROUND_SPEED_MPS: f64 = 0.5;

fn dot(a: Vec3, b: Vec3) -> f64 {
    a.x * b.x + a.y * b.y + a.z * b.z
}

pub use crate::plan::apmodel::eas2tas;

/// The planned path of one aircraft: polyline vertices and the cumulative length flown
/// to each (by default the chords; for an autopilot, what its flight model flew on each
/// leg, which is longer where it swings wide at corners).
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPath {
    points: Vec<Vec3>,
    cum: Vec<f64>,
    /// Height of the ENU origin above mean sea level (for true airspeed).
    origin_amsl_m: f64,
}

impl PlannedPath {
    /// `points` from the start point to the target (at least two), flown along the chords.
    pub fn new(points: Vec<Vec3>, origin_amsl_m: f64) -> PlannedPath {
        let legs: Vec<f64> = points.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        PlannedPath::with_legs(points, &legs, origin_amsl_m)
    }

    /// `points` with the length flown on each leg (one per consecutive pair; a missing or
    /// non-positive one is the chord).
    pub fn with_legs(points: Vec<Vec3>, leg_flown_m: &[f64], origin_amsl_m: f64) -> PlannedPath {
        assert!(points.len() >= 2, "a planned path has a start and an end");
        let mut cum = Vec::with_capacity(points.len());
        let mut s = 0.0;
        cum.push(0.0);
        for (i, w) in points.windows(2).enumerate() {
            let chord = (w[1] - w[0]).norm();
            s += leg_flown_m.get(i).copied().filter(|l| *l > 0.0 && l.is_finite()).unwrap_or(chord);
            cum.push(s);
        }
        PlannedPath { points, cum, origin_amsl_m }
    }

    pub fn length(&self) -> f64 {
        *self.cum.last().expect("two points")
    }

    pub fn legs(&self) -> usize {
        self.points.len() - 1
    }

    /// Arc length of vertex `i`.
    pub fn vertex_s(&self, i: usize) -> f64 {
        self.cum[i.min(self.cum.len() - 1)]
    }

    /// Point at arc length `s`.
    pub fn point_at(&self, s: f64) -> Vec3 {
        let s = s.clamp(0.0, self.length());
        let i = self.leg_at(s);
        let l = self.cum[i + 1] - self.cum[i];
        let u = if l > 0.0 { (s - self.cum[i]) / l } else { 0.0 };
        self.points[i] + (self.points[i + 1] - self.points[i]) * u
    }

    /// The leg containing arc length `s`.
    pub fn leg_at(&self, s: f64) -> usize {
        match self.cum.binary_search_by(|c| c.total_cmp(&s)) {
            Ok(i) => i.min(self.legs() - 1),
            Err(i) => i.saturating_sub(1).min(self.legs() - 1),
        }
    }

    /// Arc length of the point of leg `leg` closest to `p`.
    pub fn project_on_leg(&self, leg: usize, p: Vec3) -> f64 {
        let leg = leg.min(self.legs() - 1);
        let (a, b) = (self.points[leg], self.points[leg + 1]);
        let d = b - a;
        let l2 = dot(d, d);
        let u = if l2 > 0.0 { (dot(p - a, d) / l2).clamp(0.0, 1.0) } else { 0.0 };
        self.cum[leg] + u * (self.cum[leg + 1] - self.cum[leg])
    }

    /// Seconds to fly from arc length `s` to the end at equivalent airspeed `eas_mps` in
    /// `wind` (ENU m/s; its vertical part is ignored). Infinite if a leg cannot be flown
    /// against the wind.
    pub fn time_to_go(&self, s: f64, eas_mps: f64, wind: Vec3) -> f64 {
        let s = s.clamp(0.0, self.length());
        let mut t = 0.0;
        for i in self.leg_at(s)..self.legs() {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let len = self.cum[i + 1] - self.cum[i];
            let from = (s - self.cum[i]).max(0.0);
            let rest = len - from;
            if rest <= 0.0 || len <= 0.0 {
                continue;
            }
            let chord = (b - a).norm();
            if chord <= 0.0 {
                continue;
            }
            let d = (b - a) * (1.0 / chord);
            let tas = eas_mps * eas2tas(self.origin_amsl_m + 0.5 * (a.z + b.z));
            // Ground speed g along the leg: |g d - wind| = tas, the larger root.
            let w = Vec3::new(wind.x, wind.y, 0.0);
            let along = dot(w, d);
            let disc = along * along - dot(w, w) + tas * tas;
            let gs = if disc < 0.0 { 0.0 } else { along + disc.sqrt() };
            if gs < MIN_GROUND_SPEED_MPS {
                return f64::INFINITY;
            }
            t += rest / gs;
        }
        t
    }

    /// The equivalent airspeed in `[lo, hi]` at which the rest of the path from `s` takes
    /// `want_s` seconds in `wind`, or the bound that comes closest.
    pub fn airspeed_for(&self, s: f64, want_s: f64, wind: Vec3, lo: f64, hi: f64) -> f64 {
        if self.time_to_go(s, hi, wind) >= want_s {
            return hi;
        }
        if self.time_to_go(s, lo, wind) <= want_s {
            return lo;
        }
        let (mut a, mut b) = (lo, hi); // time(a) > want >= time(b)
        for _ in 0..60 {
            let m = 0.5 * (a + b);
            if self.time_to_go(s, m, wind) > want_s { a = m } else { b = m }
        }
        0.5 * (a + b)
    }
}

/// Follows one aircraft along its planned path.
#[derive(Debug, Clone, PartialEq)]
pub struct ProgressTracker {
    path: PlannedPath,
    s: f64,
}

impl ProgressTracker {
    pub fn new(path: PlannedPath) -> Self {
        ProgressTracker { path, s: 0.0 }
    }

    pub fn path(&self) -> &PlannedPath {
        &self.path
    }

    /// Arc length flown so far.
    pub fn s(&self) -> f64 {
        self.s
    }

    pub fn remaining(&self) -> f64 {
        self.path.length() - self.s
    }

    /// A new position `p`; `to_vertex` is the polyline vertex the autopilot flies to (from
    /// MISSION_CURRENT), if known. Returns the arc length flown, which never decreases.
    pub fn update(&mut self, p: Vec3, to_vertex: Option<usize>) -> f64 {
        let s = match to_vertex {
            // Flying to vertex v: on leg v-1; the autopilot has reached every vertex before.
            Some(v) if v >= 1 => {
                let leg = (v - 1).min(self.path.legs() - 1);
                self.path.project_on_leg(leg, p).max(self.path.vertex_s(leg))
            }
            Some(_) => 0.0,
            // Without the autopilot's word, the legs near the last known position.
            None => {
                let leg = self.path.leg_at(self.s);
                (leg.saturating_sub(1)..=(leg + 1).min(self.path.legs() - 1))
                    .map(|l| (l, self.path.project_on_leg(l, p)))
                    .min_by(|a, b| {
                        let da = (self.path.point_at(a.1) - p).norm();
                        let db = (self.path.point_at(b.1) - p).norm();
                        da.total_cmp(&db)
                    })
                    .map_or(self.s, |x| x.1)
            }
        };
        self.s = self.s.max(s);
        self.s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> PlannedPath {
        PlannedPath::new(
            vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(1000.0, 0.0, 0.0), Vec3::new(1000.0, 1000.0, 0.0)],
            0.0,
        )
    }

    #[test]
    fn flown_leg_lengths_stretch_the_path() {
        let p = PlannedPath::with_legs(square().points.clone(), &[1000.0, 1100.0], 0.0);
        assert_eq!(p.length(), 2100.0);
        // Half way along the second chord is half way along what is flown there.
        assert_eq!(p.project_on_leg(1, Vec3::new(1000.0, 500.0, 0.0)), 1550.0);
    }

    #[test]
    fn projection_follows_the_autopilots_leg_and_never_goes_back() {
        let mut t = ProgressTracker::new(square());
        assert_eq!(t.update(Vec3::new(300.0, 5.0, 0.0), Some(1)), 300.0);
        // Overshooting the corner: beyond the first leg's end, still flying to vertex 1.
        assert_eq!(t.update(Vec3::new(1040.0, -30.0, 0.0), Some(1)), 1000.0);
        // Now on leg 2 but swung wide behind the corner: clamped to the corner.
        assert_eq!(t.update(Vec3::new(1030.0, -10.0, 0.0), Some(2)), 1000.0);
        assert_eq!(t.update(Vec3::new(1010.0, 250.0, 0.0), Some(2)), 1250.0);
        // A stray sample behind does not move it back.
        assert_eq!(t.update(Vec3::new(1000.0, 100.0, 0.0), Some(2)), 1250.0);
        assert_eq!(t.remaining(), 750.0);
        // Without MISSION_CURRENT the nearest of the neighbouring legs.
        assert_eq!(t.update(Vec3::new(1002.0, 400.0, 0.0), None), 1400.0);
    }

    #[test]
    fn time_to_go_in_wind_and_the_airspeed_that_makes_a_time() {
        let p = square();
        // No wind: length over true airspeed.
        let k = eas2tas(0.0);
        assert!((p.time_to_go(0.0, 20.0, Vec3::new(0.0, 0.0, 0.0)) - 100.0 / k).abs() < 1e-9);
        // 5 m/s from the west (blowing east): leg 1 at tas + 5, leg 2 crabbing at sqrt(tas^2-25).
        let w = Vec3::new(5.0, 0.0, 0.0);
        let tas = 20.0 * k;
        let want = 1000.0 / (tas + 5.0) + 1000.0 / (tas * tas - 25.0).sqrt();
        assert!((p.time_to_go(0.0, 20.0, w) - want).abs() < 1e-9);
        // The airspeed for a time, and the bounds when it cannot be made.
        let v = p.airspeed_for(500.0, 70.0, w, 15.0, 25.0);
        assert!((p.time_to_go(500.0, v, w) - 70.0).abs() < 1e-6, "{v}");
        assert_eq!(p.airspeed_for(0.0, 10.0, w, 15.0, 25.0), 25.0);
        assert_eq!(p.airspeed_for(0.0, 1000.0, w, 15.0, 25.0), 15.0);
        // A wind stronger than the airspeed: no headway.
        assert!(p.time_to_go(0.0, 20.0, Vec3::new(-30.0, 0.0, 0.0)).is_infinite());
        // Higher up the same equivalent airspeed is faster.
        let high = PlannedPath::new(vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(1000.0, 0.0, 0.0)], 1000.0);
        assert!(high.time_to_go(0.0, 20.0, Vec3::new(0.0, 0.0, 0.0)) < 50.0 / 1.04);
    }
}
