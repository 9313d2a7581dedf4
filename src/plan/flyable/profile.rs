//! The altitude of a flat path (autopilot guidance), apart from its route: the smoothing
//! fixes the ground track (lines and turns), this file gives it heights within the
//! climb and sink gradients and the clearance (`../shared/design/altitude.md`):
//!
//! 1. **Corridor.** Along the ground track, sampled every [`PROFILE_STEP_M`], the free
//!    altitudes the obstacles leave (exact vertical chords, [`Obstacle::forbidden_span`])
//!    inside the box; of them the interval holding the route's own altitude, so the route
//!    keeps the side (above or below) it passes each obstacle on.
//! 2. **Bands.** Forward from the UAV's altitude, the heights reachable within the
//!    gradients (on a turn, over its arcs' length: a turn climbs from its entry to its exit,
//!    [`Turn::rise`]); backward from the target's, the heights
//!    from which the target is still reachable. Their intersection is empty nowhere exactly
//!    when a profile exists on this ground track.
//! 3. **Profile.** From the UAV's altitude, each step toward the straight ramp to the
//!    target's, clamped into the feasible band and the gradient step; then, per line,
//!    the fewest breakpoints within [`PROFILE_SIMPLIFY_M`] (Douglas-Peucker), which become
//!    waypoints on the line (the ground track does not change).
//!
//! When the bands do not meet, the climb does not fit the run: [`ProfileError`] says where,
//! how much height and how much run, in numbers ([`super::helix`] then adds run).
//!
//! [`Obstacle::forbidden_span`]: crate::geometry::Obstacle::forbidden_span

use super::altitudes::{Set, contains, free_set, free_sets, grown, meet, nearest, show, with_point};
use super::envelope::{ProfileError, SlopeLimits};
use super::smooth::{SmoothedPath, Turn};
use super::transitions::{self, Corner, CornerShape, TransitionKind};
use crate::geometry::{ObstacleIndex, Segment, Vec3};
use crate::scenario::{Aircraft, Bounds};

/// Largest ground distance between two samples of the corridor, metres.
pub const PROFILE_STEP_M: f64 = 5.0;
/// Largest height difference between the simplified profile and the sampled one, metres.
pub const PROFILE_SIMPLIFY_M: f64 = 0.5;
/// The corridor keeps this much beyond the clearance: half a sample step (the track between
/// two samples is at most that far from one of them), the simplification, and a metre.
pub const PROFILE_EXTRA_MARGIN_M: f64 = PROFILE_STEP_M / 2.0 + PROFILE_SIMPLIFY_M + 1.0;
/// One corridor sample.
#[derive(Debug, Clone)]
struct Sample<'g> {
    /// Ground distance from the UAV along the track.
    s: f64,
    /// Segment (waypoint `seg` to `seg + 1`) and ground distance from waypoint `seg`.
    seg: usize,
    d: f64,
    x: f64,
    y: f64,
    /// The free altitudes there.
    free: &'g Set,
}

/// The samples of a flat path's polyline ground track with the free altitudes at each, and
/// per interval whether it is inside a turn's entry and exit, and the share of the
/// gradients it may use there.
struct Corridor<'g> {
    samples: Vec<Sample<'g>>,
    level: Vec<bool>,
    /// Per interval: 1 on a line; in a turn, its arcs' length over the polyline extent it
    /// spans (`e + x`, at most 1): a climbing turn spreads its rise over its arcs, which
    /// are shorter than the corner they cut.
    share: Vec<f64>,
}

/// Per waypoint, the share of the gradients its turn's polyline extent may use (see
/// [`Corridor::share`]; 0 for level turns).
fn turn_shares(path: &SmoothedPath, turns: TurnHeights) -> Vec<f64> {
    let mut out = vec![1.0; path.waypoints.len()];
    for t in &path.turns {
        let extent = t.transition.e + t.transition.x;
        let arcs: f64 = t.transition.arcs.iter().map(|a| a.turn_length()).sum();
        out[t.waypoint] = match turns {
            TurnHeights::Climbing if extent > 0.0 => (arcs / extent).clamp(0.0, 1.0),
            _ => 0.0,
        };
    }
    out
}

/// Turn entry (`e`) before and exit (`x`) after each waypoint, horizontal metres.
fn turn_extents(path: &SmoothedPath) -> (Vec<f64>, Vec<f64>) {
    let n = path.waypoints.len();
    let (mut e, mut x) = (vec![0.0; n], vec![0.0; n]);
    for t in &path.turns {
        e[t.waypoint] = t.transition.e;
        x[t.waypoint] = t.transition.x;
    }
    (e, x)
}

/// The free altitudes along a flat path's ground track, once for every profile fitted to
/// it: the track (the polyline without its straight corners, with the turns' extents) is
/// the same whatever heights its ends are given (a helix moves only those) and whether its
/// turns climb. Made by [`ground`]; [`fit_either_in`] and [`fit_altitudes_in`] use it.
pub struct Ground {
    /// Per sample: ground distance from the UAV, segment, distance along it, position, and
    /// the free altitudes with the corridor's margin and with the clearance alone.
    samples: Vec<GroundSample>,
    /// Per interval: whether it is in a turn's entry or exit, and that turn's waypoint.
    turn_of: Vec<Option<usize>>,
    /// The ground positions of the waypoints it was sampled on.
    track: Vec<(f64, f64)>,
}

struct GroundSample {
    s: f64,
    seg: usize,
    d: f64,
    x: f64,
    y: f64,
    wide: Set,
    tight: Set,
}

/// The [`Ground`] of flat path `path` in `obstacles` and `bounds` at `clearance`.
pub fn ground(path: &SmoothedPath, obstacles: &ObstacleIndex, clearance: f64, bounds: &Bounds) -> Ground {
    let base = without_straight_corners(path);
    let w = &base.waypoints;
    let (e, x) = turn_extents(&base);
    let margin = clearance + PROFILE_EXTRA_MARGIN_M;
    let floor = if bounds.min.z.is_finite() { bounds.min.z } else { -1e9 };
    let ceil = if bounds.max.z.is_finite() { bounds.max.z } else { 1e9 };
    let mut samples = Vec::new();
    let mut turn_of = Vec::new();
    let mut s0 = 0.0;
    for i in 0..w.len() - 1 {
        let (a, b) = (w[i], w[i + 1]);
        let len = (b - a).xy().norm();
        let q = if len > 0.0 { (b - a).xy() / len } else { nalgebra::Vector2::zeros() };
        let near = obstacles.ground_leg(a, b, margin);
        // Pieces of the segment: exit of the turn at `a`, the line, entry of the turn at `b`.
        let x0 = x[i].clamp(0.0, len);
        let e1 = (len - e[i + 1]).clamp(x0, len);
        let pieces = [(0.0, x0, Some(i)), (x0, e1, None), (e1, len, Some(i + 1))];
        let push = |d: f64, samples: &mut Vec<GroundSample>| {
            let (px, py) = (a.x + q.x * d, a.y + q.y * d);
            let (wide, tight) = free_sets(obstacles, near.at(d), (px, py), (margin, clearance), (floor, ceil));
            samples.push(GroundSample { s: s0 + d, seg: i, d, x: px, y: py, wide, tight });
        };
        if i == 0 {
            push(0.0, &mut samples);
        }
        for (from, to, turn) in pieces {
            if to - from <= 0.0 {
                continue;
            }
            let steps = ((to - from) / PROFILE_STEP_M).ceil().max(1.0) as usize;
            for k in 1..=steps {
                push(from + (to - from) * k as f64 / steps as f64, &mut samples);
                turn_of.push(turn);
            }
        }
        s0 += len;
    }
    Ground { samples, turn_of, track: w.iter().map(|p| (p.x, p.y)).collect() }
}

impl Ground {
    /// Narrow the corridor where a flown piece strays from the polyline it was sampled on
    /// (a turn's arcs cut inside their corner, on a dense field into an obstacle the
    /// polyline passes clear of): at points along `seg` every half [`PROFILE_STEP_M`], the
    /// free altitudes over the point with the corridor's margin are met into the nearest
    /// sample's (its altitudes with the clearance alone become those too). Returns whether some sample's altitudes narrowed: then a profile
    /// fitted again keeps the piece's heights clear there ([`super::fit::smooth_path`]).
    pub fn keep_clear_along(
        &mut self,
        seg: &Segment,
        obstacles: &ObstacleIndex,
        clearance: f64,
        bounds: &Bounds,
    ) -> bool {
        let margin = clearance + PROFILE_EXTRA_MARGIN_M;
        let floor = if bounds.min.z.is_finite() { bounds.min.z } else { -1e9 };
        let ceil = if bounds.max.z.is_finite() { bounds.max.z } else { 1e9 };
        let len = seg.length();
        let steps = (len / (PROFILE_STEP_M / 2.0)).ceil().max(1.0) as usize;
        let mut narrowed = false;
        for k in 0..=steps {
            let p = seg.point_at(len * k as f64 / steps as f64);
            let near = obstacles.ground_rect(p.x, p.y, p.x, p.y, margin);
            let free = free_set(obstacles, near, (p.x, p.y), margin, (floor, ceil));
            let d2 = |sm: &GroundSample| (sm.x - p.x).powi(2) + (sm.y - p.y).powi(2);
            let Some(sm) = self.samples.iter_mut().min_by(|a, b| d2(a).total_cmp(&d2(b))) else { return false };
            // The clearance alone is no longer enough there (the piece passed within it
            // between the samples): the margin, whatever the route's own height.
            let w = meet(&sm.wide, &free);
            if w != sm.wide || w != sm.tight {
                sm.tight = w.clone();
                sm.wide = w;
                narrowed = true;
            }
        }
        narrowed
    }
}

/// The corridor of `base` (a path without straight corners on `g`'s track): at each sample
/// the free altitudes with the corridor's margin, or where the route's own altitude is not
/// in them but keeps the clearance, those with the clearance alone (the route itself keeps
/// the clearance: its altitude is free even where the extra margin is not).
fn corridor<'g>(g: &'g Ground, base: &SmoothedPath, turns: TurnHeights) -> Corridor<'g> {
    let w = &base.waypoints;
    debug_assert!(
        w.len() == g.track.len() && w.iter().zip(&g.track).all(|(p, &(x, y))| p.x == x && p.y == y),
        "a profile's corridor is sampled on its own ground track"
    );
    let shares = turn_shares(base, turns);
    let samples = g
        .samples
        .iter()
        .map(|sm| {
            let (a, b) = (w[sm.seg], w[sm.seg + 1]);
            let len = (b - a).xy().norm();
            let zr = if len > 0.0 { a.z + (b.z - a.z) * sm.d / len } else { a.z };
            let free = if !contains(&sm.wide, zr) && contains(&sm.tight, zr) { &sm.tight } else { &sm.wide };
            Sample { s: sm.s, seg: sm.seg, d: sm.d, x: sm.x, y: sm.y, free }
        })
        .collect();
    let level = g.turn_of.iter().map(|t| t.is_some()).collect();
    let share = g.turn_of.iter().map(|t| t.map_or(1.0, |k| shares[k])).collect();
    Corridor { samples, level, share }
}

impl Corridor<'_> {
    /// The height change allowed over interval `j` (down, up).
    fn step(&self, j: usize, slope: &SlopeLimits) -> (f64, f64) {
        let ds = (self.samples[j + 1].s - self.samples[j].s) * self.share[j];
        (slope.sink * ds, slope.climb * ds)
    }
    /// Horizontal run the climb may use: the lines', and the turns' arcs.
    fn line_run(&self) -> f64 {
        (0..self.samples.len() - 1).map(|j| (self.samples[j + 1].s - self.samples[j].s) * self.share[j]).sum()
    }
}

/// At each sample the heights a profile from `z0` to `zt` may have there.
fn bands(c: &Corridor, slope: &SlopeLimits, z0: f64, zt: f64) -> Result<Vec<Set>, ProfileError> {
    let n = c.samples.len();
    let mut f: Vec<Set> = Vec::with_capacity(n);
    f.push(vec![(z0, z0)]);
    for j in 0..n - 1 {
        let (down, up) = c.step(j, slope);
        let sm = &c.samples[j + 1];
        let free = if j + 1 == n - 1 { with_point(sm.free.clone(), zt) } else { sm.free.clone() };
        let reach = grown(&f[j], down, up);
        let next = meet(&reach, &free);
        if next.is_empty() {
            return Err(ProfileError::Pinched {
                at_s: sm.s,
                x: sm.x,
                y: sm.y,
                free: show(sm.free),
                reach: show(&reach),
            });
        }
        f.push(next);
    }
    if !contains(&f[n - 1], zt) {
        let top = f[n - 1].last().map_or(z0, |l| l.1);
        let bottom = f[n - 1].first().map_or(z0, |l| l.0);
        let climb = zt > top;
        let gradient = if climb { slope.climb } else { slope.sink };
        return Err(ProfileError::Unreachable {
            verb: if climb { "climbing" } else { "descending" },
            need_m: (zt - z0).abs(),
            from_z: z0,
            to_z: zt,
            needed_run_m: if gradient > 0.0 { (zt - z0).abs() / gradient } else { f64::INFINITY },
            gradient,
            track_m: c.samples[n - 1].s,
            run_m: c.line_run(),
            reached_z: if climb { top } else { bottom },
            at_s: c.samples[n - 1].s,
        });
    }
    // Backward: the heights from which the target is reachable, within the forward ones.
    let mut g = f;
    g[n - 1] = vec![(zt, zt)];
    for j in (0..n - 1).rev() {
        let (down, up) = c.step(j, slope);
        // Flown forward from z to z' within [z - down, z + up]: z is in [z' - up, z' + down].
        let back = grown(&g[j + 1], up, down);
        let m = meet(&back, &g[j]);
        // Not empty by construction (every point of the forward set at j + 1 is reached
        // from the one at j); rounding can leave none, then the nearest point is kept.
        g[j] = if m.is_empty() {
            let z = nearest(&g[j], nearest(&back, g[j][0].0));
            vec![(z, z)]
        } else {
            m
        };
    }
    Ok(g)
}

/// The profile: from `z0`, each step toward the ramp to `zt` within the band and the step.
fn greedy(c: &Corridor, g: &[Set], slope: &SlopeLimits, z0: f64, zt: f64) -> Vec<f64> {
    let n = c.samples.len();
    let total = c.samples[n - 1].s.max(f64::MIN_POSITIVE);
    let mut z = Vec::with_capacity(n);
    z.push(z0);
    for j in 0..n - 1 {
        let (down, up) = c.step(j, slope);
        let within = meet(&vec![(z[j] - down, z[j] + up)], &g[j + 1]);
        let want = z0 + (zt - z0) * c.samples[j + 1].s / total;
        z.push(if within.is_empty() { nearest(&g[j + 1], z[j]) } else { nearest(&within, want) });
    }
    z[n - 1] = zt;
    z
}

/// Douglas-Peucker on `(s, z)` between samples `a` and `b` (kept), marking kept samples.
fn simplify(c: &Corridor, z: &[f64], a: usize, b: usize, keep: &mut [bool]) {
    if b <= a + 1 {
        return;
    }
    let (sa, sb) = (c.samples[a].s, c.samples[b].s);
    let chord = |j: usize| z[a] + (z[b] - z[a]) * (c.samples[j].s - sa) / (sb - sa).max(f64::MIN_POSITIVE);
    let (worst, dev) =
        (a + 1..b).map(|j| (j, (z[j] - chord(j)).abs())).fold((a, 0.0), |m, x| if x.1 > m.1 { x } else { m });
    if dev > PROFILE_SIMPLIFY_M {
        keep[worst] = true;
        simplify(c, z, a, worst, keep);
        simplify(c, z, worst, b, keep);
    }
}

/// The samples the simplified profile keeps: both ends of every level piece and of every
/// line, and Douglas-Peucker breakpoints inside the lines.
fn breakpoints(c: &Corridor, z: &[f64]) -> Vec<bool> {
    let n = c.samples.len();
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[n - 1] = true;
    for (j, k) in keep.iter_mut().enumerate().take(n - 1).skip(1) {
        if c.level[j - 1] != c.level[j] || c.samples[j].seg != c.samples[j - 1].seg {
            *k = true;
        }
    }
    let mut a = 0;
    for j in 1..n {
        if keep[j] {
            if !c.level[a] {
                simplify(c, z, a, j, &mut keep);
            }
            a = j;
        }
    }
    keep
}

/// `path` without the waypoints whose corner is straight (the ground track does not turn
/// there): a profile puts its own breakpoints on the lines.
fn without_straight_corners(path: &SmoothedPath) -> SmoothedPath {
    let drop: Vec<usize> = path
        .turns
        .iter()
        .filter(|t| t.kind() == TransitionKind::Straight && t.waypoint > 0)
        .map(|t| t.waypoint)
        .collect();
    if drop.is_empty() {
        return path.clone();
    }
    let mut out = path.clone();
    out.waypoints = path.waypoints.iter().enumerate().filter(|(i, _)| !drop.contains(i)).map(|(_, &w)| w).collect();
    out.turns = path
        .turns
        .iter()
        .filter(|t| !(t.kind() == TransitionKind::Straight && t.waypoint > 0))
        .map(|t| Turn { waypoint: t.waypoint - drop.iter().filter(|&&d| d < t.waypoint).count(), ..t.clone() })
        .collect();
    out
}

/// Whether a profile's turns may climb ([`Turn::rise`]) or are level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TurnHeights {
    Climbing,
    Level,
}

/// The altitudes a helix may leave the route at or join it from, for any profile on the
/// ground track `g` of flat path `path` (`aircraft` at the path's airspeed): `lead`, the
/// start altitudes from which the target's altitude is reachable, `last`, the end
/// altitudes reachable from the UAV's. A relaxation of every corridor [`fit_either_in`]
/// samples (each sample's altitudes with the clearance alone, which hold those with the
/// corridor's margin; the turns climbing): a height outside it has no profile, so
/// [`super::helix::with_helix`] fits only heights inside it, and the helices it finds are
/// the same.
pub struct HelixRoom {
    pub lead: Set,
    pub last: Set,
}

/// [`HelixRoom`] of `path` on `g`.
pub fn helix_room(g: &Ground, path: &SmoothedPath, aircraft: &Aircraft) -> HelixRoom {
    let base = without_straight_corners(path);
    let slope = SlopeLimits::at_airspeed(aircraft, path.airspeed_mps);
    let shares = turn_shares(&base, TurnHeights::Climbing);
    let n = g.samples.len();
    let (z0, zt) = (base.waypoints[0].z, base.waypoints[base.waypoints.len() - 1].z);
    if n < 2 {
        return HelixRoom { lead: vec![(zt, zt)], last: vec![(z0, z0)] };
    }
    let step = |j: usize| {
        let ds = (g.samples[j + 1].s - g.samples[j].s) * g.turn_of[j].map_or(1.0, |k| shares[k]);
        (slope.sink * ds, slope.climb * ds)
    };
    // Backward from the target's altitude (the last sample holds it whatever its free
    // altitudes); the first sample is the start itself, not met with its free altitudes.
    let mut lead: Set = vec![(zt, zt)];
    for j in (0..n - 1).rev() {
        let (down, up) = step(j);
        let back = grown(&lead, up, down);
        lead = if j > 0 { meet(&back, &g.samples[j].tight) } else { back };
        if lead.is_empty() {
            break;
        }
    }
    // Forward from the UAV's; the last sample holds any end altitude that is reached.
    let mut last: Set = vec![(z0, z0)];
    for j in 0..n - 1 {
        let (down, up) = step(j);
        let reach = grown(&last, down, up);
        last = if j + 1 == n - 1 { reach } else { meet(&reach, &g.samples[j + 1].tight) };
        if last.is_empty() {
            break;
        }
    }
    HelixRoom { lead, last }
}

/// The profile with climbing turns where that path keeps the clearance and the box, else
/// with level turns (a climbing turn's arcs cut inside the corner at other heights than the
/// corridor sampled on the route), else the climbing one (for a repair to follow); the
/// error is the level profile's.
pub fn fit_either(
    path: &SmoothedPath,
    aircraft: &Aircraft,
    obstacles: &ObstacleIndex,
    clearance: f64,
    bounds: &Bounds,
) -> Result<SmoothedPath, ProfileError> {
    fit_either_in(&ground(path, obstacles, clearance, bounds), path, aircraft, obstacles, clearance, bounds)
}

/// [`fit_either`] on the ground track `g` of `path` ([`ground`]).
pub fn fit_either_in(
    g: &Ground,
    path: &SmoothedPath,
    aircraft: &Aircraft,
    obstacles: &ObstacleIndex,
    clearance: f64,
    bounds: &Bounds,
) -> Result<SmoothedPath, ProfileError> {
    let climbing = fit_altitudes_in(g, path, aircraft, TurnHeights::Climbing);
    if let Ok(p) = &climbing
        && p.check_field(obstacles, clearance, bounds).is_ok()
    {
        return climbing;
    }
    match fit_altitudes_in(g, path, aircraft, TurnHeights::Level) {
        Ok(p) => Ok(p),
        Err(why) => climbing.map_err(|_| why),
    }
}

/// The flat path `path` (a ground track: lines and turns, any heights) with the
/// altitudes of a profile within `aircraft`'s gradients at the path's airspeed and the
/// corridor `obstacles` and `bounds` leave at `clearance`. The ground track, the turns'
/// kinds and radii are kept; breakpoints of the profile become waypoints on the lines
/// (straight corners). The UAV's and the target's altitudes are kept exactly. `turns`: whether
/// the turns may climb ([`Turn::rise`]) or stay level.
pub fn fit_altitudes(
    path: &SmoothedPath,
    aircraft: &Aircraft,
    obstacles: &ObstacleIndex,
    clearance: f64,
    bounds: &Bounds,
    turns: TurnHeights,
) -> Result<SmoothedPath, ProfileError> {
    fit_altitudes_in(&ground(path, obstacles, clearance, bounds), path, aircraft, turns)
}

/// [`fit_altitudes`] on the ground track `g` of `path` ([`ground`]).
pub fn fit_altitudes_in(
    g: &Ground,
    path: &SmoothedPath,
    aircraft: &Aircraft,
    turns: TurnHeights,
) -> Result<SmoothedPath, ProfileError> {
    debug_assert!(path.flat && path.bumps.is_empty(), "a profile is fitted to a flat path before any bump");
    let base = without_straight_corners(path);
    let slope = SlopeLimits::at_airspeed(aircraft, path.airspeed_mps);
    let c = corridor(g, &base, turns);
    // The altitudes of the first and last waypoints (after a lead helix, before a last).
    let (z0, zt) = (base.waypoints[0].z, base.waypoints[base.waypoints.len() - 1].z);
    let g = bands(&c, &slope, z0, zt)?;
    let z = greedy(&c, &g, &slope, z0, zt);
    let keep = breakpoints(&c, &z);
    Ok(rebuild(&base, &c, &z, &keep, slope))
}

/// `base` at the profile's altitudes, with a straight corner at every kept sample inside a
/// line.
fn rebuild(base: &SmoothedPath, c: &Corridor, z: &[f64], keep: &[bool], slope: SlopeLimits) -> SmoothedPath {
    let w = &base.waypoints;
    let n = w.len();
    let (e, x) = turn_extents(base);
    // Per segment, its samples' range (they come in segment order; a segment's start is
    // the previous sample, at ground distance 0 of it).
    let mut first = vec![c.samples.len(); n];
    for (j, sm) in c.samples.iter().enumerate().rev() {
        first[sm.seg] = j;
    }
    let on_seg = |seg: usize| {
        let lo = first[seg];
        let hi = c.samples[lo..].iter().position(|sm| sm.seg != seg).map_or(c.samples.len(), |k| lo + k);
        lo..hi
    };
    // The profile's altitude at ground distance `d` along segment `seg`, between the
    // samples about it (exact at a sample: turns' entries and exits are samples, except
    // where a segment is shorter than its two turns' extents).
    let z_at = |seg: usize, d: f64| -> f64 {
        let r = on_seg(seg);
        if r.is_empty() {
            return w[seg].z;
        }
        let (mut d0, mut z0) = if r.start == 0 { (c.samples[0].d, z[0]) } else { (0.0, z[r.start - 1]) };
        for j in r {
            let (d1, z1) = (c.samples[j].d, z[j]);
            if (d - d1).abs() <= 1e-9 || (d < d1 && d1 - d0 <= 1e-12) {
                return z1;
            }
            if d < d1 {
                return z0 + (z1 - z0) * ((d - d0) / (d1 - d0)).clamp(0.0, 1.0);
            }
            (d0, z0) = (d1, z1);
        }
        z0
    };
    // Each waypoint at its turn's entry altitude (its ground position where the turn is
    // straight), and each turn's rise to its exit.
    let mut wz = vec![w[0].z; n];
    let mut rise = vec![0.0; n];
    for i in 1..n - 1 {
        let len = (w[i] - w[i - 1]).xy().norm();
        wz[i] = z_at(i - 1, (len - e[i]).max(0.0));
    }
    wz[0] = w[0].z;
    wz[n - 1] = w[n - 1].z;
    for t in &base.turns {
        let i = t.waypoint;
        if i + 1 < n && x[i] > 0.0 {
            rise[i] = z_at(i, x[i]) - wz[i];
        }
    }
    let mut waypoints = Vec::with_capacity(n + 8);
    let mut index = vec![0usize; n];
    for i in 0..n {
        index[i] = waypoints.len();
        waypoints.push(Vec3::new(w[i].x, w[i].y, wz[i]));
        if i + 1 == n {
            break;
        }
        let len = (w[i + 1] - w[i]).xy().norm();
        for j in on_seg(i) {
            let sm = &c.samples[j];
            if keep[j] && sm.d > x[i] + 1e-6 && sm.d < len - e[i + 1] - 1e-6 {
                waypoints.push(Vec3::new(sm.x, sm.y, z[j]));
            }
        }
    }
    let mut turns: Vec<Turn> = base
        .turns
        .iter()
        .map(|t| {
            let k = index[t.waypoint];
            let corner = Corner { w2: waypoints[k], ..t.corner };
            let tr =
                transitions::build(&corner, t.kind(), t.transition.radius, t.transition.dg, t.transition.extra_loops);
            Turn { waypoint: k, corner, transition: tr, rise: rise[t.waypoint], ..t.clone() }
        })
        .collect();
    for (k, p) in waypoints.iter().enumerate() {
        if index.contains(&k) {
            continue;
        }
        let q = (waypoints[k + 1] - *p).xy();
        let q = Vec3::new(q.x, q.y, 0.0).normalize();
        let corner = Corner::new(*p, q, q);
        debug_assert_eq!(corner.shape, CornerShape::Straight);
        let transition = transitions::build(&corner, TransitionKind::Straight, 0.0, 0.0, 0);
        turns.push(Turn {
            waypoint: k,
            corner,
            min_radius: 0.0,
            inclination: 0.0,
            case: "profile",
            transition,
            rise: 0.0,
        });
    }
    turns.sort_by_key(|t| t.waypoint);
    let polyline_length = waypoints.windows(2).map(|p| p[0].metric_distance(&p[1])).sum();
    let mut out = SmoothedPath { waypoints, turns, slope, polyline_length, ..base.clone() };
    out.reassemble().expect("the ground track is unchanged, so its transitions still fit");
    out
}
