//! Flyable paths: a k-best waypoint path becomes straight lines joined by the transitions
//! of spec Sec. 6, each on the minimum turn radius of its own plane.
//!
//! The aircraft's current course is the incoming direction of a first corner at the UAV's
//! own position, with no segment before it (`d12 = 0`). The selection rule then yields a
//! gamma1 turn through the position (`dg = 0`) when segment 2 is long enough, and a loop
//! otherwise, so an aircraft flying away from its first waypoint turns round on a flyable
//! curve instead of reversing on the spot.

use super::envelope::{self, SlopeLimits};
use super::field::{self, BOUNDS_TOL_M, BoundsExit, arcs_clear, bounds_exit, segment_hit};
use super::transitions::{self, Bump, Corner, CornerShape, Transition, TransitionKind};
use super::turn_radius::{TurnRadiusError, min_turn_radius, plane_inclination};
use crate::geometry::{Arc, DIRECTION_MIN_NORM, ObstacleIndex, Segment, Vec3, Vec3Ext};
use crate::scenario::{Aircraft, Bounds};
use std::collections::HashSet;

/// Consecutive waypoints closer than this are one waypoint (a zero-length segment has no
/// direction, spec Sec. 1.3).
pub const MIN_SEGMENT_M: f64 = 1e-6;
/// Consecutive waypoints of a flat path closer than this on the ground are one waypoint:
/// its lines need a ground direction (the profile gives the height).
pub const MIN_GROUND_SEGMENT_M: f64 = 1.0;
/// Lines and arcs shorter than this are not emitted: they are rounding residue of a
/// transition that consumes its segment exactly (7(b)ii, 7(c)ii) or of a zero sweep.
pub const MIN_PIECE_M: f64 = 1e-9;
/// Slack, relative to the segment length, allowed when transitions meet on a segment.
pub const FIT_REL_TOL: f64 = 1e-9;
/// Shares of a gamma turn's `dg` tried, in order, when its turn loses clearance: a tighter
/// turn passes closer to the waypoint, away from the obstacle inside the corner.
pub const TIGHTER_GAMMA_SHARES: [f64; 3] = [0.5, 0.25, 0.0];
/// Slack when checking that a transition fits on its segments, metres.
const ROOM_TOL_M: f64 = 1e-9;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SmoothError {
    #[error("a path needs at least two distinct points (the UAV position and the target), got {0}")]
    TooFewWaypoints(usize),
    #[error("waypoint {0} is not finite")]
    NonFinite(usize),
    #[error("turn at waypoint {waypoint}: {source}")]
    TurnRadius { waypoint: usize, source: TurnRadiusError },
    #[error("transitions overlap on the segment after waypoint {0}")]
    Overlap(usize),
    #[error(
        "smoothed path loses clearance: segment {segment} ({piece}) passes {distance_m:.2} m from obstacle {obstacle}, less than {margin_m:.2} m (smoothed length {length_m:.2} m)"
    )]
    Clearance { segment: usize, piece: &'static str, obstacle: usize, distance_m: f64, margin_m: f64, length_m: f64 },
    #[error(
        "smoothed path leaves the flyable box: segment {segment} ({piece}): {exit} (smoothed length {length_m:.2} m)"
    )]
    OutOfBounds { segment: usize, piece: &'static str, exit: BoundsExit, length_m: f64 },
    #[error("smoothed path fails validation: {0}")]
    Invalid(String),
    #[error("no altitude profile within the climb and sink limits: {0}")]
    Profile(#[from] super::envelope::ProfileError),
    #[error(
        "segment {segment} ({from:?} to {to:?}) climbs {rise_m:.1} m over {run_m:.1} m: gradient {gradient:.3} beyond the autopilot's limit {limit:.3} at {airspeed_mps:.1} m/s"
    )]
    TooSteep {
        segment: usize,
        from: [f64; 3],
        to: [f64; 3],
        rise_m: f64,
        run_m: f64,
        gradient: f64,
        limit: f64,
        airspeed_mps: f64,
    },
}

/// One corner of a smoothed path with the transition flown there.
#[derive(Debug, Clone, PartialEq)]
pub struct Turn {
    /// Index into [`SmoothedPath::waypoints`]; 0 is the turn from the UAV's course.
    pub waypoint: usize,
    pub corner: Corner,
    /// Minimum turn radius of the corner's plane at the path's airspeed.
    pub min_radius: f64,
    /// Inclination of the turn plane to the horizontal, rad.
    pub inclination: f64,
    /// Selection sub-case of spec Sec. 6 (`"7a-i"` ...), or the stage that changed it.
    pub case: &'static str,
    pub transition: Transition,
    /// Height the turn gains from its entry (at the waypoint's altitude) to its exit,
    /// spread over its arcs in proportion to their lengths (flat paths: the profile's
    /// climbing turns, [`super::profile`]); 0 for a level turn.
    pub rise: f64,
}

impl Turn {
    pub fn kind(&self) -> TransitionKind {
        self.transition.kind
    }
    /// `ds` of this corner at the flown radius.
    pub fn ds(&self) -> f64 {
        transitions::simple_distance(self.corner.beta, self.transition.radius)
    }
    /// The paper's gamma in `[0, 1]`: `dg / ds` (spec Sec. 3.3); 1 for simple and
    /// straight, 0 for a loop (it passes through the waypoint).
    pub fn gamma(&self) -> f64 {
        match self.kind() {
            TransitionKind::Straight | TransitionKind::Simple => 1.0,
            TransitionKind::Loop => 0.0,
            TransitionKind::Gamma1 | TransitionKind::Gamma2 => {
                let ds = self.ds();
                if ds > 0.0 { (self.transition.dg / ds).clamp(0.0, 1.0) } else { 1.0 }
            }
        }
    }
}

/// A flyable path: the cleaned waypoints, one turn per corner, and the segments.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothedPath {
    pub waypoints: Vec<Vec3>,
    pub course: Option<Vec3>,
    pub airspeed_mps: f64,
    /// Autopilot guidance: every turn is a level arc at its waypoint's altitude, lines
    /// carry all altitude changes, and the turn geometry lives in the horizontal plane
    /// (distances along segments, `e`, `x`, room, are horizontal).
    pub flat: bool,
    /// The gradients lines may have (flat paths; unlimited otherwise).
    pub slope: SlopeLimits,
    pub turns: Vec<Turn>,
    /// Lateral detours added by the rendezvous stage (none after smoothing).
    pub bumps: Vec<Bump>,
    /// A helix flown from the UAV's position up or down to waypoint 0 (same ground point
    /// and course), where the route is too short for the height it must change
    /// ([`super::helix`]); autopilot guidance only.
    pub lead_helix: Option<Arc>,
    /// A helix flown from the last waypoint (above or below the target) down or up to the
    /// target, arriving on the same course.
    pub last_helix: Option<Arc>,
    pub segments: Vec<Segment>,
    /// Sum of the segment lengths (what is flown).
    pub length: f64,
    pub polyline_length: f64,
}

impl SmoothedPath {
    /// `polyline + sum DeltaL` (spec Sec. 5); equals `length` up to rounding. For a flat
    /// path it is the same sum on the horizontal projection, which equals
    /// [`SmoothedPath::ground_length`]: the lines' climbs make `length` longer.
    pub fn closed_form_length(&self) -> f64 {
        let polyline = if self.flat {
            (0..self.waypoints.len() - 1).map(|i| self.segment_length(i)).sum()
        } else {
            self.polyline_length
        };
        polyline
            + self.turns.iter().map(|t| t.transition.delta_l()).sum::<f64>()
            + self.bumps.iter().map(Bump::excess).sum::<f64>()
            + self.helices().map(|h| h.turn_length()).sum::<f64>()
    }
    /// The helices, in flight order.
    pub fn helices(&self) -> impl Iterator<Item = &Arc> {
        self.lead_helix.iter().chain(self.last_helix.iter())
    }
    /// Length of the horizontal projection of the flown path.
    pub fn ground_length(&self) -> f64 {
        self.segments
            .iter()
            .map(|s| match s {
                Segment::Line { start, end } => (end - start).xy().norm(),
                Segment::Arc { .. } => match s.as_arc() {
                    Some(a) if a.rise != 0.0 => a.turn_length(),
                    a => s.length() * a.map_or(1.0, |a| a.axis.z.abs()),
                },
            })
            .sum()
    }
    /// Length of original segment `i` (waypoint `i` to `i + 1`); horizontal when flat.
    pub fn segment_length(&self, i: usize) -> f64 {
        let d = self.waypoints[i + 1] - self.waypoints[i];
        if self.flat { d.xy().norm() } else { d.norm() }
    }
    /// Horizontal run segment `i`'s line needs for its climb within [`SmoothedPath::slope`]
    /// (0 unless flat): turns must leave it free.
    pub fn climb_run(&self, i: usize) -> f64 {
        if !self.flat {
            return 0.0;
        }
        climb_run(&self.slope, self.waypoints[i + 1].z - self.line_start_z(i))
    }
    /// Altitude at which segment `i`'s line starts: waypoint `i`'s, plus what a climbing
    /// turn there gains ([`Turn::rise`]).
    pub fn line_start_z(&self, i: usize) -> f64 {
        self.waypoints[i].z + self.turns.iter().find(|t| t.waypoint == i).map_or(0.0, |t| t.rise)
    }
    /// Room left on the segment into turn `k` after the previous turn's exit, and on the
    /// segment out of it before the next turn's entry, each including turn `k`'s own use
    /// (and, flat, after the run the segment's climb needs).
    pub fn room(&self, k: usize) -> (f64, f64) {
        let t = &self.turns[k];
        let w = t.waypoint;
        let before = if k == 0 && self.course.is_some() && w == 0 {
            0.0
        } else {
            let prev_x =
                if k > 0 && self.turns[k - 1].waypoint + 1 == w { self.turns[k - 1].transition.x } else { 0.0 };
            self.segment_length(w - 1) - prev_x - self.climb_run(w - 1)
        };
        let next_e = self.turns.get(k + 1).filter(|n| n.waypoint == w + 1).map_or(0.0, |n| n.transition.e);
        (before, self.segment_length(w) - next_e - self.climb_run(w))
    }
    /// Rebuild `segments` and `length` after turns were changed.
    pub fn reassemble(&mut self) -> Result<(), SmoothError> {
        self.segments = assemble(&self.waypoints, &self.turns, &self.bumps, self.flat)?;
        if let Some(h) = self.lead_helix {
            self.segments.insert(0, h.into());
        }
        if let Some(h) = self.last_helix {
            self.segments.push(h.into());
        }
        self.length = self.segments.iter().map(Segment::length).sum();
        Ok(())
    }
    /// The straight part of original segment `i` left free by the turns at its ends, as
    /// distances from waypoint `i`.
    pub fn free_interval(&self, i: usize) -> (f64, f64) {
        let x = self.turns.iter().find(|t| t.waypoint == i).map_or(0.0, |t| t.transition.x);
        let e = self.turns.iter().find(|t| t.waypoint == i + 1).map_or(0.0, |t| t.transition.e);
        (x, self.segment_length(i) - e)
    }
    /// The UAV's position: where the path starts (the lead helix's start, or waypoint 0).
    pub fn start(&self) -> Vec3 {
        self.lead_helix.map_or(self.waypoints[0], |h| h.start)
    }
    /// The target: where the path ends (the last helix's end, or the last waypoint).
    pub fn end(&self) -> Vec3 {
        self.last_helix
            .map_or_else(|| *self.waypoints.last().expect("a smoothed path has at least two waypoints"), |h| h.end())
    }
    /// The first segment closer than `clearance` to an obstacle ([`field::check_clearance`]),
    /// then the first that leaves `bounds` by more than [`BOUNDS_TOL_M`]
    /// ([`field::check_bounds`]), as an error naming the smoothed length.
    pub fn check_field(&self, obstacles: &ObstacleIndex, clearance: f64, bounds: &Bounds) -> Result<(), SmoothError> {
        let length_m = self.length;
        field::check_clearance(&self.segments, obstacles, clearance).map_err(|h| SmoothError::Clearance {
            segment: h.segment,
            piece: h.piece,
            obstacle: h.obstacle,
            distance_m: h.distance_m,
            margin_m: clearance,
            length_m,
        })?;
        field::check_bounds(&self.segments, bounds).map_err(|e| SmoothError::OutOfBounds {
            segment: e.segment,
            piece: e.piece,
            exit: e.exit,
            length_m,
        })
    }
}

/// Horizontal run a climb of `dz` needs at the steepest gradient `slope` allows.
pub fn climb_run(slope: &SlopeLimits, dz: f64) -> f64 {
    let lim = slope.limit_for(dz);
    if lim.is_finite() && lim > 0.0 { dz.abs() / lim } else { 0.0 }
}

/// Drop consecutive duplicates; the first point (UAV) and last (target) are kept exact.
pub fn clean_waypoints(waypoints: &[Vec3]) -> Result<Vec<Vec3>, SmoothError> {
    if let Some(i) = waypoints.iter().position(|w| !w.is_finite()) {
        return Err(SmoothError::NonFinite(i));
    }
    let mut out: Vec<Vec3> = Vec::with_capacity(waypoints.len());
    for &w in waypoints {
        if out.last().is_none_or(|l| l.metric_distance(&w) >= MIN_SEGMENT_M) {
            out.push(w);
        }
    }
    if let (Some(&target), Some(last)) = (waypoints.last(), out.last_mut()) {
        *last = target;
    }
    if out.len() >= 3 && out[out.len() - 2].metric_distance(&out[out.len() - 1]) < MIN_SEGMENT_M {
        out.remove(out.len() - 2);
    }
    if out.len() < 2 {
        return Err(SmoothError::TooFewWaypoints(out.len()));
    }
    Ok(out)
}

/// Waypoints of a flat path: of consecutive waypoints closer on the ground than
/// [`MIN_GROUND_SEGMENT_M`], the later is dropped (the target is kept, and the one before
/// it dropped instead).
pub fn ground_waypoints(w: &[Vec3]) -> Result<Vec<Vec3>, SmoothError> {
    let mut out: Vec<Vec3> = Vec::with_capacity(w.len());
    for (i, &p) in w.iter().enumerate() {
        let near = out.last().is_some_and(|l: &Vec3| (p - l).xy().norm() < MIN_GROUND_SEGMENT_M);
        if !near {
            out.push(p);
        } else if i + 1 == w.len() {
            if out.len() > 1 {
                out.pop();
                out.push(p);
            } else {
                return Err(SmoothError::TooFewWaypoints(1));
            }
        }
    }
    if out.len() < 2 {
        return Err(SmoothError::TooFewWaypoints(out.len()));
    }
    Ok(out)
}

/// The segments of a path: line, transition arcs, line, ..., line to the target, with
/// any bumps spliced into the line of their segment. `flat`: turns are level, so lines
/// are measured along the segments' horizontal projections.
pub fn assemble(waypoints: &[Vec3], turns: &[Turn], bumps: &[Bump], flat: bool) -> Result<Vec<Segment>, SmoothError> {
    let mut segs = Vec::with_capacity(turns.len() * 4 + bumps.len() * 4 + 1);
    let proj = |v: Vec3| if flat { Vec3::new(v.x, v.y, 0.0) } else { v };
    let line = |from: Vec3, to: Vec3, seg: usize, segs: &mut Vec<Segment>| -> Result<(), SmoothError> {
        let d = proj(to - from);
        let dir = proj(waypoints[seg + 1] - waypoints[seg]);
        let len = dir.norm();
        // A line shorter than the slack is rounding residue of transitions that meet
        // exactly; skipping it leaves a gap far below the G1 tolerance, whereas emitting
        // it could point it backwards.
        let slack = (FIT_REL_TOL * len.max(1.0)).max(MIN_PIECE_M);
        let along = if len > 0.0 { d.dot(&(dir / len)) } else { 0.0 };
        if along < -slack {
            return Err(SmoothError::Overlap(seg));
        }
        if along > slack || (flat && (to - from).z.abs() > slack) {
            segs.push(Segment::Line { start: from, end: to });
        }
        Ok(())
    };
    let push_line = |from: Vec3, to: Vec3, seg: usize, segs: &mut Vec<Segment>| -> Result<(), SmoothError> {
        let mut on: Vec<&Bump> = bumps.iter().filter(|b| b.segment == seg).collect();
        on.sort_by(|a, b| a.start.metric_distance(&from).total_cmp(&b.start.metric_distance(&from)));
        let mut cur = from;
        for b in on {
            line(cur, b.start, seg, segs)?;
            segs.extend(b.arcs().iter().filter(|a| a.length() > MIN_PIECE_M).map(|&a| Segment::from(a)));
            cur = b.end();
        }
        line(cur, to, seg, segs)
    };
    let mut cur = waypoints[0];
    let mut seg_index = 0usize;
    for t in turns {
        let entry = t.transition.entry(&t.corner);
        if t.waypoint > 0 {
            seg_index = t.waypoint - 1;
            push_line(cur, entry, seg_index, &mut segs)?;
        }
        let total: f64 = t.transition.arcs.iter().filter(|a| a.length() > MIN_PIECE_M).map(|a| a.length()).sum();
        let mut gained = 0.0;
        for a in &t.transition.arcs {
            if a.length() > MIN_PIECE_M {
                if t.rise == 0.0 || !flat || total <= 0.0 {
                    segs.push((*a).into());
                } else {
                    // A climbing turn: each arc about the vertical rises its share.
                    let share = t.rise * a.length() / total;
                    let start = a.start + Vec3::new(0.0, 0.0, gained);
                    segs.push(Arc::helix(a.center, a.axis.z > 0.0, start, a.sweep, share).into());
                    gained += share;
                }
            }
        }
        cur = t.transition.exit(&t.corner) + Vec3::new(0.0, 0.0, if flat { t.rise } else { 0.0 });
        seg_index = t.waypoint;
    }
    let target = *waypoints.last().expect("at least two waypoints");
    push_line(cur, target, seg_index.min(waypoints.len() - 2), &mut segs)?;
    Ok(segs)
}

/// The minimum radius and inclination of a corner's plane at `airspeed` (for autopilot
/// guidance, where every corner is level, the envelope's flat radius).
pub fn corner_radius(
    c: &Corner,
    airspeed: f64,
    aircraft: &Aircraft,
    waypoint: usize,
) -> Result<(f64, f64), SmoothError> {
    if envelope::is_flat(aircraft) {
        return envelope::flat_turn_radius(aircraft, airspeed)
            .map(|r| (r, 0.0))
            .map_err(|source| SmoothError::TurnRadius { waypoint, source });
    }
    let theta = plane_inclination(c.u);
    min_turn_radius(airspeed, aircraft.max_load_factor, theta)
        .map(|r| (r, theta))
        .map_err(|source| SmoothError::TurnRadius { waypoint, source })
}

/// Smooth without the clearance check (spec Sec. 6 steps 1-9). For autopilot guidance
/// this is the ground track alone: level turns at the waypoints' altitudes, lines of any
/// gradient ([`crate::plan::flyable::profile`] then gives it its altitudes), and waypoints
/// closer on the ground than [`MIN_GROUND_SEGMENT_M`] to the previous one are dropped (a
/// vertical leg has no ground direction).
pub fn smooth_geometry(
    waypoints: &[Vec3],
    course: Option<Vec3>,
    aircraft: &Aircraft,
) -> Result<SmoothedPath, SmoothError> {
    let flat = envelope::is_flat(aircraft);
    let w = if flat { ground_waypoints(&clean_waypoints(waypoints)?)? } else { clean_waypoints(waypoints)? };
    let slope = SlopeLimits::UNLIMITED;
    let va = aircraft.airspeed_mps;
    // Flat: every corner is taken in the horizontal plane at its waypoint's altitude.
    let proj = |v: Vec3| if flat { Vec3::new(v.x, v.y, 0.0) } else { v };
    let course = course.and_then(|v| proj(v).try_normalize(DIRECTION_MIN_NORM));
    let dsensor = aircraft.sensor_range_m.max(0.0);
    let mut turns = Vec::with_capacity(w.len());
    // (waypoint index, q1) of every corner: the course corner first, then interior ones.
    let first = course.map(|q| (0usize, q));
    let interior = (1..w.len() - 1).map(|k| (k, proj(w[k] - w[k - 1]).normalize()));
    let mut wc = w[0];
    for (k, q1) in first.into_iter().chain(interior) {
        let q2 = proj(w[k + 1] - w[k]).normalize();
        let corner = Corner::new(w[k], q1, q2);
        if corner.shape == CornerShape::Straight {
            let tr = transitions::build(&corner, TransitionKind::Straight, 0.0, 0.0, 0);
            turns.push(Turn {
                waypoint: k,
                corner,
                min_radius: 0.0,
                inclination: 0.0,
                case: "straight",
                transition: tr,
                rise: 0.0,
            });
            wc = w[k];
            continue;
        }
        let (r, theta) = corner_radius(&corner, va, aircraft, k)?;
        // Flat: what the segments' climbs need is not available to the turns.
        let d12 = if k == 0 { 0.0 } else { proj(w[k] - wc).norm() };
        let d23 = proj(w[k + 1] - w[k]).norm();
        let sel = transitions::select(corner.beta, r, d12, d23, dsensor);
        let tr = transitions::build(&corner, sel.kind, r, sel.dg, 0);
        wc = tr.exit(&corner);
        turns.push(Turn {
            waypoint: k,
            corner,
            min_radius: r,
            inclination: theta,
            case: sel.case,
            transition: tr,
            rise: 0.0,
        });
    }
    let polyline_length = w.windows(2).map(|p| p[0].metric_distance(&p[1])).sum();
    let mut path = SmoothedPath {
        waypoints: w,
        course,
        airspeed_mps: va,
        flat,
        slope,
        turns,
        bumps: Vec::new(),
        lead_helix: None,
        last_helix: None,
        segments: Vec::new(),
        length: 0.0,
        polyline_length,
    };
    path.reassemble()?;
    Ok(path)
}

/// Every line of a flat path within its gradients (the turns consume horizontal run, so
/// a line can be steeper than its waypoint segment).
pub fn check_line_gradients(path: &SmoothedPath) -> Result<(), SmoothError> {
    if !path.flat {
        return Ok(());
    }
    for (i, seg) in path.segments.iter().enumerate() {
        let pieces = match seg {
            Segment::Line { start, end } => Some(((end - start).xy().norm(), end.z - start.z, *start, *end)),
            Segment::Arc { radius_m, sweep_rad, rise_m, .. } if *rise_m != 0.0 => {
                Some((radius_m * sweep_rad, *rise_m, seg.start(), seg.end()))
            }
            Segment::Arc { .. } => None,
        };
        if let Some((run, rise, start, end)) = pieces
            && !path.slope.allows_rise(run, rise)
        {
            return Err(SmoothError::TooSteep {
                segment: i,
                from: start.into(),
                to: end.into(),
                rise_m: rise,
                run_m: run,
                gradient: if run > 0.0 { rise.abs() / run } else { f64::INFINITY },
                limit: path.slope.limit_for(rise),
                airspeed_mps: path.airspeed_mps,
            });
        }
    }
    Ok(())
}

/// The first turn of `path` whose arcs come closer than `clearance` to an obstacle or leave
/// `bounds`, with the obstacle (if clearance is the reason).
pub fn failing_turn(
    path: &SmoothedPath,
    obstacles: &ObstacleIndex,
    clearance: f64,
    bounds: &Bounds,
) -> Option<(usize, Option<usize>)> {
    path.turns.iter().enumerate().find_map(|(k, t)| {
        t.transition.arcs.iter().find_map(|a| {
            let seg = Segment::from(*a);
            if let Some((o, _)) = segment_hit(&seg, obstacles, clearance) {
                Some((k, Some(o)))
            } else {
                bounds_exit(&seg, bounds, BOUNDS_TOL_M).map(|_| (k, None))
            }
        })
    })
}

/// No dead ends at a corner (issue 13): a candidate whose smoothing fails at a corner is
/// first repaired there, before the search forbids the corner
/// ([`crate::plan::search::candidates`]).
///
/// Try other transitions at every corner of `path` whose turn loses clearance or leaves the
/// box: gamma turns (either side) with a tighter `dg` ([`TIGHTER_GAMMA_SHARES`]), then a loop
/// through the waypoint, each only if it fits the room its neighbours leave. The first that
/// keeps clearance and stays inside replaces the turn. Returns whether every turn is clear
/// afterwards (a corner with no alternative stays as it was).
pub fn fix_corners(path: &mut SmoothedPath, obstacles: &ObstacleIndex, clearance: f64, bounds: &Bounds) -> bool {
    let mut tried: HashSet<usize> = HashSet::new();
    while let Some((k, _)) = failing_turn(path, obstacles, clearance, bounds) {
        if !tried.insert(k) {
            return false;
        }
        let t = path.turns[k].clone();
        let r = t.transition.radius.max(t.min_radius);
        if r <= 0.0 {
            return false;
        }
        let ds = transitions::simple_distance(t.corner.beta, r);
        let dg0 = if t.kind().is_gamma() { t.transition.dg } else { ds };
        let (before, after) = path.room(k);
        let mut options = Vec::new();
        for share in TIGHTER_GAMMA_SHARES {
            for kind in [TransitionKind::Gamma1, TransitionKind::Gamma2] {
                options.push(transitions::build(&t.corner, kind, r, dg0 * share, 0));
            }
        }
        options.push(transitions::build(&t.corner, TransitionKind::Loop, r, 0.0, 0));
        let fits = |tr: &transitions::Transition| tr.e <= before + ROOM_TOL_M && tr.x <= after + ROOM_TOL_M;
        let chosen = options.into_iter().find(|tr| fits(tr) && arcs_clear(&tr.arcs, obstacles, clearance, bounds));
        let Some(tr) = chosen else { return false };
        let old = std::mem::replace(&mut path.turns[k].transition, tr);
        path.turns[k].case = "repair";
        if path.reassemble().is_err() {
            path.turns[k].transition = old;
            let _ = path.reassemble();
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn aircraft() -> Aircraft {
        Aircraft {
            airspeed_mps: 20.0,
            max_load_factor: 2.0,
            sensor_range_m: 100.0,
            guidance: crate::scenario::Guidance::Paper,
            ..Aircraft::default()
        }
    }

    #[test]
    fn closed_form_equals_segment_sum() {
        let w = [Vec3::zeros(), Vec3::new(200.0, 0.0, 0.0), Vec3::new(200.0, 200.0, 30.0), Vec3::new(0.0, 250.0, 0.0)];
        let p = smooth_geometry(&w, Some(Vec3::y()), &aircraft()).unwrap();
        assert_eq!(p.turns.len(), 3);
        assert!((p.length - p.closed_form_length()).abs() < 1e-9 * p.length);
    }

    #[test]
    fn duplicates_and_collinear_points_are_harmless() {
        let w = [
            Vec3::zeros(),
            Vec3::zeros(),
            Vec3::new(100.0, 0.0, 0.0),
            Vec3::new(200.0, 0.0, 0.0),
            Vec3::new(200.0, 0.0, 0.0),
        ];
        let p = smooth_geometry(&w, Some(Vec3::x()), &aircraft()).unwrap();
        assert_eq!(p.waypoints.len(), 3);
        assert!(p.turns.iter().all(|t| t.kind() == TransitionKind::Straight));
        assert!((p.length - 200.0).abs() < 1e-12);
        assert!(matches!(
            smooth_geometry(&[Vec3::zeros(), Vec3::zeros()], None, &aircraft()),
            Err(SmoothError::TooFewWaypoints(1))
        ));
    }

    #[test]
    fn flying_away_from_the_first_waypoint_gives_a_turn_at_the_uav() {
        let w = [Vec3::zeros(), Vec3::new(500.0, 0.0, 0.0)];
        let p = smooth_geometry(&w, Some(-Vec3::x()), &aircraft()).unwrap();
        assert_eq!(p.turns[0].waypoint, 0);
        assert_eq!(p.turns[0].kind(), TransitionKind::Loop);
        let p = smooth_geometry(&w, Some(Vec3::y()), &aircraft()).unwrap();
        assert_eq!((p.turns[0].kind(), p.turns[0].transition.dg), (TransitionKind::Gamma1, 0.0));
    }

    #[test]
    fn bad_load_factor_is_a_typed_error() {
        let a = Aircraft { max_load_factor: 1.0, ..aircraft() };
        let w = [Vec3::zeros(), Vec3::new(100.0, 0.0, 0.0), Vec3::new(100.0, 100.0, 0.0)];
        assert!(matches!(
            smooth_geometry(&w, None, &a),
            Err(SmoothError::TurnRadius { waypoint: 1, source: TurnRadiusError::LoadFactor(_) })
        ));
    }
}
