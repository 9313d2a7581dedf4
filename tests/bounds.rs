//! The flyable box: every planned path (final, and every candidate the smoothing keeps)
//! stays inside `[bounds]`, checked here by dense sampling independent of the planner's
//! closed-form arc extents; the arc extents themselves against sampling; candidates
//! leaving the box rejected with the reason; the Voronoi diagram built inset from the
//! faces.

use proptest::prelude::*;
use rendezvous::geometry::{Arc, DIRECTION_MIN_NORM, Obstacle, ObstacleIndex, Segment, Unit, Vec3};
use rendezvous::plan::flyable::field::BOUNDS_TOL_M;
use rendezvous::plan::flyable::fit::smooth_path;
use rendezvous::plan::flyable::smooth::{SmoothError, smooth_geometry};
use rendezvous::plan::flyable::validate::{Violation, validate_path};
use rendezvous::plan::graph::{
    VORONOI_MARGIN_MAX_SHARE, VORONOI_MARGIN_TURN_RADII, largest_vertical_turn_radius, voronoi_box,
};
use rendezvous::plan::rendezvous::lengthen::lengthen;
use rendezvous::plan::rendezvous::{UavCandidates, match_lengths};
use rendezvous::plan::{FlyablePlan, flyable_plan};
use rendezvous::scenario::{Aircraft, Bounds, Guidance, RendezvousMode, Scenario};
use rendezvous::testkit::{FieldSpec, random_scenario};
use std::f64::consts::{PI, TAU};
use std::path::Path;

fn mission(name: &str) -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("missions").join(name)).unwrap()
}

/// A point of an arc at angle `t`, from the segment's fields alone.
fn arc_point(center: Vec3, axis: Vec3, start: Vec3, t: f64) -> Vec3 {
    let e1 = start - center;
    let e2 = axis.cross(&e1);
    center + e1 * t.cos() + e2 * t.sin()
}

/// Dense samples of a segment: line ends (a line's extremes), arcs every 1 cm of arc
/// length (an arc deviates from its samples by under `r (1 - cos(0.005 / r))`, far below
/// a micrometre for the radii here) and their ends.
fn dense_points(seg: &Segment) -> Vec<Vec3> {
    match *seg {
        Segment::Line { start, end } => vec![start, end],
        Segment::Arc { center, axis, radius_m, start, sweep_rad, rise_m } => {
            let n = ((radius_m * sweep_rad / 0.01).ceil() as usize).max(16);
            (0..=n)
                .map(|i| {
                    let f = i as f64 / n as f64;
                    arc_point(center, axis.into_inner(), start, sweep_rad * f) + Vec3::new(0.0, 0.0, rise_m * f)
                })
                .collect()
        }
    }
}

/// How far the segments reach beyond the box (0 if inside), by dense sampling.
fn sampled_excess(segments: &[Segment], b: &Bounds) -> f64 {
    let mut worst = 0.0f64;
    for s in segments {
        for p in dense_points(s) {
            for i in 0..3 {
                worst = worst.max(b.min[i] - p[i]).max(p[i] - b.max[i]);
            }
        }
    }
    worst
}

/// Every final path and every candidate the smoothing kept lies inside the bounds.
fn check_inside(name: &str, s: &Scenario, plan: &FlyablePlan) {
    let b = &s.bounds;
    let tol = BOUNDS_TOL_M + 1e-9;
    for (i, (u, spec)) in plan.rendezvous.uavs.iter().zip(&s.uavs).enumerate() {
        let e = sampled_excess(&u.final_path.segments, b);
        assert!(e <= tol, "{name}: {} final path leaves the bounds by {e:.4} m", u.id);
        let end = plan.arrival_point(i);
        let v = validate_path(&u.final_path, spec.position, end, &spec.aircraft, &plan.waypoints.obstacles, b);
        assert!(v.is_empty(), "{name}: {}: {v:?}", u.id);
        for (i, c) in u.smoothed.iter().enumerate() {
            if let Ok(p) = c {
                let e = sampled_excess(&p.segments, b);
                assert!(e <= tol, "{name}: {} candidate {} leaves the bounds by {e:.4} m", u.id, i + 1);
            }
        }
    }
}

/// The margin rule: every Voronoi vertex (every graph node but the UAVs and the target)
/// keeps `min(VORONOI_MARGIN_TURN_RADII r, VORONOI_MARGIN_MAX_SHARE extent)` from the faces.
fn check_margin(name: &str, s: &Scenario, plan: &FlyablePlan) {
    let r = largest_vertical_turn_radius(s);
    let size = s.bounds.size();
    let g = &plan.waypoints.graph;
    let vbox = voronoi_box(s);
    for i in 0..3 {
        let m = (VORONOI_MARGIN_TURN_RADII * r).min(VORONOI_MARGIN_MAX_SHARE * size[i]);
        assert!((vbox.min[i] - s.bounds.min[i] - m).abs() < 1e-9 && (s.bounds.max[i] - vbox.max[i] - m).abs() < 1e-9);
    }
    let special: Vec<u32> = g.uav_nodes.iter().copied().chain([g.target_node]).collect();
    for (n, p) in g.nodes.iter().enumerate() {
        if special.contains(&(n as u32)) {
            continue;
        }
        for i in 0..3 {
            assert!(
                p[i] >= vbox.min[i] - 1e-6 && p[i] <= vbox.max[i] + 1e-6,
                "{name}: node {n} at {p:?} is in the margin (Voronoi box {vbox:?})"
            );
        }
    }
}

/// The paper mission in a thin slab (z 60..200, a ceiling at the paper UAVs' altitude):
/// the paths hug the floor and the ceiling; one UAV sits on the ceiling, one in the
/// margin.
fn slab_paper() -> Scenario {
    let mut s = mission("paper-3uav.toml");
    s.name = "paper-slab".into();
    s.bounds.max.z = 200.0;
    s.target.z = 150.0;
    for (u, z) in s.uavs.iter_mut().zip([200.0, 180.0, 70.0]) {
        u.position.z = z;
    }
    for o in &mut s.obstacles {
        if let Obstacle::Sphere { center, .. } = o {
            center.z = 60.0 + (center.z - 60.0) * (140.0 / 540.0);
        }
    }
    let keep_out = s.max_clearance() + 5.0;
    let points: Vec<Vec3> = s.uavs.iter().map(|u| u.position).chain([s.target]).collect();
    s.obstacles.retain(|o| points.iter().all(|&p| o.distance_to_point(p) > keep_out));
    s
}

/// A random field squeezed into a slab z 60..200 (obstacles, UAVs, target mapped
/// linearly onto it).
fn slab_random(seed: u64) -> Scenario {
    let mut s = random_scenario(seed, FieldSpec::default());
    let map = |z: f64| 60.0 + (z - 60.0) * (140.0 / 540.0);
    s.bounds.max.z = 200.0;
    s.target.z = map(s.target.z);
    for u in &mut s.uavs {
        u.position.z = map(u.position.z);
    }
    for o in &mut s.obstacles {
        if let Obstacle::Sphere { center, .. } = o {
            center.z = map(center.z);
        }
    }
    let keep_out = s.max_clearance() + 5.0;
    let points: Vec<Vec3> = s.uavs.iter().map(|u| u.position).chain([s.target]).collect();
    s.obstacles.retain(|o| points.iter().all(|&p| o.distance_to_point(p) > keep_out));
    s
}

fn both_modes(s: &Scenario) -> Vec<Scenario> {
    let mut out = vec![s.clone()];
    let mut c = s.clone();
    c.rendezvous = RendezvousMode::CommonTime;
    for u in &mut c.uavs {
        u.aircraft.min_airspeed_mps = u.aircraft.airspeed_mps * 0.75;
        u.aircraft.max_airspeed_mps = u.aircraft.airspeed_mps * 1.25;
    }
    out.push(c);
    out
}

/// Regression: a planned path dipped to z = -3.9 m with bounds.min z = 0 (and on the
/// paper mission to 3.8 m below its floor): turns at waypoints on the box faces.
#[test]
fn planned_paths_stay_inside_the_bounds() {
    let mut fields =
        vec![mission("paper-3uav.toml"), mission("buildings-3uav.toml"), mission("large-10uav.toml"), slab_paper()];
    fields.extend((1..=6).map(slab_random));
    let mut planned = 0;
    for f in &fields {
        for s in both_modes(f) {
            let name = format!("{} ({:?})", s.name, s.rendezvous);
            match flyable_plan(&s, s.k) {
                Ok(plan) => {
                    check_inside(&name, &s, &plan);
                    check_margin(&name, &s, &plan);
                    planned += 1;
                }
                // A squeezed random field may be infeasible; the shipped ones must plan.
                Err(e) => assert!(s.name.starts_with("random"), "{name}: {e}"),
            }
        }
    }
    // All 20 plan today; a few squeezed random fields may become infeasible with changes.
    assert!(planned >= 14, "only {planned} of {} fields planned", 2 * fields.len());
}

/// A vertical corner on the floor (a sharp V, too tight for anything but a loop): the loop
/// leaves the box below it. The smoothing rejects it with the reason, `validate` names
/// the segment and the excess, and without a floor the same path is fine.
#[test]
fn candidate_leaving_the_bounds_is_rejected_with_reason() {
    let a = Aircraft { sensor_range_m: 40.0, guidance: Guidance::Paper, ..Aircraft::default() };
    let w = [Vec3::new(0.0, 0.0, 100.0), Vec3::new(20.0, 0.0, 0.0), Vec3::new(40.0, 0.0, 100.0)];
    let b = Bounds { min: Vec3::new(-1000.0, -1000.0, 0.0), max: Vec3::new(1000.0, 1000.0, 500.0) };
    let none = ObstacleIndex::new(Vec::new());
    let geo = smooth_geometry(&w, None, &a).unwrap();
    assert!(geo.turns.iter().any(|t| t.kind() == rendezvous::plan::flyable::transitions::TransitionKind::Loop));
    let deep = sampled_excess(&geo.segments, &b);
    assert!(deep > 1.0, "the loop must dip below the floor, got {deep}");

    let v = validate_path(&geo, w[0], w[2], &a, &none, &b);
    let worst = v
        .iter()
        .filter_map(|x| match x {
            Violation::OutOfBounds { exit, .. } => Some(*exit),
            _ => None,
        })
        .max_by(|x, y| x.excess_m().total_cmp(&y.excess_m()))
        .expect("an OutOfBounds violation");
    assert_eq!((worst.axis, worst.face()), (2, "min"), "{worst}");
    assert!((worst.excess_m() - deep).abs() < 1e-3, "{} vs sampled {deep}", worst.excess_m());
    assert!(v.iter().all(|x| matches!(x, Violation::OutOfBounds { .. })), "{v:?}");
    assert!(v.iter().any(|x| x.to_string().contains("leaves the flyable box")));

    let err = smooth_path(&w, None, &a, &none, &b).unwrap_err();
    assert!(matches!(err, SmoothError::OutOfBounds { .. }), "{err}");
    assert!(err.to_string().contains("bounds.min z"), "{err}");
    assert!(smooth_path(&w, None, &a, &none, &Bounds::UNBOUNDED).is_ok());

    // In the rendezvous stage the candidate stays in the output, rejected with the reason,
    // and the UAV flies its other candidate.
    let good = vec![w[0], Vec3::new(20.0, 300.0, 100.0), w[2]];
    let u =
        UavCandidates { id: "v".into(), position: w[0], course: None, aircraft: a, candidates: vec![w.to_vec(), good] };
    let plan = match_lengths(&[u], RendezvousMode::EqualLength, &none, &b).unwrap();
    let r = &plan.uavs[0];
    let reason = r.smoothed[0].as_ref().unwrap_err().to_string();
    assert!(reason.contains("leaves the flyable box"), "{reason}");
    assert_eq!(r.chosen_rank, 2);
    assert!(sampled_excess(&r.final_path.segments, &b) <= BOUNDS_TOL_M);
}

/// Lengthening near the floor: a level path at 1 m above it, up over a ridge and down
/// again, in a vertical plane. With a tiny sensor range the corners are gamma1 turns,
/// which the paper's order turns into loops; a loop at the first corner would dip below
/// the floor, so it must go elsewhere (or the deficit be closed some other way), and the
/// result is exact and valid.
#[test]
fn lengthening_keeps_inside_the_bounds() {
    let a = Aircraft { sensor_range_m: 0.05, guidance: Guidance::Paper, ..Aircraft::default() };
    let none = ObstacleIndex::new(Vec::new());
    let z0 = 61.0;
    let b = Bounds { min: Vec3::new(-500.0, -2000.0, 60.0), max: Vec3::new(5000.0, 2000.0, 600.0) };
    let w = [
        Vec3::new(0.0, 0.0, z0),
        Vec3::new(1000.0, 0.0, z0),
        Vec3::new(2000.0, 0.0, z0 + 300.0),
        Vec3::new(3000.0, 0.0, z0),
        Vec3::new(4000.0, 0.0, z0),
    ];
    let p = smooth_path(&w, Some(Vec3::x()), &a, &none, &b).unwrap();
    let mut seen_out = false;
    for extra in [0.5, 20.0, 150.0, 400.0, 1200.0, 3000.0] {
        let (q, steps) = lengthen(&p, p.length + extra, &a, &none, &b).unwrap();
        assert!((q.length - p.length - extra).abs() < 1e-6, "{extra}");
        let e = sampled_excess(&q.segments, &b);
        assert!(e <= BOUNDS_TOL_M, "{extra}: leaves by {e} ({steps:?})");
        assert!(validate_path(&q, w[0], w[4], &a, &none, &b).is_empty());
        // Without a floor the same lengthening may go below it.
        if let Ok((q, _)) = lengthen(&p, p.length + extra, &a, &none, &Bounds::UNBOUNDED) {
            seen_out |= sampled_excess(&q.segments, &b) > 1.0;
        }
    }
    assert!(seen_out, "the test should exercise a move that would leave the box");
}

/// A UAV with random waypoint candidates (jittered straight lines to the target).
fn random_uav(i: usize, start: Vec3, heading: f64, target: Vec3, jitter: &[Vec<(f64, f64, f64)>]) -> UavCandidates {
    let candidates = jitter
        .iter()
        .map(|j| {
            let n = j.len();
            let mut w = vec![start];
            for (s, &(a, b, c)) in j.iter().enumerate() {
                let t = (s + 1) as f64 / (n + 1) as f64;
                w.push(start.lerp(&target, t) + Vec3::new(a, b, c));
            }
            w.push(target);
            w
        })
        .collect();
    let aircraft = Aircraft {
        min_airspeed_mps: 15.0,
        max_airspeed_mps: 25.0,
        sensor_range_m: 10.0,
        clearance_m: 10.0,
        ..Aircraft::default()
    };
    UavCandidates {
        id: format!("uav{i}"),
        position: start,
        course: Some(Vec3::new(heading.sin(), heading.cos(), 0.0)),
        aircraft,
        candidates,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random candidate sets in a box barely larger than their waypoints (so turns,
    /// loops and bumps at the outer waypoints would leave it): whatever the rendezvous
    /// returns, in both modes, stays inside, final paths and kept candidates alike.
    #[test]
    fn rendezvous_in_a_tight_box_stays_inside(
        uavs in prop::collection::vec(
            ((-2000.0..2000.0f64, -2000.0..2000.0f64, 150.0..450.0f64), 0.0..6.3f64,
             prop::collection::vec(prop::collection::vec(
                 (-300.0..300.0f64, -300.0..300.0f64, -80.0..80.0f64), 1..5), 1..5)),
            2..=5),
        slack in 0.0..60.0f64,
    ) {
        let target = Vec3::new(0.0, 0.0, 300.0);
        let input: Vec<UavCandidates> = uavs
            .iter()
            .enumerate()
            .map(|(i, ((x, y, z), h, j))| random_uav(i, Vec3::new(*x, *y, *z), *h, target, j))
            .collect();
        let mut lo = target;
        let mut hi = target;
        for w in input.iter().flat_map(|u| &u.candidates).flatten() {
            lo = lo.inf(w);
            hi = hi.sup(w);
        }
        let b = Bounds { min: lo - Vec3::new(slack, slack, slack), max: hi + Vec3::new(slack, slack, slack) };
        let none = ObstacleIndex::new(Vec::new());
        for mode in [RendezvousMode::EqualLength, RendezvousMode::CommonTime] {
            let Ok(plan) = match_lengths(&input, mode, &none, &b) else { continue };
            for (u, spec) in plan.uavs.iter().zip(&input) {
                let e = sampled_excess(&u.final_path.segments, &b);
                prop_assert!(e <= BOUNDS_TOL_M, "{mode:?} {}: final path leaves by {e}", u.id);
                let v = validate_path(&u.final_path, spec.position, target, &spec.aircraft, &none, &b);
                prop_assert!(v.is_empty(), "{v:?}");
                for c in u.smoothed.iter().flatten() {
                    let e = sampled_excess(&c.segments, &b);
                    prop_assert!(e <= BOUNDS_TOL_M, "{mode:?} {}: kept candidate leaves by {e}", u.id);
                }
            }
        }
    }
}

fn unit_vec() -> impl Strategy<Value = Vec3> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter_map("nonzero", |(x, y, z)| Vec3::new(x, y, z).try_normalize(DIRECTION_MIN_NORM))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// The closed-form extent of an arc along each axis equals dense sampling's (and
    /// contains every sample).
    #[test]
    fn arc_extent_matches_dense_sampling(
        c in (-500.0..500.0f64, -500.0..500.0f64, -500.0..500.0f64),
        axis in unit_vec(), dir in unit_vec(),
        r in 1.0..200.0f64, sweep in 0.0..(3.0 * TAU),
        special in 0usize..4,
    ) {
        let center = Vec3::new(c.0, c.1, c.2);
        // Some arcs in exactly horizontal or vertical planes (degenerate axis components).
        let axis = [axis, Vec3::z(), Vec3::x(), (Vec3::x() + Vec3::y()).normalize()][special];
        let Some(e1) = (dir - axis * dir.dot(&axis)).try_normalize(DIRECTION_MIN_NORM) else { return Ok(()) };
        let sweep = if special == 3 { PI } else { sweep };
        let a = Arc::new(center, Unit::new_unchecked(axis), center + e1 * r, sweep);
        let (lo, hi) = a.bounding_box();
        let seg = Segment::from(a);
        let (slo, shi) = seg.bounding_box();
        prop_assert_eq!((lo, hi), (slo, shi));
        let n = 20_000;
        let mut mn = Vec3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut mx = -mn;
        for k in 0..=n {
            let p = arc_point(center, axis, a.start, sweep * k as f64 / n as f64);
            mn = mn.inf(&p);
            mx = mx.sup(&p);
        }
        // Sampling misses an extreme by at most r (1 - cos(dt / 2)).
        let miss = r * (1.0 - (0.5 * sweep / n as f64).cos()) + 1e-9 * (r + center.norm());
        for i in 0..3 {
            prop_assert!(lo[i] <= mn[i] + 1e-9 * (r + center.norm()), "axis {i}: lo {} > sampled {}", lo[i], mn[i]);
            prop_assert!(hi[i] >= mx[i] - 1e-9 * (r + center.norm()), "axis {i}: hi {} < sampled {}", hi[i], mx[i]);
            prop_assert!(mn[i] - lo[i] <= miss, "axis {i}: lo {} far below sampled {}", lo[i], mn[i]);
            prop_assert!(hi[i] - mx[i] <= miss, "axis {i}: hi {} far above sampled {}", hi[i], mx[i]);
        }
    }
}
