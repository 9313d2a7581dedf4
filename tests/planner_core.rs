//! Planner core: waypoint graph and k-best paths on the shipped missions, random fields and
//! the known traps (sparse fields, lattices, coplanar sites).

use proptest::prelude::*;
use rendezvous::geometry::{Obstacle, Vec3};
use rendezvous::plan::{WaypointPlan, waypoint_plan};
use rendezvous::scenario::Scenario;
use rendezvous::testkit::{FieldSpec, random_scenario};
use std::collections::HashSet;
use std::path::Path;

fn mission(name: &str) -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("missions").join(name)).unwrap()
}

/// Every invariant the issue names for k-best paths.
fn check_plan(s: &Scenario, plan: &WaypointPlan, k: usize) {
    let margin = s.max_clearance();
    for (u, paths) in s.uavs.iter().zip(&plan.uavs) {
        assert!(!paths.candidates.is_empty(), "{}: no path", u.id);
        assert!(paths.candidates.len() <= k);
        let mut seen = HashSet::new();
        let mut last = 0.0;
        // The paper's model ranks candidates by length; an autopilot's by their climb-costed
        // weight in its derated envelope (issue 23), which is not checked here.
        let paper = u.aircraft.guidance == rendezvous::scenario::Guidance::Paper;
        for p in &paths.candidates {
            let w = plan.waypoints(p);
            assert_eq!(w[0], u.position, "{}: path must start at the UAV", u.id);
            assert_eq!(*w.last().unwrap(), s.target, "{}: path must end at the target", u.id);
            let uniq: HashSet<u32> = p.nodes.iter().copied().collect();
            assert_eq!(uniq.len(), p.nodes.len(), "{}: loop in {:?}", u.id, p.nodes);
            assert!(seen.insert(p.nodes.clone()), "{}: duplicate path", u.id);
            assert!(!paper || p.length >= last - 1e-9, "{}: lengths must not decrease", u.id);
            last = p.length;
            let poly: f64 = w.windows(2).map(|x| x[0].metric_distance(&x[1])).sum();
            assert!((poly - p.length).abs() < 1e-6 * poly.max(1.0));
            for seg in w.windows(2) {
                for (j, o) in s.obstacles.iter().enumerate() {
                    let d = o.distance_to_segment(seg[0], seg[1]);
                    assert!(d >= margin - 1e-6, "{}: segment passes {d:.2} m from obstacle[{j}]", u.id);
                }
                assert!(s.bounds.contains(seg[0]) && s.bounds.contains(seg[1]));
            }
        }
    }
}

#[test]
fn shipped_missions_plan() {
    for name in ["paper-3uav.toml", "buildings-3uav.toml", "large-10uav.toml"] {
        let s = mission(name);
        let plan = waypoint_plan(&s, s.k).unwrap_or_else(|e| panic!("{name}: {e}"));
        check_plan(&s, &plan, s.k);
        // A candidate whose ground track has no altitude profile within the gradients is
        // dropped since routes and altitudes are planned apart (issue 23): one of five of
        // buildings-3uav's uav1.
        // Fewer still where graph paths fly the same path (issue 23: they are dropped).
        for p in &plan.uavs {
            assert!(
                p.candidates.len() + 1 >= s.k || p.duplicates > 0,
                "{name}: {} has {} of {} paths and no duplicates",
                p.id,
                p.candidates.len(),
                s.k
            );
        }
    }
}

/// The largest distance from a point of polyline `a` (sampled every metre) to polyline `b`.
fn farthest_from(a: &[Vec3], b: &[Vec3]) -> f64 {
    let to_b = |p: Vec3| {
        b.windows(2)
            .map(|s| {
                let d = s[1] - s[0];
                let t = ((p - s[0]).dot(&d) / d.norm_squared().max(1e-12)).clamp(0.0, 1.0);
                p.metric_distance(&(s[0] + d * t))
            })
            .fold(f64::INFINITY, f64::min)
    };
    let mut worst: f64 = 0.0;
    for s in a.windows(2) {
        let n = s[0].metric_distance(&s[1]).ceil().max(1.0) as usize;
        for i in 0..=n {
            worst = worst.max(to_b(s[0] + (s[1] - s[0]) * (i as f64 / n as f64)));
        }
    }
    worst
}

/// Issue 23 item 4: a UAV's kept candidates are distinct on what is flown (their shortcut
/// polylines), checked here independently of the planner's own measure: each pair is more
/// than the duplicate tolerance apart somewhere. On the paper's mission every graph path of
/// every UAV shortcuts to the straight line to the target: one candidate each, the others
/// counted as duplicates, and the plan JSON says so.
#[test]
fn kept_candidates_are_distinct_as_flown_and_counted() {
    use rendezvous::plan::search::flown::{FLOWN_SAME_TOLERANCE_M, flown_overlap};
    for name in ["paper-3uav.toml", "large-10uav.toml"] {
        let s = mission(name);
        let plan = waypoint_plan(&s, s.k).unwrap_or_else(|e| panic!("{name}: {e}"));
        for p in &plan.uavs {
            for i in 0..p.routes.len() {
                for j in 0..i {
                    let (a, b) = (&p.routes[j], &p.routes[i]);
                    let apart = farthest_from(a, b).max(farthest_from(b, a));
                    assert!(
                        apart > FLOWN_SAME_TOLERANCE_M,
                        "{name}: {} ranks {} and {} are {apart:.1} m apart",
                        p.id,
                        j + 1,
                        i + 1
                    );
                    assert!(flown_overlap(a, b) <= s.planner.max_overlap + 1e-12, "{name}: {}", p.id);
                }
            }
            assert_eq!(p.overlaps.len(), p.routes.len());
        }
        if name == "paper-3uav.toml" {
            for p in &plan.uavs {
                assert_eq!((p.routes.len(), p.routes[0].len()), (1, 2), "{}: one straight candidate", p.id);
                assert!(p.duplicates >= s.k - 1, "{}: {} duplicates", p.id, p.duplicates);
            }
            let planned = rendezvous::plandoc::build::plan_scenario(&s, s.k).unwrap();
            for (u, p) in planned.doc.uavs.iter().zip(&plan.uavs) {
                assert_eq!(u.distinct_candidates, Some(u.candidates.len()));
                assert_eq!((u.distinct_candidates, u.duplicates_dropped), (Some(1), Some(p.duplicates)), "{}", u.id);
            }
        } else {
            // A field with real alternatives keeps k distinct candidates for most UAVs.
            let full = plan.uavs.iter().filter(|p| p.routes.len() == s.k).count();
            assert!(full >= 8, "{name}: {full} of {} UAVs with {} distinct candidates", plan.uavs.len(), s.k);
        }
    }
}

/// Regression: with vertices outside the box simply dropped, about half of random sparse
/// 26-obstacle fields left some UAV without a path.
#[test]
fn sparse_fields_stay_connected() {
    for seed in 0..60 {
        let s = random_scenario(seed, FieldSpec { uavs: 3, obstacles: 26, ..FieldSpec::default() });
        let plan = waypoint_plan(&s, 3).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        check_plan(&s, &plan, 3);
    }
}

fn with_obstacles(mut s: Scenario, obstacles: Vec<Obstacle>) -> Scenario {
    s.obstacles = obstacles;
    s
}

/// Regression: obstacles on a lattice are co-spherical; their flat tetrahedra must become
/// one vertex, never duplicates or zero-length edges.
#[test]
fn lattice_obstacles_give_no_duplicate_nodes() {
    let base = random_scenario(1, FieldSpec { uavs: 3, obstacles: 0, ..FieldSpec::default() });
    let mut obs = Vec::new();
    for i in 0..6 {
        for j in 0..6 {
            for k in 0..3 {
                obs.push(Obstacle::Sphere {
                    center: Vec3::new(1000.0 + 600.0 * i as f64, 1000.0 + 600.0 * j as f64, 150.0 + 150.0 * k as f64),
                    radius: 20.0,
                });
            }
        }
    }
    let s = with_obstacles(base, obs);
    let plan = waypoint_plan(&s, 5).unwrap();
    check_plan(&s, &plan, 5);
    let g = &plan.graph;
    let tol = 1e-3;
    let mut cells: std::collections::HashMap<(i64, i64, i64), Vec<Vec3>> = Default::default();
    for p in &g.nodes {
        let key = ((p.x / 1.0).floor() as i64, (p.y / 1.0).floor() as i64, (p.z / 1.0).floor() as i64);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = cells.get(&(key.0 + dx, key.1 + dy, key.2 + dz)) {
                        assert!(list.iter().all(|q| q.metric_distance(p) > tol), "duplicate node near {p:?}");
                    }
                }
            }
        }
        cells.entry(key).or_default().push(*p);
    }
    for u in 0..g.len() as u32 {
        for (v, w) in g.neighbors(u) {
            assert!(w > tol, "zero-length edge {u}-{v}");
        }
    }
}

/// Regression: every site at one altitude is a flat input for a 3D Delaunay.
#[test]
fn coplanar_sites_plan() {
    let mut s = random_scenario(2, FieldSpec { uavs: 3, obstacles: 20, ..FieldSpec::default() });
    let z = 300.0;
    for o in &mut s.obstacles {
        if let Obstacle::Sphere { center, .. } = o {
            center.z = z;
        }
    }
    for u in &mut s.uavs {
        u.position.z = z;
    }
    s.target.z = z;
    s.obstacles.retain(|o| {
        s.uavs.iter().all(|u| o.distance_to_point(u.position) > 30.0) && o.distance_to_point(s.target) > 30.0
    });
    let plan = waypoint_plan(&s, 4).unwrap();
    check_plan(&s, &plan, 4);
}

#[test]
fn uav_walled_in_gets_an_error_naming_it() {
    let mut s = random_scenario(3, FieldSpec { uavs: 2, obstacles: 10, ..FieldSpec::default() });
    let p = s.uavs[1].position;
    // A ring of spheres all around uav2, close enough to block every way out.
    for dx in [-1.0f64, 0.0, 1.0] {
        for dy in [-1.0f64, 0.0, 1.0] {
            for dz in [-1.0f64, 0.0, 1.0] {
                if dx == 0.0 && dy == 0.0 && dz == 0.0 {
                    continue;
                }
                let dir = Vec3::new(dx, dy, dz).normalize();
                s.obstacles.push(Obstacle::Sphere { center: p + dir * 45.0, radius: 25.0 });
            }
        }
    }
    let err = waypoint_plan(&s, 3).unwrap_err().to_string();
    assert!(err.contains("uav2"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    #[test]
    fn random_fields_give_valid_k_best_paths(seed in 0u64..1_000_000, uavs in 1usize..6, obstacles in 0usize..60, cyl in 0.0f64..0.5, k in 1usize..7) {
        let s = random_scenario(seed, FieldSpec { uavs, obstacles, size_m: 3000.0, cylinder_share: cyl, k });
        match waypoint_plan(&s, k) {
            Ok(plan) => check_plan(&s, &plan, k),
            // Only a walled-in UAV or target may fail, and it must say which.
            Err(e) => prop_assert!(e.to_string().contains("uav") || e.to_string().contains("target"), "{}", e),
        }
    }
}

/// Issue 10 item 5: with autopilot guidance no candidate uses an edge steeper than the
/// aircraft's climb/sink gradient, even when the direct way to the target is steeper; if the
/// graph has no such path, the error names the UAV and the limit.
#[test]
fn candidates_keep_the_climb_limit() {
    use rendezvous::plan::flyable::envelope::SlopeLimits;
    use rendezvous::plan::flyable::fit::smooth_path;
    use rendezvous::plan::flyable::smooth::check_line_gradients;
    let mut s = random_scenario(4, FieldSpec { uavs: 2, obstacles: 26, ..FieldSpec::default() });
    s.target = Vec3::new(4000.0, 4000.0, 580.0);
    s.obstacles.retain(|o| o.distance_to_point(s.target) > 100.0);
    // uav1 starts 900 m from the target, 500 m below it: a gradient of 0.56 (limit 0.2).
    s.uavs[0].position = Vec3::new(3300.0, 3450.0, 80.0);
    s.obstacles.retain(|o| o.distance_to_point(s.uavs[0].position) > 100.0);
    // The random fields are made for the paper's model; these UAVs fly an autopilot's envelope.
    for u in &mut s.uavs {
        u.aircraft.guidance = rendezvous::scenario::Guidance::Autopilot;
    }
    let slopes = SlopeLimits::of(&s.uavs[0].aircraft);
    assert!(slopes.climb < 0.25, "{slopes}");
    match waypoint_plan(&s, 3) {
        Ok(plan) => {
            check_plan(&s, &plan, 3);
            // Routes may be steep; what is flown keeps the gradients (the altitude profile).
            for (u, paths) in s.uavs.iter().zip(&plan.uavs) {
                for w in &paths.routes {
                    let p = smooth_path(w, Some(u.course()), &u.aircraft, &plan.obstacles, &s.bounds).unwrap();
                    assert!(check_line_gradients(&p).is_ok(), "{}: a line steeper than {slopes}", u.id);
                }
            }
        }
        Err(e) => {
            // A 500 m climb on a short track: named, with the height and the runs.
            let e = e.to_string();
            assert!(e.contains("uav1") && e.contains("climbing 500.0 m") && e.contains("straight run"), "{e}");
        }
    }
}

/// Where a flown piece strays from the polyline the corridor was sampled on (a turn's arcs
/// cut inside their corner: issue 23's dense fields), the corridor is narrowed along it
/// ([`Ground::keep_clear_along`]) and a profile fitted again keeps that piece's heights
/// clear: a pole 25 m beside a level leg is outside the corridor's margin, so the profile
/// stays level; narrowed along a piece passing over the pole, it climbs or sinks by it.
#[test]
fn a_corridor_narrowed_along_a_stray_piece_keeps_its_heights_clear() {
    use rendezvous::geometry::{ObstacleIndex, Segment};
    use rendezvous::plan::flyable::profile::{PROFILE_EXTRA_MARGIN_M, fit_either_in, ground};
    use rendezvous::plan::flyable::smooth::smooth_geometry;
    use rendezvous::scenario::{Aircraft, Bounds};
    let a = Aircraft::default();
    let w = [Vec3::new(0.0, 0.0, 100.0), Vec3::new(2000.0, 0.0, 100.0)];
    let path = smooth_geometry(&w, Some(Vec3::x()), &a).unwrap();
    let pole = Obstacle::Sphere { center: Vec3::new(1000.0, 25.0, 100.0), radius: 1.0 };
    let obstacles = ObstacleIndex::new(vec![pole]);
    let bounds = Bounds::UNBOUNDED;
    let c = a.clearance_m;
    let mut track = ground(&path, &obstacles, c, &bounds);
    let level = fit_either_in(&track, &path, &a, &obstacles, c, &bounds).unwrap();
    let z_at = |p: &rendezvous::plan::flyable::smooth::SmoothedPath, x: f64| {
        let s = p.segments.iter().find(|s| s.start().x <= x && x <= s.end().x).unwrap();
        let t = (x - s.start().x) / (s.end().x - s.start().x);
        s.start().z + (s.end().z - s.start().z) * t
    };
    assert!((z_at(&level, 1000.0) - 100.0).abs() < 1e-6, "the pole leaves the corridor as it was");
    let stray = Segment::Line { start: Vec3::new(900.0, 25.0, 100.0), end: Vec3::new(1100.0, 25.0, 100.0) };
    assert!(track.keep_clear_along(&stray, &obstacles, c, &bounds));
    assert!(!track.keep_clear_along(&stray, &obstacles, c, &bounds), "narrowed once is narrowed");
    let clear = fit_either_in(&track, &path, &a, &obstacles, c, &bounds).unwrap();
    let z = z_at(&clear, 1000.0);
    let need = 1.0 + c + PROFILE_EXTRA_MARGIN_M;
    assert!((z - 100.0).abs() >= need - 1e-6, "over or under the pole by {need} m: at {z:.2} m");
    // Ends as they were.
    assert_eq!((clear.start(), clear.end()), (w[0], w[1]));
}
