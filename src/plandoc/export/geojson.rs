//! GeoJSON: each UAV's flown path as a LineString with altitude (AMSL), its mission
//! waypoints, the obstacles (footprints with their heights as properties) and the target.

use super::enu_frame;
use crate::geometry::frames::e7_to_deg;
use crate::geometry::{Obstacle, Path, Vec3};
use crate::mission::items::{cmd, frame};
use crate::plandoc::doc::{PlanDoc, UavPlan};
use serde_json::{Value, json};

/// Chord tolerance of the drawn path, metres.
const DRAW_TOLERANCE_M: f64 = 0.5;
const CIRCLE_POINTS: usize = 48;

pub fn render(plan: &PlanDoc, uavs: &[&UavPlan]) -> String {
    let enu = enu_frame(plan);
    let lla = |p: Vec3| {
        let g = enu.to_geodetic(p);
        json!([g.lon, g.lat, g.alt])
    };
    let mut features = Vec::new();
    for u in uavs {
        let path = Path::new(u.segments.clone());
        let pts: Vec<Value> = path.sample_chord(DRAW_TOLERANCE_M).into_iter().map(lla).collect();
        if pts.len() >= 2 {
            features.push(json!({
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": pts},
                "properties": {"kind": "path", "uav": u.id, "sysid": u.sysid, "chosen_rank": u.chosen_rank,
                               "length_m": u.final_length_m, "airspeed_mps": u.airspeed_mps},
            }));
        }
        let home_alt = u.mission_items.first().map(|h| h.z as f64).unwrap_or(plan.origin.alt_m);
        let wps: Vec<Value> = u
            .mission_items
            .iter()
            .filter(|it| it.seq > 0 && it.command == cmd::NAV_WAYPOINT)
            .map(|it| {
                let alt = if frame::canonical(it.frame) == frame::GLOBAL_RELATIVE_ALT {
                    it.z as f64 + home_alt
                } else {
                    it.z as f64
                };
                json!([e7_to_deg(it.y), e7_to_deg(it.x), alt])
            })
            .collect();
        if !wps.is_empty() {
            features.push(json!({
                "type": "Feature",
                "geometry": {"type": "MultiPoint", "coordinates": wps},
                "properties": {"kind": "mission_waypoints", "uav": u.id, "sysid": u.sysid},
            }));
        }
    }
    for (i, o) in plan.obstacles.iter().enumerate() {
        let (c, r, props) = match *o {
            Obstacle::Sphere { center, radius } => (
                center,
                radius,
                json!({"kind": "obstacle", "index": i, "shape": "sphere", "radius_m": radius,
                       "center_alt_m": enu.to_geodetic(center).alt}),
            ),
            Obstacle::Cylinder { cx, cy, radius, base_z, top_z } => (
                Vec3::new(cx, cy, base_z),
                radius,
                json!({"kind": "obstacle", "index": i, "shape": "cylinder", "radius_m": radius,
                       "base_alt_m": plan.origin.alt_m + base_z, "top_alt_m": plan.origin.alt_m + top_z}),
            ),
        };
        let ring: Vec<Value> = (0..=CIRCLE_POINTS)
            .map(|k| {
                let a = 2.0 * std::f64::consts::PI * (k % CIRCLE_POINTS) as f64 / CIRCLE_POINTS as f64;
                let g = enu.to_geodetic(c + Vec3::new(r * a.cos(), r * a.sin(), 0.0));
                json!([g.lon, g.lat])
            })
            .collect();
        features.push(
            json!({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]}, "properties": props}),
        );
    }
    features.push(json!({
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": lla(plan.target)},
        "properties": {"kind": "target", "arrival_time_s": plan.arrival_time_s},
    }));
    let doc = json!({"type": "FeatureCollection", "name": plan.mission, "features": features});
    serde_json::to_string_pretty(&doc).expect("JSON values serialise") + "\n"
}
