//! QGroundControl `.plan` files (JSON, fileType "Plan", version 1).
//!
//! QGroundControl keeps home out of the item list (`plannedHomePosition`), writes the
//! non-INT frame numbers, and numbers items with `doJumpId` from 1.

use super::enu_frame;
use crate::geometry::frames::e7_to_deg;
use crate::mission::items::{cmd, frame};
use crate::plandoc::doc::{PlanDoc, UavPlan};
use serde_json::{Value, json};

/// MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_TYPE_FIXED_WING.
const FIRMWARE_ARDUPILOT: u8 = 3;
const VEHICLE_FIXED_WING: u8 = 1;
/// QGroundControl's altitude modes.
const ALT_MODE_RELATIVE: u8 = 1;
const ALT_MODE_ABSOLUTE: u8 = 2;

fn f(v: f32) -> Value {
    if v.is_nan() { Value::Null } else { json!(v as f64) }
}

pub fn render(plan: &PlanDoc, u: &UavPlan) -> String {
    let items = &u.mission_items;
    let home = items
        .first()
        .filter(|h| h.command == cmd::NAV_WAYPOINT)
        .map(|h| json!([e7_to_deg(h.x), e7_to_deg(h.y), h.z as f64]))
        .unwrap_or_else(|| {
            let o = enu_frame(plan).origin();
            json!([o.lat, o.lon, o.alt])
        });
    let mut relative = true;
    let simple: Vec<Value> = items
        .iter()
        .skip(1)
        .enumerate()
        .map(|(i, it)| {
            let fr = frame::canonical(it.frame);
            let global = fr != frame::MISSION;
            if fr == frame::GLOBAL {
                relative = false;
            }
            let (x, y) = if global { (e7_to_deg(it.x), e7_to_deg(it.y)) } else { (it.x as f64, it.y as f64) };
            let mode = if fr == frame::GLOBAL { ALT_MODE_ABSOLUTE } else { ALT_MODE_RELATIVE };
            json!({
                "type": "SimpleItem",
                "autoContinue": it.autocontinue != 0,
                "command": it.command,
                "doJumpId": i + 1,
                "frame": fr,
                "params": [f(it.param1), f(it.param2), f(it.param3), f(it.param4), x, y, f(it.z)],
                "Altitude": f(it.z),
                "AltitudeMode": mode,
                "AMSLAltAboveTerrain": Value::Null,
            })
        })
        .collect();
    let doc = json!({
        "fileType": "Plan",
        "version": 1,
        "groundStation": "rendezvous",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_ARDUPILOT,
            "vehicleType": VEHICLE_FIXED_WING,
            "globalPlanAltitudeMode": if relative { ALT_MODE_RELATIVE } else { ALT_MODE_ABSOLUTE },
            "cruiseSpeed": u.airspeed_mps.unwrap_or(20.0),
            "hoverSpeed": 5,
            "plannedHomePosition": home,
            "items": simple,
        },
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    });
    serde_json::to_string_pretty(&doc).expect("JSON values serialise") + "\n"
}
