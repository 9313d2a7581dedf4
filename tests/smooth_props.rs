//! Properties of the transitions and of whole smoothed paths (spec Secs. 2-6, 10).

use proptest::prelude::*;
use rendezvous::geometry::{DIRECTION_MIN_NORM, ObstacleIndex, Segment, Vec3};
use rendezvous::plan::flyable::fit::smooth_path;
use rendezvous::plan::flyable::smooth::smooth_geometry;
use rendezvous::plan::flyable::transitions::{self, Corner, CornerShape, Transition, TransitionKind};
use rendezvous::plan::flyable::turn_radius::{min_turn_radius, plane_inclination};
use rendezvous::plan::flyable::validate::{distance_to_point, validate_path};
use rendezvous::scenario::{Aircraft, Bounds, Guidance};
use std::f64::consts::PI;

fn vec3() -> impl Strategy<Value = Vec3> {
    (-50.0..50.0f64, -50.0..50.0f64, -50.0..50.0f64).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn angle(a: Vec3, b: Vec3) -> f64 {
    a.cross(&b).norm().atan2(a.dot(&b))
}

/// Chord-sum length of densely sampled arcs.
fn sampled_length(tr: &Transition) -> f64 {
    tr.arcs
        .iter()
        .map(|a| {
            let n = ((a.sweep * 4000.0).ceil() as usize).max(64);
            (0..n)
                .map(|i| {
                    a.point_at_angle(a.sweep * i as f64 / n as f64)
                        .metric_distance(&a.point_at_angle(a.sweep * (i + 1) as f64 / n as f64))
                })
                .sum::<f64>()
        })
        .sum()
}

/// Every property of spec Sec. 10 for one built transition.
fn check_transition(c: &Corner, tr: &Transition, r: f64) -> Result<(), TestCaseError> {
    let scale = r.max(1.0).max(c.w2.norm());
    let tol = 1e-8 * scale;
    let entry = tr.entry(c);
    let exit = tr.exit(c);
    let first = tr.arcs.first().unwrap();
    let last = tr.arcs.last().unwrap();
    prop_assert!(first.start.metric_distance(&entry) < tol, "entry");
    prop_assert!(angle(first.tangent_at_angle(0.0), c.q1) < 1e-8, "entry tangent");
    prop_assert!(last.end().metric_distance(&exit) < tol, "exit {}", last.end().metric_distance(&exit));
    prop_assert!(angle(last.tangent_at_angle(last.sweep), c.q2) < 1e-8, "exit tangent");
    for w in tr.arcs.windows(2) {
        prop_assert!(w[0].end().metric_distance(&w[1].start) < tol, "arc joint");
        prop_assert!(angle(w[0].tangent_at_angle(w[0].sweep), w[1].tangent_at_angle(0.0)) < 1e-8, "arc tangent");
    }
    for a in &tr.arcs {
        prop_assert!((a.radius - r).abs() <= 1e-12 * r, "radius");
        prop_assert!(a.axis.cross(&c.u).norm() < 1e-9, "arc plane");
        for i in 0..=16 {
            let p = a.point_at_angle(a.sweep * i as f64 / 16.0);
            prop_assert!((p - c.w2).dot(&c.u).abs() < tol, "point off the plane");
        }
    }
    let closest = tr.arcs.iter().map(|a| distance_to_point(&Segment::from(*a), c.w2)).fold(f64::INFINITY, f64::min);
    prop_assert!((closest - tr.delta).abs() < 1e-7 * scale, "closest {closest} vs {}", tr.delta);
    let sampled = sampled_length(tr);
    prop_assert!((sampled - tr.length).abs() <= 1e-6 * tr.length, "length {sampled} vs {}", tr.length);
    let closed = match tr.kind {
        TransitionKind::Simple => transitions::delta_l_simple(c.beta, r),
        TransitionKind::Gamma1 | TransitionKind::Gamma2 => transitions::delta_l_gamma(c.beta, r, tr.dg),
        TransitionKind::Loop => transitions::delta_l_loop(c.beta, r, tr.extra_loops),
        TransitionKind::Straight => 0.0,
    };
    prop_assert!((tr.delta_l() - closed).abs() < 1e-9 * scale, "DeltaL closed form");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Every transition type on a random 3D triple, at the turn radius of the triple's
    /// plane for a random aircraft.
    #[test]
    fn every_transition_type_is_exact(
        w1 in vec3(), w2 in vec3(), w3 in vec3(),
        va in 8.0..40.0f64, eta in 1.2..5.0f64,
        f in 0.0..1.0f64, extra in 0u32..4,
    ) {
        let (Some(q1), Some(q2)) = ((w2 - w1).try_normalize(DIRECTION_MIN_NORM), (w3 - w2).try_normalize(DIRECTION_MIN_NORM)) else { return Ok(()) };
        let c = Corner::new(w2, q1, q2);
        prop_assume!(c.shape == CornerShape::Turn && c.beta > 0.03 && c.beta < PI - 0.03);
        let theta = plane_inclination(q1.cross(&q2));
        let r = min_turn_radius(va, eta, theta).unwrap();
        let ds = transitions::simple_distance(c.beta, r);
        let s = transitions::simple(&c, r);
        check_transition(&c, &s, r)?;
        prop_assert!((s.delta - ds).abs() < 1e-9 * ds.max(1.0));
        for dg in [0.0, f * ds, ds] {
            let g1 = transitions::gamma1(&c, r, dg);
            let g2 = transitions::gamma2(&c, r, dg);
            check_transition(&c, &g1, r)?;
            check_transition(&c, &g2, r)?;
            prop_assert!((g1.length - g2.length).abs() < 1e-9 * g1.length, "gamma1 == gamma2 length");
            prop_assert!(g1.delta_l() >= s.delta_l() - 1e-9 * r);
            prop_assert!(g1.x >= g1.e - 1e-9 * r, "d2g >= d1g");
        }
        let l = transitions::loop_turn(&c, r, extra);
        check_transition(&c, &l, r)?;
        prop_assert!(l.arcs[0].start.metric_distance(&w2) < 1e-9 * r.max(w2.norm()));
        let l0 = transitions::loop_turn(&c, r, 0);
        prop_assert!((l.length - l0.length - 2.0 * PI * r * extra as f64).abs() < 1e-9 * l.length);
        prop_assert!(transitions::delta_l_gamma(c.beta, r, 0.0) < l0.delta_l());
    }

    /// Random multi-corner 3D paths: the whole smoothed path passes `validate`, and its
    /// closed-form length equals the flown length and the densely sampled length.
    #[test]
    fn random_paths_are_valid(
        start in vec3(),
        steps in prop::collection::vec((vec3(), 0.2..3.0f64), 1..9),
        course in prop::option::of(vec3()),
        va in 10.0..30.0f64, eta in 1.5..4.0f64, sensor in 0.0..200.0f64,
    ) {
        let mut w = vec![start * 10.0];
        for (d, len) in &steps {
            let Some(d) = d.try_normalize(DIRECTION_MIN_NORM) else { return Ok(()) };
            let last = *w.last().unwrap();
            w.push(last + d * (len * 100.0));
        }
        let aircraft = Aircraft { airspeed_mps: va, max_load_factor: eta, sensor_range_m: sensor, guidance: Guidance::Paper, ..Aircraft::default() };
        let obstacles = ObstacleIndex::new(Vec::new());
        let p = smooth_path(&w, course, &aircraft, &obstacles, &Bounds::UNBOUNDED).unwrap();
        let v = validate_path(&p, w[0], *w.last().unwrap(), &aircraft, &obstacles, &Bounds::UNBOUNDED);
        prop_assert!(v.is_empty(), "{v:?}");
        prop_assert!((p.length - p.closed_form_length()).abs() < 1e-9 * p.length.max(1.0));
        let pts = rendezvous::geometry::Path::new(p.segments.clone()).sample_chord(1e-8);
        let sampled: f64 = pts.windows(2).map(|q| q[0].metric_distance(&q[1])).sum();
        prop_assert!((sampled - p.length).abs() <= 1e-6 * p.length.max(1.0), "{sampled} vs {}", p.length);
        for t in &p.turns {
            if t.kind() != TransitionKind::Straight {
                prop_assert!(t.transition.delta <= sensor + 1e-9);
                prop_assert!((t.transition.radius - t.min_radius).abs() <= 1e-12 * t.min_radius);
            }
        }
    }
}

fn level() -> Aircraft {
    Aircraft {
        airspeed_mps: 20.0,
        max_load_factor: 2.0,
        sensor_range_m: 1000.0,
        guidance: Guidance::Paper,
        ..Aircraft::default()
    }
}

/// Spec Sec. 10: the right-angle level turn, every type, against the table.
#[test]
fn golden_right_angle_every_type() {
    let c = Corner::new(Vec3::new(10.0, 0.0, 0.0), Vec3::x(), Vec3::y());
    let table = [
        (transitions::simple(&c, 1.0), 1.0, 1.0, -0.429204),
        (transitions::gamma1(&c, 1.0, 0.2), 0.663325, 2.110563, -0.025689),
        (transitions::gamma2(&c, 1.0, 0.2), 2.110563, 0.663325, -0.025689),
        (transitions::gamma1(&c, 1.0, 0.0), 0.0, 2.732051, 0.933141),
        (transitions::loop_turn(&c, 1.0, 0), 0.0, 0.0, 9.550106),
    ];
    for (tr, e, x, dl) in table {
        assert!((tr.e - e).abs() < 1e-6 && (tr.x - x).abs() < 1e-6 && (tr.delta_l() - dl).abs() < 1e-6, "{tr:?}");
    }
}

/// A climbing right-angle turn: plane inclined 45 deg, r = 35.050168 m (va 20, eta 2),
/// a simple fillet with tangent length r.
#[test]
fn golden_climbing_turn() {
    let w = [Vec3::zeros(), Vec3::new(500.0, 0.0, 0.0), Vec3::new(500.0, 500.0, 500.0)];
    let p = smooth_geometry(&w, None, &level()).unwrap();
    let t = &p.turns[0];
    assert_eq!(t.kind(), TransitionKind::Simple);
    assert!((t.inclination.to_degrees() - 45.0).abs() < 1e-9);
    assert!((t.transition.radius - 35.050168).abs() < 1e-6);
    assert!((t.transition.e - 35.050168).abs() < 1e-6);
    assert!(validate_path(&p, w[0], w[2], &level(), &ObstacleIndex::new(Vec::new()), &Bounds::UNBOUNDED).is_empty());
}

/// Near and exact reversals: a loop, G1, never NaN; the exact one is 7 pi r / 3 long.
#[test]
fn golden_near_reversal() {
    let r0 = min_turn_radius(20.0, 2.0, 0.0).unwrap();
    for eps in [0.0f64, 1e-12, 1e-8, 1e-6, 1e-3, 0.05] {
        let w =
            [Vec3::zeros(), Vec3::new(1000.0, 0.0, 0.0), Vec3::new(1000.0 - 900.0 * eps.cos(), 900.0 * eps.sin(), 0.0)];
        let p = smooth_geometry(&w, None, &level()).unwrap();
        if eps <= 1e-3 {
            assert_eq!(p.turns[0].kind(), TransitionKind::Loop, "eps {eps}");
        }
        assert!(p.length.is_finite());
        let v = validate_path(&p, w[0], w[2], &level(), &ObstacleIndex::new(Vec::new()), &Bounds::UNBOUNDED);
        assert!(v.is_empty(), "eps {eps}: {v:?}");
        if eps == 0.0 {
            assert!((p.turns[0].transition.length - 7.0 * PI * r0 / 3.0).abs() < 1e-9 * r0);
        }
    }
}

/// Eq. (1) table of spec Sec. 10.
#[test]
fn golden_turn_radius_table() {
    for (deg, r) in [(0.0f64, 23.549337), (30.0, 31.309035), (90.0, 40.788649)] {
        assert!((min_turn_radius(20.0, 2.0, deg.to_radians()).unwrap() - r).abs() < 1e-6);
    }
}

/// A fillet that cuts into an obstacle near the corner loses clearance (the plain smoothing
/// says why); `smooth_path` repairs the corner with a tighter turn that keeps it (issue 13).
#[test]
fn smoothing_that_loses_clearance_is_rejected_or_repaired() {
    let w = [Vec3::zeros(), Vec3::new(500.0, 0.0, 0.0), Vec3::new(500.0, 500.0, 0.0)];
    let a = Aircraft { clearance_m: 3.0, ..level() };
    let near_fillet = Vec3::new(494.0, 6.0, 0.0);
    let obstacles =
        ObstacleIndex::new(vec![rendezvous::geometry::Obstacle::Sphere { center: near_fillet, radius: 1.0 }]);
    assert!(obstacles.segment_is_clear(w[0], w[1], 3.0) && obstacles.segment_is_clear(w[1], w[2], 3.0));
    let plain = rendezvous::plan::flyable::smooth::smooth_geometry(&w, None, &a).unwrap();
    let err = plain.check_field(&obstacles, a.clearance_m, &Bounds::UNBOUNDED).unwrap_err();
    assert!(err.to_string().contains("loses clearance"), "{err}");
    let p = smooth_path(&w, None, &a, &obstacles, &Bounds::UNBOUNDED).unwrap();
    assert_eq!(p.turns[0].case, "repair");
    assert!(p.turns[0].transition.dg < plain.turns[0].transition.dg, "a tighter turn");
    let v = rendezvous::plan::flyable::validate::validate_path(&p, w[0], w[2], &a, &obstacles, &Bounds::UNBOUNDED);
    assert!(v.is_empty(), "{v:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Waypoints on a coarse lattice: duplicates, collinear points, exact reversals and
    /// segments far shorter than the turn radius are common. Never a NaN, always valid.
    #[test]
    fn degenerate_lattice_paths_are_valid(
        pts in prop::collection::vec((-3i32..=3, -3i32..=3, -1i32..=1), 2..10),
        spacing in prop::sample::select(vec![0.5, 5.0, 40.0, 400.0]),
        course in prop::option::of((-1i32..=1, -1i32..=1)),
        sensor in prop::sample::select(vec![0.0, 5.0, 40.0, 1e6]),
    ) {
        let w: Vec<Vec3> = pts.iter().map(|&(x, y, z)| Vec3::new(x as f64, y as f64, z as f64) * spacing).collect();
        let course = course.map(|(x, y)| Vec3::new(x as f64, y as f64, 0.0));
        let aircraft = Aircraft { airspeed_mps: 20.0, max_load_factor: 2.5, sensor_range_m: sensor, guidance: Guidance::Paper, ..Aircraft::default() };
        let obstacles = ObstacleIndex::new(Vec::new());
        match smooth_path(&w, course, &aircraft, &obstacles, &Bounds::UNBOUNDED) {
            Err(rendezvous::plan::flyable::smooth::SmoothError::TooFewWaypoints(_)) => {}
            Err(e) => prop_assert!(false, "{e}"),
            Ok(p) => {
                prop_assert!(p.length.is_finite());
                let v = validate_path(&p, w[0], *w.last().unwrap(), &aircraft, &obstacles, &Bounds::UNBOUNDED);
                prop_assert!(v.is_empty(), "{v:?}");
                prop_assert!((p.length - p.closed_form_length()).abs() < 1e-8 * p.length.max(1.0));
                let extra = 0.37 * p.length + 1.0;
                // Tiny paths may have no device for a given deficit (an honest error);
                // whatever is returned is exact and valid.
                if let Ok((q, _)) = rendezvous::plan::rendezvous::lengthen::lengthen(&p, p.length + extra, &aircraft, &obstacles, &Bounds::UNBOUNDED) {
                    prop_assert!((q.length - p.length - extra).abs() < 1e-6);
                    let v = validate_path(&q, w[0], *w.last().unwrap(), &aircraft, &obstacles, &Bounds::UNBOUNDED);
                    prop_assert!(v.is_empty(), "{v:?}");
                }
            }
        }
    }
}
