use super::lengthen::{MATCH_TOL_M, lengthen};
use super::*;

fn aircraft() -> Aircraft {
    Aircraft {
        airspeed_mps: 20.0,
        min_airspeed_mps: 15.0,
        max_airspeed_mps: 25.0,
        max_load_factor: 2.0,
        sensor_range_m: 30.0,
        clearance_m: 5.0,
        acceptance_radius_m: 5.0,
        guidance: crate::scenario::Guidance::Paper,
        ..Aircraft::default()
    }
}

#[test]
fn lengthening_is_exact() {
    let w = [Vec3::zeros(), Vec3::new(300.0, 0.0, 0.0), Vec3::new(300.0, 300.0, 20.0), Vec3::new(0.0, 400.0, 0.0)];
    let obstacles = ObstacleIndex::new(Vec::new());
    let b = Bounds::UNBOUNDED;
    let p = smooth_path(&w, Some(Vec3::y()), &aircraft(), &obstacles, &b).unwrap();
    for extra in [0.0, 0.5, 3.0, 17.0, 123.4, 1000.0] {
        let (q, _steps) = lengthen(&p, p.length + extra, &aircraft(), &obstacles, &b).unwrap();
        assert!((q.length - p.length - extra).abs() < 1e-6, "{extra}: {}", q.length - p.length);
        assert!(validate_path(&q, w[0], w[3], &aircraft(), &obstacles, &b).is_empty());
    }
}

mod flat_tests {
    use super::*;
    use crate::geometry::Segment;
    use crate::plan::flyable::envelope::{ProfileError, SlopeLimits, flat_turn_radius};
    use crate::plan::flyable::smooth::{check_line_gradients, smooth_geometry};
    use crate::plan::flyable::validate::{Violation, validate};

    fn autopilot() -> Aircraft {
        Aircraft {
            airspeed_mps: 20.0,
            min_airspeed_mps: 16.0,
            max_airspeed_mps: 24.0,
            sensor_range_m: 200.0,
            clearance_m: 10.0,
            tas_factor: 1.04,
            ..Aircraft::default()
        }
    }

    /// A climbing, turning path: long legs so that the L1-sized turns fit.
    fn climbing() -> [Vec3; 5] {
        [
            Vec3::new(0.0, 0.0, 100.0),
            Vec3::new(1500.0, 0.0, 160.0),
            Vec3::new(1800.0, 1400.0, 240.0),
            Vec3::new(400.0, 2200.0, 200.0),
            Vec3::new(600.0, 3600.0, 300.0),
        ]
    }

    #[test]
    fn flat_turns_are_level_on_the_envelope_radius_and_lines_within_the_gradients() {
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        let w = climbing();
        let p = smooth_path(&w, Some(Vec3::x()), &a, &obstacles, &Bounds::UNBOUNDED).unwrap();
        assert!(p.flat);
        let r = flat_turn_radius(&a, 20.0).unwrap();
        let lim = SlopeLimits::of(&a);
        let mut arcs = 0;
        for s in &p.segments {
            match s {
                Segment::Arc { axis, radius_m, .. } => {
                    arcs += 1;
                    assert!((axis.z.abs() - 1.0).abs() < 1e-12, "inclined arc {s:?}");
                    assert!((radius_m - r).abs() < 1e-9, "{radius_m} vs {r}");
                }
                Segment::Line { start, end } => {
                    assert!(lim.allows_rise((end - start).xy().norm(), end.z - start.z), "{start:?} {end:?}")
                }
            }
        }
        assert!(arcs >= 3);
        // Every turn sits at its waypoint's altitude.
        for t in &p.turns {
            for arc in &t.transition.arcs {
                assert!((arc.center.z - t.corner.w2.z).abs() < 1e-9);
            }
        }
        assert!(validate_path(&p, w[0], w[4], &a, &obstacles, &Bounds::UNBOUNDED).is_empty());
        // Ground track: the closed form is exact on it; the climbs make the path longer.
        assert!((p.closed_form_length() - p.ground_length()).abs() < 1e-6);
        assert!(p.length > p.ground_length());
    }

    #[test]
    fn flat_lengthening_is_exact_in_three_dimensions() {
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        let w = climbing();
        let b = Bounds::UNBOUNDED;
        let p = smooth_path(&w, Some(Vec3::x()), &a, &obstacles, &b).unwrap();
        for extra in [0.0, 0.3, 7.0, 55.5, 400.0, 2500.0] {
            let (q, steps) = lengthen(&p, p.length + extra, &a, &obstacles, &b).unwrap();
            assert!((q.length - p.length - extra).abs() < MATCH_TOL_M, "{extra}: {}", q.length - p.length - extra);
            let v = validate_path(&q, w[0], w[4], &a, &obstacles, &b);
            assert!(v.is_empty(), "{extra}: {v:?} after {steps:?}");
        }
    }

    #[test]
    fn a_turn_climbs_where_the_lines_alone_are_too_short_for_the_height() {
        use crate::plan::flyable::profile::{TurnHeights, fit_altitudes};
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        let b = Bounds::UNBOUNDED;
        let lim = SlopeLimits::at_airspeed(&a, a.airspeed_mps).climb;
        // The ground track (flat paths: its altitudes do not move it): one right-angle turn.
        let at = |z: f64| [Vec3::new(0.0, 0.0, 100.0), Vec3::new(600.0, 0.0, 100.0), Vec3::new(600.0, 600.0, z)];
        let level = smooth_path(&at(100.0), Some(Vec3::x()), &a, &obstacles, &b).unwrap();
        let (mut lines, mut arcs) = (0.0, 0.0);
        for s in &level.segments {
            match *s {
                Segment::Line { start, end } => lines += (end - start).xy().norm(),
                Segment::Arc { radius_m, sweep_rad, .. } => arcs += radius_m * sweep_rad,
            }
        }
        assert!(arcs > 100.0, "{arcs}");
        // More height than the lines' run gives, less than lines and arcs give.
        let z = 100.0 + lim * (lines + 0.5 * arcs);
        let p = smooth_path(&at(z), Some(Vec3::x()), &a, &obstacles, &b).unwrap();
        assert!(p.lead_helix.is_none() && p.last_helix.is_none(), "no helix needed");
        assert!(p.turns.iter().any(|t| t.rise > 1.0), "{:?}", p.turns.iter().map(|t| t.rise).collect::<Vec<_>>());
        assert!((p.end().z - z).abs() < 1e-9);
        let v = validate_path(&p, at(z)[0], at(z)[2], &a, &obstacles, &b);
        assert!(v.is_empty(), "{v:?}");
        // With level turns the same track has no profile.
        let flat = smooth_geometry(&at(z), Some(Vec3::x()), &a).unwrap();
        assert!(fit_altitudes(&flat, &a, &obstacles, a.clearance_m, &b, TurnHeights::Level).is_err());
    }

    #[test]
    fn a_line_at_the_gradient_limit_takes_a_small_deficit_on_a_climbing_bump() {
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        let b = Bounds::UNBOUNDED;
        // One straight line climbing at 99% of the climb gradient: no turn to lower, and a
        // level bump would take run the climb needs.
        let lim = SlopeLimits::at_airspeed(&a, a.airspeed_mps).climb;
        let w = [Vec3::new(0.0, 0.0, 100.0), Vec3::new(2000.0, 0.0, 100.0 + 0.99 * lim * 2000.0)];
        let p = smooth_path(&w, None, &a, &obstacles, &b).unwrap();
        assert!(p.lead_helix.is_none() && p.last_helix.is_none() && p.bumps.is_empty());
        for extra in [0.5, 20.0, 97.0] {
            let (q, steps) = lengthen(&p, p.length + extra, &a, &obstacles, &b).unwrap();
            assert!((q.length - p.length - extra).abs() < MATCH_TOL_M, "{extra}: {}", q.length - p.length - extra);
            assert!(steps.iter().any(|s| matches!(s.action, super::lengthen::StepAction::Bump { .. })), "{steps:?}");
            let bump = q.bumps[0];
            assert!(bump.gradient > 0.0 && bump.gradient < 0.99 * lim, "{bump:?}");
            // Every piece climbs at one gradient, below the line's before.
            for s in &q.segments {
                let g = match *s {
                    Segment::Line { start, end } => (end.z - start.z) / (end - start).xy().norm(),
                    Segment::Arc { radius_m, sweep_rad, rise_m, .. } => rise_m / (radius_m * sweep_rad),
                };
                assert!((g - bump.gradient).abs() < 1e-9, "{extra}: {s:?} at {g} vs {}", bump.gradient);
            }
            let v = validate_path(&q, w[0], w[1], &a, &obstacles, &b);
            assert!(v.is_empty(), "{extra}: {v:?}");
        }
    }

    #[test]
    fn a_steep_route_gets_a_profile_a_climb_beyond_the_run_a_helix_and_no_room_an_error_with_its_numbers() {
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        // The route climbs 200 m over its first 500 m; the profile spreads it over the run.
        let w = [Vec3::new(0.0, 0.0, 100.0), Vec3::new(500.0, 0.0, 300.0), Vec3::new(3000.0, 0.0, 300.0)];
        let p = smooth_path(&w, None, &a, &obstacles, &Bounds::UNBOUNDED).unwrap();
        assert!(check_line_gradients(&p).is_ok() && (p.end().z - 300.0).abs() < 1e-9);
        // 600 m up over 1000 m of ground: no profile on this track alone, so a helix climbs
        // at the start, and the path is valid (level turns, every piece within the gradients).
        let w = [Vec3::new(0.0, 0.0, 100.0), Vec3::new(1000.0, 0.0, 700.0)];
        let q = smooth_path(&w, None, &a, &obstacles, &Bounds::UNBOUNDED).unwrap();
        let h = q.lead_helix.or(q.last_helix).expect("a helix");
        assert!(h.rise.abs() > 0.0 && h.gradient().abs() <= q.slope.climb + 1e-12, "{h:?}");
        assert!(q.start().metric_distance(&w[0]) < 1e-9 && q.end().metric_distance(&w[1]) < 1e-9);
        let v = validate_path(&q, w[0], w[1], &a, &obstacles, &Bounds::UNBOUNDED);
        assert!(v.is_empty(), "{v:?}");
        // In a box 100 m wide no circle fits: the error says why, with the numbers.
        let narrow = Bounds { min: Vec3::new(-50.0, -50.0, 0.0), max: Vec3::new(1050.0, 50.0, 1000.0) };
        match smooth_path(&w, None, &a, &obstacles, &narrow) {
            Err(SmoothError::Profile(ProfileError::NoHelix { profile: source, max_turns, radius_m })) => {
                let ProfileError::Unreachable { need_m, needed_run_m, run_m, gradient, .. } = *source else {
                    panic!("{source:?}")
                };
                assert!((need_m - 600.0).abs() < 1e-9 && run_m <= 1000.0 + 1e-9, "{need_m} {run_m}");
                assert!((needed_run_m - 600.0 / gradient).abs() < 1e-6 && gradient < 0.4 && gradient > 0.1);
                assert!(max_turns > 0 && radius_m > 50.0, "{max_turns} {radius_m}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn validate_checks_the_autopilot_envelope() {
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        let b = Bounds::UNBOUNDED;
        let w = climbing();
        let mut p = smooth_path(&w, Some(Vec3::x()), &a, &obstacles, &b).unwrap();
        // The same corners smoothed in inclined planes: not level, and too tight.
        let paper = Aircraft { guidance: crate::scenario::Guidance::Paper, ..a };
        let inclined = smooth_path(&w, Some(Vec3::x()), &paper, &obstacles, &b).unwrap();
        let v = validate(
            &inclined.segments,
            &crate::plan::flyable::validate::Requirements {
                start: w[0],
                target: w[4],
                course: Some(Vec3::x()),
                aircraft: &a,
                obstacles: &obstacles,
                bounds: &b,
                sensor_waypoints: &[],
            },
        );
        assert!(v.iter().any(|x| matches!(x, Violation::NotLevel { .. })), "{v:?}");
        assert!(v.iter().any(|x| matches!(x, Violation::RadiusBelowBound { .. })), "{v:?}");
        // A line made steeper than the limit.
        let i = p.segments.iter().position(|s| matches!(s, Segment::Line { .. })).unwrap();
        if let Segment::Line { end, .. } = &mut p.segments[i] {
            end.z += 500.0;
        }
        let v = validate_path(&p, w[0], w[4], &a, &obstacles, &b);
        assert!(v.iter().any(|x| matches!(x, Violation::TooSteep { .. })), "{v:?}");
    }
}
