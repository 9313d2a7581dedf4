//! Aircraft limits from the autopilot: the plan uses the stricter of what the mission file
//! says and what the autopilot will actually do, and records where each value came from.
//!
//! A plan the autopilot cannot follow is worse than a conservative one: ArduPlane clamps a
//! commanded airspeed to `AIRSPEED_MIN..AIRSPEED_MAX`, never banks beyond `ROLL_LIMIT_DEG`
//! and never climbs faster than `TECS_CLMB_MAX`, whatever the plan assumed. So each limit
//! is the stricter of the two, and a value the autopilot did not report (another autopilot,
//! a lost answer) leaves the file's value in force.

use crate::plandoc::doc::LimitDoc;
use crate::scenario::Aircraft;
use std::collections::BTreeMap;

/// The parameters `fly` reads from every aircraft before planning (ArduPlane 4.5 names).
pub const AUTOPILOT_PARAMS: &[&str] = &[
    "AIRSPEED_CRUISE",
    "AIRSPEED_MIN",
    "AIRSPEED_MAX",
    "ROLL_LIMIT_DEG",
    "TECS_CLMB_MAX",
    "TECS_SINK_MAX",
    "NAVL1_PERIOD",
    "NAVL1_DAMPING",
    "WP_RADIUS",
];

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LimitsError {
    #[error(
        "uav \"{uav}\": no airspeed satisfies both the mission file ({file_min:.1}..{file_max:.1} m/s) and the autopilot (AIRSPEED_MIN {ap_min:.1}, AIRSPEED_MAX {ap_max:.1} m/s)"
    )]
    NoAirspeed { uav: String, file_min: f64, file_max: f64, ap_min: f64, ap_max: f64 },
}

/// Which way a limit is stricter.
#[derive(Clone, Copy)]
enum Stricter {
    Lower,
    Higher,
}

/// `aircraft` with every limit the autopilot reported in `params` applied, and the record
/// of every value used. Values that are not finite and positive are ignored (and say so):
/// a parameter of 0 means "disabled" on some autopilots, never "zero metres per second".
pub fn apply(
    uav: &str,
    aircraft: &Aircraft,
    params: &BTreeMap<String, f32>,
) -> Result<(Aircraft, Vec<LimitDoc>), LimitsError> {
    let mut a = *aircraft;
    let mut docs = Vec::new();
    let read = |name: &str| params.get(name).map(|&v| v as f64);
    let limit = |field: &str, file: f64, name: &str, way: Stricter, docs: &mut Vec<LimitDoc>| -> f64 {
        let ap = read(name);
        let (value, source) = match ap {
            Some(v) if v.is_finite() && v > 0.0 => {
                let ap_stricter = match way {
                    Stricter::Lower => v < file,
                    Stricter::Higher => v > file,
                };
                if ap_stricter { (v, format!("autopilot {name}")) } else { (file, "mission file".to_string()) }
            }
            Some(v) => (file, format!("mission file (autopilot {name} = {v} ignored)")),
            None => (file, format!("mission file ({name} not reported)")),
        };
        docs.push(LimitDoc { name: field.to_string(), value, source, mission: file, autopilot: ap });
        value
    };
    a.min_airspeed_mps = limit("min_airspeed_mps", a.min_airspeed_mps, "AIRSPEED_MIN", Stricter::Higher, &mut docs);
    a.max_airspeed_mps = limit("max_airspeed_mps", a.max_airspeed_mps, "AIRSPEED_MAX", Stricter::Lower, &mut docs);
    a.max_bank_deg = limit("max_bank_deg", a.max_bank_deg, "ROLL_LIMIT_DEG", Stricter::Lower, &mut docs);
    a.max_climb_mps = limit("max_climb_mps", a.max_climb_mps, "TECS_CLMB_MAX", Stricter::Lower, &mut docs);
    a.max_sink_mps = limit("max_sink_mps", a.max_sink_mps, "TECS_SINK_MAX", Stricter::Lower, &mut docs);
    // A longer L1 period or more damping means a longer look-ahead: wider turns.
    a.l1_period_s = limit("l1_period_s", a.l1_period_s, "NAVL1_PERIOD", Stricter::Higher, &mut docs);
    a.l1_damping = limit("l1_damping", a.l1_damping, "NAVL1_DAMPING", Stricter::Higher, &mut docs);
    if a.min_airspeed_mps > a.max_airspeed_mps {
        return Err(LimitsError::NoAirspeed {
            uav: uav.to_string(),
            file_min: aircraft.min_airspeed_mps,
            file_max: aircraft.max_airspeed_mps,
            ap_min: read("AIRSPEED_MIN").unwrap_or(f64::NAN),
            ap_max: read("AIRSPEED_MAX").unwrap_or(f64::NAN),
        });
    }
    let cruise = a.airspeed_mps.clamp(a.min_airspeed_mps, a.max_airspeed_mps);
    let source = if cruise == a.airspeed_mps {
        "mission file".to_string()
    } else {
        format!("mission file, clamped into {:.1}..{:.1} m/s", a.min_airspeed_mps, a.max_airspeed_mps)
    };
    docs.insert(
        0,
        LimitDoc {
            name: "airspeed_mps".into(),
            value: cruise,
            source,
            mission: aircraft.airspeed_mps,
            autopilot: read("AIRSPEED_CRUISE"),
        },
    );
    a.airspeed_mps = cruise;
    // Recorded only: every waypoint of ours carries its own acceptance radius (param2),
    // which ArduPlane uses instead of WP_RADIUS.
    docs.push(LimitDoc {
        name: "acceptance_radius_m".into(),
        value: a.acceptance_radius_m,
        source: "mission file (NAV_WAYPOINT param2; WP_RADIUS applies only where param2 is 0)".into(),
        mission: a.acceptance_radius_m,
        autopilot: read("WP_RADIUS"),
    });
    Ok((a, docs))
}

/// The record of the mission file's own limits, for plans made without an autopilot.
pub fn from_file(aircraft: &Aircraft) -> Vec<LimitDoc> {
    let empty = BTreeMap::new();
    let (_, mut docs) = apply("", aircraft, &empty).expect("the mission file's own limits are consistent");
    for d in &mut docs {
        if d.source.starts_with("mission file") {
            d.source = "mission file".into();
        }
    }
    docs
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(list: &[(&str, f32)]) -> BTreeMap<String, f32> {
        list.iter().map(|(n, v)| (n.to_string(), *v)).collect()
    }

    #[test]
    fn the_stricter_value_wins_and_every_source_is_recorded() {
        let file = Aircraft {
            airspeed_mps: 20.0,
            min_airspeed_mps: 15.0,
            max_airspeed_mps: 28.0,
            max_bank_deg: 50.0,
            max_climb_mps: 3.0,
            ..Aircraft::default()
        };
        let ap = params(&[
            ("AIRSPEED_MIN", 18.0),
            ("AIRSPEED_MAX", 30.0),
            ("ROLL_LIMIT_DEG", 45.0),
            ("TECS_CLMB_MAX", 5.0),
            ("TECS_SINK_MAX", 0.0),
            ("NAVL1_PERIOD", 20.0),
        ]);
        let (a, docs) = apply("uav1", &file, &ap).unwrap();
        assert_eq!((a.min_airspeed_mps, a.max_airspeed_mps), (18.0, 28.0));
        assert_eq!((a.max_bank_deg, a.max_climb_mps, a.l1_period_s), (45.0, 3.0, 20.0));
        assert_eq!(a.max_sink_mps, file.max_sink_mps);
        assert_eq!(a.airspeed_mps, 20.0);
        let by = |n: &str| docs.iter().find(|d| d.name == n).unwrap().clone();
        assert_eq!(by("min_airspeed_mps").source, "autopilot AIRSPEED_MIN");
        assert_eq!(by("max_climb_mps").source, "mission file");
        assert_eq!(by("max_climb_mps").autopilot, Some(5.0));
        assert!(by("max_sink_mps").source.contains("ignored"), "{:?}", by("max_sink_mps"));
        assert!(by("l1_damping").source.contains("not reported"));
        assert_eq!(docs.len(), 9);
    }

    #[test]
    fn airspeed_is_clamped_and_an_empty_range_is_an_error() {
        let file =
            Aircraft { airspeed_mps: 20.0, min_airspeed_mps: 20.0, max_airspeed_mps: 20.0, ..Aircraft::default() };
        let (a, docs) =
            apply("u", &Aircraft { max_airspeed_mps: 26.0, ..file }, &params(&[("AIRSPEED_MIN", 22.0)])).unwrap();
        assert_eq!(a.airspeed_mps, 22.0);
        assert!(docs[0].source.contains("clamped"));
        let e = apply("u", &file, &params(&[("AIRSPEED_MAX", 18.0)])).unwrap_err();
        assert!(e.to_string().contains("uav \"u\"") && e.to_string().contains("AIRSPEED_MAX 18.0"), "{e}");
    }
}
