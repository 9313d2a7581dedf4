//! The raw shape of a mission file, as serde reads it: every table with
//! `deny_unknown_fields`, so an unknown key is an error at its line; optional keys are
//! `Option`s, filled with defaults and checked by [`super::validate`].

use super::{AfterArrival, AltitudeFrame, Guidance, OnInfeasible, RendezvousMode};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    pub(super) name: String,
    pub(super) k: Option<i64>,
    pub(super) origin: RawOrigin,
    pub(super) bounds: RawBounds,
    #[serde(default)]
    pub(super) aircraft: RawAircraft,
    pub(super) target: RawTarget,
    #[serde(default, rename = "obstacle")]
    pub(super) obstacles: Vec<RawObstacle>,
    #[serde(default, rename = "uav")]
    pub(super) uavs: Vec<RawUav>,
    #[serde(default)]
    pub(super) rendezvous: RendezvousMode,
    #[serde(default)]
    pub(super) after_arrival: AfterArrival,
    #[serde(default)]
    pub(super) altitude_frame: AltitudeFrame,
    #[serde(default)]
    pub(super) discretise: RawDiscretise,
    #[serde(default)]
    pub(super) control: RawControl,
    #[serde(default)]
    pub(super) planner: RawPlanner,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPlanner {
    pub(super) max_overlap: Option<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawControl {
    pub(super) enabled: Option<bool>,
    pub(super) on_infeasible: Option<OnInfeasible>,
    pub(super) deadband_mps: Option<f64>,
    pub(super) min_interval_s: Option<f64>,
    pub(super) stop_before_s: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawOrigin {
    pub(super) lat: f64,
    pub(super) lon: f64,
    pub(super) alt_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawBounds {
    pub(super) min: [f64; 3],
    pub(super) max: [f64; 3],
}

#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAircraft {
    pub(super) airspeed_mps: Option<f64>,
    pub(super) min_airspeed_mps: Option<f64>,
    pub(super) max_airspeed_mps: Option<f64>,
    pub(super) max_load_factor: Option<f64>,
    pub(super) sensor_range_m: Option<f64>,
    pub(super) clearance_m: Option<f64>,
    pub(super) acceptance_radius_m: Option<f64>,
    pub(super) guidance: Option<Guidance>,
    pub(super) max_climb_mps: Option<f64>,
    pub(super) max_sink_mps: Option<f64>,
    pub(super) max_bank_deg: Option<f64>,
    pub(super) l1_period_s: Option<f64>,
    pub(super) l1_damping: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTarget {
    pub(super) position: [f64; 3],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawObstacle {
    pub(super) kind: Option<String>,
    pub(super) center: Vec<f64>,
    pub(super) radius: f64,
    pub(super) height_m: Option<f64>,
    pub(super) base_m: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawUav {
    pub(super) id: String,
    pub(super) sysid: i64,
    pub(super) position: [f64; 3],
    pub(super) heading_deg: f64,
    pub(super) airspeed_mps: Option<f64>,
    pub(super) min_airspeed_mps: Option<f64>,
    pub(super) max_airspeed_mps: Option<f64>,
    pub(super) max_load_factor: Option<f64>,
    pub(super) sensor_range_m: Option<f64>,
    pub(super) clearance_m: Option<f64>,
    pub(super) acceptance_radius_m: Option<f64>,
    pub(super) guidance: Option<Guidance>,
    pub(super) max_climb_mps: Option<f64>,
    pub(super) max_sink_mps: Option<f64>,
    pub(super) max_bank_deg: Option<f64>,
    pub(super) l1_period_s: Option<f64>,
    pub(super) l1_damping: Option<f64>,
}

impl RawUav {
    /// The `[aircraft]` keys this UAV overrides.
    pub(super) fn limits(&self) -> RawAircraft {
        RawAircraft {
            airspeed_mps: self.airspeed_mps,
            min_airspeed_mps: self.min_airspeed_mps,
            max_airspeed_mps: self.max_airspeed_mps,
            max_load_factor: self.max_load_factor,
            sensor_range_m: self.sensor_range_m,
            clearance_m: self.clearance_m,
            acceptance_radius_m: self.acceptance_radius_m,
            guidance: self.guidance,
            max_climb_mps: self.max_climb_mps,
            max_sink_mps: self.max_sink_mps,
            max_bank_deg: self.max_bank_deg,
            l1_period_s: self.l1_period_s,
            l1_damping: self.l1_damping,
        }
    }
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDiscretise {
    pub(super) chord_tolerance_m: Option<f64>,
    pub(super) min_spacing_factor: Option<f64>,
}
