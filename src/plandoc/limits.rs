//! Aircraft limits from the autopilot: the plan uses the stricter of what the mission file
//! says and what the autopilot will actually do, and records where each value came from.
//!
//! A plan the autopilot cannot follow is worse than a conservative one: ArduPlane clamps a
//! commanded airspeed to `AIRSPEED_MIN..AIRSPEED_MAX`, never banks beyond `ROLL_LIMIT_DEG`
//! and never climbs faster than `TECS_CLMB_MAX`, whatever the plan assumed. So each limit
//! is the stricter of the two, and a value the autopilot did not report (another autopilot,
//! a lost answer) leaves the file's value in force. The L1 law's period and damping are not
//! limits but how the aircraft tracks its legs: the autopilot's own values, where reported.
//! Sizing turns for the longer of two periods would be conservative, but the flight model
//! that times the mission, and places an arc's waypoints, must fly as the aircraft does.

use crate::plandoc::doc::LimitDoc;
use crate::scenario::{Aircraft, AirspeedRangeSource, DEFAULT_SPEED_BAND};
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
    /// Not a limit but how the autopilot flies (its L1 law's period and damping): its own
    /// value wherever it reports one. The flight model must track legs as the aircraft will
    /// (a climb-11 mission timed for a 17 s period, flown by ArduPlane SITL set to 15 s,
    /// arrived 3.3 s early over 86 s), and the waypoints of an arc are placed for it.
    Autopilot,
}

/// PX4's names of the airspeed range, read besides [`AUTOPILOT_PARAMS`] from a PX4 vehicle.
pub const PX4_AIRSPEED_PARAMS: &[&str] = &["FW_AIRSPD_MIN", "FW_AIRSPD_MAX"];
/// The airspeed range's parameter names, (minimum, maximum), ArduPlane's first.
const AIRSPEED_RANGE_NAMES: [(&str, &str); 2] = [("AIRSPEED_MIN", "AIRSPEED_MAX"), ("FW_AIRSPD_MIN", "FW_AIRSPD_MAX")];

/// The airspeed range an autopilot reported in `params`: `(min, max, min name, max name)`,
/// or why there is none to plan with (a parameter not reported, or not a range).
pub fn autopilot_range(params: &BTreeMap<String, f32>) -> Result<(f64, f64, &'static str, &'static str), String> {
    let Some(&(lo, hi)) =
        AIRSPEED_RANGE_NAMES.iter().find(|(lo, hi)| params.contains_key(*lo) || params.contains_key(*hi))
    else {
        return Err("the autopilot did not report AIRSPEED_MIN/AIRSPEED_MAX".into());
    };
    let (Some(&min), Some(&max)) = (params.get(lo), params.get(hi)) else {
        let missing = if params.contains_key(lo) { hi } else { lo };
        return Err(format!("the autopilot did not report {missing}"));
    };
    let (min, max) = (min as f64, max as f64);
    if !(min.is_finite() && max.is_finite() && min > 0.0 && max > min) {
        return Err(format!("the autopilot's {lo} {min} and {hi} {max} are not a range of airspeeds"));
    }
    Ok((min, max, lo, hi))
}

/// What [`apply`] makes of a UAV's limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Limited {
    /// The aircraft as planned.
    pub aircraft: Aircraft,
    /// Where its airspeed range came from.
    pub airspeed_range: AirspeedRangeSource,
    /// One line for the operator: the range, and where it came from (and why, for the
    /// default band).
    pub range_note: String,
    /// The record of every limit used.
    pub docs: Vec<LimitDoc>,
}

/// `aircraft` with every limit the autopilot reported in `params` applied, and the record
/// of every value used. Values that are not finite and positive are ignored (and say so):
/// a parameter of 0 means "disabled" on some autopilots, never "zero metres per second".
///
/// The airspeed range: a range the mission file writes (`range` is
/// [`AirspeedRangeSource::File`]) is kept, within the autopilot's (ArduPlane refuses and
/// clamps airspeeds outside `AIRSPEED_MIN..AIRSPEED_MAX`); a file that writes none gets the
/// autopilot's range where it reported one ([`autopilot_range`]), else keeps the default
/// band it has ([`crate::scenario::DEFAULT_SPEED_BAND`]).
pub fn apply(
    uav: &str,
    aircraft: &Aircraft,
    range: AirspeedRangeSource,
    params: &BTreeMap<String, f32>,
) -> Result<Limited, LimitsError> {
    let mut a = *aircraft;
    let mut docs = Vec::new();
    let read = |name: &str| params.get(name).map(|&v| v as f64);
    let mut airspeed_range = range;
    let mut why_default = None;
    if range != AirspeedRangeSource::File {
        match autopilot_range(params) {
            Ok((min, max, _, _)) => {
                (a.min_airspeed_mps, a.max_airspeed_mps) = (min, max);
                airspeed_range = AirspeedRangeSource::Autopilot;
            }
            Err(why) => {
                why_default = Some(why);
                airspeed_range = AirspeedRangeSource::Default;
            }
        }
    }
    let names = autopilot_range(params).map_or(("AIRSPEED_MIN", "AIRSPEED_MAX"), |(_, _, lo, hi)| (lo, hi));
    let limit = |field: &str, file: f64, name: &str, way: Stricter, docs: &mut Vec<LimitDoc>| {
        let (value, doc) = limit_doc(field, file, name, read(name), way);
        docs.push(doc);
        value
    };
    a.min_airspeed_mps = limit("min_airspeed_mps", a.min_airspeed_mps, names.0, Stricter::Higher, &mut docs);
    a.max_airspeed_mps = limit("max_airspeed_mps", a.max_airspeed_mps, names.1, Stricter::Lower, &mut docs);
    for (d, name) in docs.iter_mut().zip([names.0, names.1]) {
        d.mission = if d.name == "min_airspeed_mps" { aircraft.min_airspeed_mps } else { aircraft.max_airspeed_mps };
        match airspeed_range {
            AirspeedRangeSource::Autopilot => d.source = format!("autopilot {name} (no range in the mission file)"),
            AirspeedRangeSource::Default if d.source.starts_with("mission file") => {
                d.source = format!("default band ({})", why_default.as_deref().unwrap_or("no autopilot"));
            }
            AirspeedRangeSource::Default => {}
            AirspeedRangeSource::File => {}
        }
    }
    a.max_bank_deg = limit("max_bank_deg", a.max_bank_deg, "ROLL_LIMIT_DEG", Stricter::Lower, &mut docs);
    a.max_climb_mps = limit("max_climb_mps", a.max_climb_mps, "TECS_CLMB_MAX", Stricter::Lower, &mut docs);
    a.max_sink_mps = limit("max_sink_mps", a.max_sink_mps, "TECS_SINK_MAX", Stricter::Lower, &mut docs);
    // How the autopilot tracks its legs: its own values.
    a.l1_period_s = limit("l1_period_s", a.l1_period_s, "NAVL1_PERIOD", Stricter::Autopilot, &mut docs);
    a.l1_damping = limit("l1_damping", a.l1_damping, "NAVL1_DAMPING", Stricter::Autopilot, &mut docs);
    if a.min_airspeed_mps > a.max_airspeed_mps {
        return Err(LimitsError::NoAirspeed {
            uav: uav.to_string(),
            file_min: aircraft.min_airspeed_mps,
            file_max: aircraft.max_airspeed_mps,
            ap_min: read(names.0).unwrap_or(f64::NAN),
            ap_max: read(names.1).unwrap_or(f64::NAN),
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
    let (min, max) = (a.min_airspeed_mps, a.max_airspeed_mps);
    let range_note = match airspeed_range {
        AirspeedRangeSource::File => format!("{uav}: airspeed range {min:.1}..{max:.1} m/s from the mission file"),
        AirspeedRangeSource::Autopilot => {
            format!("{uav}: airspeed range {min:.1}..{max:.1} m/s from the autopilot ({}, {})", names.0, names.1)
        }
        AirspeedRangeSource::Default => format!(
            "{uav}: airspeed range {min:.1}..{max:.1} m/s, the default band (cruise +-{:.0}%): no range in the mission file and {}",
            DEFAULT_SPEED_BAND * 100.0,
            why_default.as_deref().unwrap_or("no autopilot")
        ),
    };
    Ok(Limited { aircraft: a, airspeed_range, range_note, docs })
}

/// The value a limit `field` takes, with the file's `file` and the autopilot's `ap` (its
/// parameter `name`), and its record.
fn limit_doc(field: &str, file: f64, name: &str, ap: Option<f64>, way: Stricter) -> (f64, LimitDoc) {
    let (value, source) = match ap {
        Some(v) if v.is_finite() && v > 0.0 => match way {
            Stricter::Autopilot if v != file => {
                (v, format!("autopilot {name} (how it flies; the mission file says {file})"))
            }
            Stricter::Lower if v < file => (v, format!("autopilot {name}")),
            Stricter::Higher if v > file => (v, format!("autopilot {name}")),
            _ => (file, "mission file".to_string()),
        },
        Some(v) => (file, format!("mission file (autopilot {name} = {v} ignored)")),
        None => (file, format!("mission file ({name} not reported)")),
    };
    (value, LimitDoc { name: field.to_string(), value, source, mission: file, autopilot: ap })
}

/// The record of the mission file's own limits, for plans made without an autopilot
/// (`range`: where the airspeed range came from).
pub fn from_file(aircraft: &Aircraft, range: AirspeedRangeSource) -> Vec<LimitDoc> {
    let mut docs = apply("", aircraft, AirspeedRangeSource::File, &BTreeMap::new())
        .expect("the mission file's own limits are consistent")
        .docs;
    for d in &mut docs {
        if d.source.starts_with("mission file") {
            d.source = "mission file".into();
        }
        let speed_range = d.name == "min_airspeed_mps" || d.name == "max_airspeed_mps";
        if speed_range && range == AirspeedRangeSource::Default {
            d.source = format!("default band (cruise +-{:.0}%)", DEFAULT_SPEED_BAND * 100.0);
        } else if speed_range && range == AirspeedRangeSource::Autopilot {
            d.source = "autopilot".into();
        }
    }
    docs
}

#[cfg(test)]
mod tests {
    use super::*;
    use AirspeedRangeSource::{Autopilot, Default, File};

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
        let Limited { aircraft: a, docs, airspeed_range, .. } = apply("uav1", &file, File, &ap).unwrap();
        assert_eq!(airspeed_range, File);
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
        // A shorter L1 period on the autopilot is how it flies: it wins too.
        let short = params(&[("NAVL1_PERIOD", 15.0), ("NAVL1_DAMPING", 0.75)]);
        let file17 = Aircraft { l1_period_s: 17.0, l1_damping: 0.75, ..file };
        let Limited { aircraft: a, docs, .. } = apply("uav1", &file17, File, &short).unwrap();
        assert_eq!((a.l1_period_s, a.l1_damping), (15.0, 0.75));
        let by = |n: &str| docs.iter().find(|d| d.name == n).unwrap().clone();
        assert_eq!(by("l1_period_s").source, "autopilot NAVL1_PERIOD (how it flies; the mission file says 17)");
        assert_eq!(by("l1_damping").source, "mission file", "the same value: nothing to say");
    }

    #[test]
    fn airspeed_is_clamped_and_an_empty_range_is_an_error() {
        let file =
            Aircraft { airspeed_mps: 20.0, min_airspeed_mps: 20.0, max_airspeed_mps: 20.0, ..Aircraft::default() };
        let l =
            apply("u", &Aircraft { max_airspeed_mps: 26.0, ..file }, File, &params(&[("AIRSPEED_MIN", 22.0)])).unwrap();
        assert_eq!(l.aircraft.airspeed_mps, 22.0);
        assert!(l.docs[0].source.contains("clamped"));
        let e = apply("u", &file, File, &params(&[("AIRSPEED_MAX", 18.0)])).unwrap_err();
        assert!(e.to_string().contains("uav \"u\"") && e.to_string().contains("AIRSPEED_MAX 18.0"), "{e}");
    }

    /// A file that writes no range (the default band, 16..24 m/s about 20) and an
    /// ArduPlane that reports 10..30.
    fn banded() -> Aircraft {
        Aircraft { airspeed_mps: 20.0, min_airspeed_mps: 16.0, max_airspeed_mps: 24.0, ..Aircraft::default() }
    }

    #[test]
    fn no_range_in_the_file_takes_the_autopilots() {
        let ap = params(&[("AIRSPEED_MIN", 10.0), ("AIRSPEED_MAX", 30.0), ("AIRSPEED_CRUISE", 22.0)]);
        let l = apply("uav1", &banded(), Default, &ap).unwrap();
        assert_eq!((l.aircraft.min_airspeed_mps, l.aircraft.max_airspeed_mps), (10.0, 30.0));
        assert_eq!((l.airspeed_range, l.aircraft.airspeed_mps), (Autopilot, 20.0));
        assert!(
            l.range_note.contains("10.0..30.0 m/s from the autopilot (AIRSPEED_MIN, AIRSPEED_MAX)"),
            "{}",
            l.range_note
        );
        let by = |n: &str| l.docs.iter().find(|d| d.name == n).unwrap().clone();
        assert_eq!(by("min_airspeed_mps").source, "autopilot AIRSPEED_MIN (no range in the mission file)");
        assert_eq!((by("max_airspeed_mps").mission, by("max_airspeed_mps").autopilot), (24.0, Some(30.0)));
        // PX4's names.
        let px4 = params(&[("FW_AIRSPD_MIN", 12.0), ("FW_AIRSPD_MAX", 26.0)]);
        let l = apply("uav1", &banded(), Default, &px4).unwrap();
        assert_eq!(
            (l.aircraft.min_airspeed_mps, l.aircraft.max_airspeed_mps, l.airspeed_range),
            (12.0, 26.0, Autopilot)
        );
        assert!(l.range_note.contains("(FW_AIRSPD_MIN, FW_AIRSPD_MAX)"), "{}", l.range_note);
    }

    #[test]
    fn a_written_range_wins_within_the_autopilots() {
        let ap = params(&[("AIRSPEED_MIN", 10.0), ("AIRSPEED_MAX", 30.0)]);
        let l = apply("uav1", &banded(), File, &ap).unwrap();
        assert_eq!((l.aircraft.min_airspeed_mps, l.aircraft.max_airspeed_mps, l.airspeed_range), (16.0, 24.0, File));
        assert!(l.range_note.ends_with("16.0..24.0 m/s from the mission file"), "{}", l.range_note);
        // Wider than the autopilot's: ArduPlane would refuse the rest.
        let wide = Aircraft { min_airspeed_mps: 8.0, max_airspeed_mps: 35.0, ..banded() };
        let l = apply("uav1", &wide, File, &ap).unwrap();
        assert_eq!((l.aircraft.min_airspeed_mps, l.aircraft.max_airspeed_mps, l.airspeed_range), (10.0, 30.0, File));
    }

    #[test]
    fn no_usable_autopilot_range_keeps_the_default_band_and_says_why() {
        for (ap, why) in [
            (params(&[]), "did not report AIRSPEED_MIN/AIRSPEED_MAX"),
            (params(&[("AIRSPEED_MIN", 10.0)]), "did not report AIRSPEED_MAX"),
            (params(&[("AIRSPEED_MIN", f32::NAN), ("AIRSPEED_MAX", 30.0)]), "not a range of airspeeds"),
            (params(&[("AIRSPEED_MIN", 0.0), ("AIRSPEED_MAX", 30.0)]), "not a range of airspeeds"),
        ] {
            let l = apply("uav2", &banded(), Default, &ap).unwrap();
            assert_eq!(l.airspeed_range, Default);
            assert_eq!((l.aircraft.min_airspeed_mps, l.aircraft.max_airspeed_mps), (16.0, 24.0));
            assert!(
                l.range_note.contains("the default band (cruise +-20%)") && l.range_note.contains(why),
                "{}",
                l.range_note
            );
            assert!(l.docs[1].source.starts_with("default band"), "{:?}", l.docs[1]);
        }
        // An inverted autopilot range leaves no airspeed to plan with: an error, named.
        let e = apply("uav2", &banded(), Default, &params(&[("AIRSPEED_MIN", 30.0), ("AIRSPEED_MAX", 10.0)]));
        assert!(e.unwrap_err().to_string().contains("AIRSPEED_MIN 30.0, AIRSPEED_MAX 10.0"));
        let docs = from_file(&banded(), Default);
        assert_eq!(docs[1].source, "default band (cruise +-20%)");
        assert_eq!(from_file(&banded(), File)[1].source, "mission file");
    }
}
