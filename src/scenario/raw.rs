//! The raw shape of a mission file, as serde reads it: every table with
//! `deny_unknown_fields`, so an unknown key is an error at its line; optional keys are
//! `Option`s, filled with defaults and checked by [`super::validate`].

use super::{
    AfterArrival, AltitudeFrame, ArrivalCourse, ArrivalGeometry, Guidance, OnConflict, OnInfeasible, RendezvousMode,
};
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

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTarget {
    pub(super) position: [f64; 3],
    pub(super) arrival: Option<ArrivalGeometry>,
    pub(super) arrival_course: Option<ArrivalCourse>,
    pub(super) separation_m: Option<f64>,
    pub(super) vertical_separation_m: Option<f64>,
    pub(super) min_separation_m: Option<f64>,
    pub(super) on_conflict: Option<OnConflict>,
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

/// Declares the aircraft keys once for the two tables that take them: `[aircraft]` (the
/// defaults of every UAV) and each `[[uav]]` (its own keys, then any aircraft key it
/// overrides), with `limits()`, a UAV's aircraft keys as an `[aircraft]` table.
///
/// A macro rather than `#[serde(flatten)]`: serde cannot combine `flatten` with
/// `deny_unknown_fields`, and an unknown key must stay an error at its own line. Each
/// generated struct is a plain `deny_unknown_fields` struct with the keys in the order given
/// here (serde's messages list them in that order).
macro_rules! aircraft_keys {
    (
        $(#[$ac_meta:meta])*
        struct $ac:ident { $($key:ident: $key_ty:ty),* $(,)? }
        $(#[$uav_meta:meta])*
        struct $uav:ident { $($own:ident: $own_ty:ty),* $(,)? }
    ) => {
        $(#[$ac_meta])*
        #[derive(Debug, Deserialize, Default, Clone)]
        #[serde(deny_unknown_fields)]
        pub(super) struct $ac {
            $(pub(super) $key: Option<$key_ty>,)*
        }

        $(#[$uav_meta])*
        #[derive(Debug, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub(super) struct $uav {
            $(pub(super) $own: $own_ty,)*
            $(pub(super) $key: Option<$key_ty>,)*
        }

        impl $uav {
            /// The `[aircraft]` keys this UAV overrides.
            pub(super) fn limits(&self) -> $ac {
                $ac { $($key: self.$key),* }
            }
        }
    };
}

aircraft_keys! {
    /// `[aircraft]`: every key optional; what is given is the default of every UAV.
    struct RawAircraft {
        airspeed_mps: f64,
        min_airspeed_mps: f64,
        max_airspeed_mps: f64,
        max_load_factor: f64,
        sensor_range_m: f64,
        clearance_m: f64,
        acceptance_radius_m: f64,
        guidance: Guidance,
        max_climb_mps: f64,
        max_sink_mps: f64,
        max_bank_deg: f64,
        l1_period_s: f64,
        l1_damping: f64,
    }
    /// One `[[uav]]`: these keys, then the aircraft keys above (each an override).
    struct RawUav {
        id: String,
        sysid: i64,
        position: [f64; 3],
        heading_deg: f64,
    }
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDiscretise {
    pub(super) chord_tolerance_m: Option<f64>,
    pub(super) min_spacing_factor: Option<f64>,
}
