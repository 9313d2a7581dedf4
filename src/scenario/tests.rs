//! The mission file's parsing and validation, on one example and its variants.

use super::*;

pub(crate) const EXAMPLE: &str = r#"
name = "t"
k = 3
[origin]
lat = 22.3149
lon = 87.3105
alt_m = 50.0
[bounds]
min = [-500.0, -500.0, 60.0]
max = [5500.0, 5500.0, 600.0]
[aircraft]
airspeed_mps = 20.0
max_load_factor = 2.5
sensor_range_m = 40.0
clearance_m = 15.0
[target]
position = [5000.0, 5000.0, 300.0]
[[obstacle]]
center = [1200.0, 900.0, 250.0]
radius = 20.0
[[obstacle]]
kind = "cylinder"
center = [2500.0, 2600.0]
radius = 60.0
height_m = 420.0
[[uav]]
id = "uav1"
sysid = 1
position = [0.0, 300.0, 200.0]
heading_deg = 45.0
[[uav]]
id = "uav2"
sysid = 2
position = [300.0, 0.0, 200.0]
heading_deg = 405.0
airspeed_mps = 25.0
"#;

fn problems(text: &str) -> Vec<Problem> {
    Scenario::parse(text, "m.toml").unwrap_err().problems
}

#[test]
fn example_parses_with_overrides() {
    let s = Scenario::parse(EXAMPLE, "m.toml").unwrap();
    assert_eq!(s.k, 3);
    assert_eq!(s.obstacles.len(), 2);
    assert!(matches!(s.obstacles[1], Obstacle::Cylinder { top_z, .. } if top_z == 420.0));
    assert_eq!(s.uavs[1].aircraft.airspeed_mps, 25.0);
    // No range written: the default band about its own cruise speed.
    assert!((s.uavs[1].aircraft.max_airspeed_mps - 25.0 * (1.0 + crate::scenario::DEFAULT_SPEED_BAND)).abs() < 1e-9);
    assert!((s.uavs[1].aircraft.min_airspeed_mps - 25.0 * (1.0 - crate::scenario::DEFAULT_SPEED_BAND)).abs() < 1e-9);
    assert_eq!(s.uavs[1].heading_deg, 45.0);
    assert_eq!(s.uavs[0].aircraft.airspeed_mps, 20.0);
    assert_eq!(s.rendezvous, RendezvousMode::CommonTime);
}

#[test]
fn negative_radius_names_line_and_field() {
    let text = EXAMPLE.replace("radius = 20.0", "radius = -20.0");
    let p = problems(&text);
    assert_eq!(p.len(), 1, "{p:?}");
    assert_eq!(p[0].field, "obstacle[0].radius");
    assert_eq!(p[0].line, 20);
    assert!(p[0].message.contains("positive"));
}

#[test]
fn unknown_key_is_rejected_with_line() {
    let text = EXAMPLE.replace("k = 3", "k = 3\nspeed = 4");
    let err = Scenario::parse(&text, "m.toml").unwrap_err();
    assert_eq!(err.problems[0].line, 4, "{err}");
    assert!(err.to_string().contains("speed"), "{err}");
}

#[test]
fn planner_max_overlap_is_parsed_and_checked() {
    assert_eq!(Scenario::parse(EXAMPLE, "m.toml").unwrap().planner.max_overlap, DEFAULT_MAX_OVERLAP);
    let text = format!("{EXAMPLE}\n[planner]\nmax_overlap = 0.3\n");
    assert_eq!(Scenario::parse(&text, "m.toml").unwrap().planner.max_overlap, 0.3);
    let text = format!("{EXAMPLE}\n[planner]\nmax_overlap = 1.5\n");
    let err = Scenario::parse(&text, "m.toml").unwrap_err();
    assert_eq!(err.problems[0].field, "planner.max_overlap", "{err}");
    assert!(err.problems[0].line > 0, "{err}");
    let text = format!("{EXAMPLE}\n[planner]\nmax_overlap = 0.3\ndiversity = 2\n");
    let err = Scenario::parse(&text, "m.toml").unwrap_err();
    assert!(err.to_string().contains("diversity"), "{err}");
}

#[test]
fn every_listed_problem_is_reported() {
    let text = EXAMPLE
        .replace("k = 3", "k = 0")
        .replace("max_load_factor = 2.5", "max_load_factor = 1.0")
        .replace("id = \"uav2\"", "id = \"uav1\"")
        .replace("sysid = 2", "sysid = 1")
        .replace("position = [5000.0, 5000.0, 300.0]", "position = [5000.0, 5000.0, nan]")
        .replace("position = [300.0, 0.0, 200.0]", "position = [1200.0, 900.0, 250.0]");
    let err = Scenario::parse(&text, "m.toml").unwrap_err();
    let fields: Vec<&str> = err.problems.iter().map(|p| p.field.as_str()).collect();
    for f in ["k", "aircraft.max_load_factor", "uav[1].id", "uav[1].sysid", "target.position[2]", "uav[1].position"] {
        assert!(fields.contains(&f), "{f} missing in {err}");
    }
    let text = err.to_string();
    assert!(text.contains("inside obstacle[0]"), "{text}");
    assert!(text.lines().all(|l| l.starts_with("m.toml:")), "{text}");
}

#[test]
fn target_outside_bounds_and_infinite_values() {
    let text = EXAMPLE
        .replace("position = [5000.0, 5000.0, 300.0]", "position = [9000.0, 5000.0, 300.0]")
        .replace("heading_deg = 45.0", "heading_deg = inf");
    let p = problems(&text);
    assert!(p.iter().any(|p| p.field == "target.position" && p.message.contains("outside the bounds")));
    assert!(p.iter().any(|p| p.field == "uav[0].heading_deg" && p.message.contains("finite")));
}

#[test]
fn inconsistent_speed_range() {
    let text =
        EXAMPLE.replace("airspeed_mps = 20.0", "airspeed_mps = 20.0\nmin_airspeed_mps = 30.0\nmax_airspeed_mps = 25.0");
    let p = problems(&text);
    assert!(p.iter().any(|p| p.message.contains("inconsistent aircraft limits")), "{p:?}");
}

#[test]
fn envelope_defaults_overrides_and_bad_values() {
    let s = Scenario::parse(EXAMPLE, "m.toml").unwrap();
    let a = s.uavs[0].aircraft;
    assert_eq!(a.guidance, Guidance::Autopilot);
    assert_eq!((a.max_climb_mps, a.max_sink_mps, a.max_bank_deg), (5.0, 5.0, 45.0));
    assert_eq!((a.l1_period_s, a.l1_damping), (DEFAULT_L1_PERIOD_S, DEFAULT_L1_DAMPING));
    let text = EXAMPLE
        .replace("clearance_m = 15.0", "clearance_m = 15.0\nguidance = \"paper\"\nmax_climb_mps = 3.0")
        .replace("airspeed_mps = 25.0", "airspeed_mps = 25.0\nguidance = \"autopilot\"\nmax_bank_deg = 30.0");
    let s = Scenario::parse(&text, "m.toml").unwrap();
    assert_eq!((s.uavs[0].aircraft.guidance, s.uavs[0].aircraft.max_climb_mps), (Guidance::Paper, 3.0));
    let b = s.uavs[1].aircraft;
    assert_eq!((b.guidance, b.max_climb_mps, b.max_bank_deg), (Guidance::Autopilot, 3.0, 30.0));
    let text = EXAMPLE.replace(
        "clearance_m = 15.0",
        "clearance_m = 15.0\nmax_bank_deg = 90.0\nmax_sink_mps = -1.0\nl1_period_s = 0.0",
    );
    let fields: Vec<String> = problems(&text).into_iter().map(|p| p.field).collect();
    for f in ["aircraft.max_bank_deg", "aircraft.max_sink_mps", "aircraft.l1_period_s"] {
        assert!(fields.iter().any(|x| x == f), "{f} missing in {fields:?}");
    }
    let err = Scenario::parse(&EXAMPLE.replace("clearance_m = 15.0", "guidance = \"ardu\""), "m.toml").unwrap_err();
    assert!(err.to_string().starts_with("m.toml:15:") && err.to_string().contains("`ardu`"), "{err}");
}

#[test]
fn garbage_never_panics() {
    for text in ["", "[[[", "name = 1", "k = 99999999999999999999", "\u{0}", &EXAMPLE[..200]] {
        assert!(Scenario::parse(text, "x.toml").is_err());
    }
}
