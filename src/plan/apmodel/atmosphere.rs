//! The atmosphere as ArduPilot SITL models it: ISA pressure, the airspeed sensor's true /
//! equivalent airspeed, and the autopilot's own estimate of it.

use super::num::clamp;

/// Sea-level density of the ISA, kg/m^3 (also what SITL's airframe uses at every height).
pub(super) const RHO0: f64 = 1.225;
/// The gas constant ArduPilot uses, J/(kg K).
pub(super) const GAS_R: f64 = 287.26;
/// ISA temperature lapse, K/m.
pub(super) const LAPSE: f64 = 0.0065;

pub(super) fn isa_pressure(alt_amsl: f64) -> f64 {
    let h = clamp(alt_amsl, -500.0, 10000.0);
    101325.0 * (1.0 - LAPSE * h / 288.15).powf(5.25588)
}

/// True / equivalent airspeed at `alt_amsl_m` (ISA pressure, 25 C at sea level lapsing):
/// how ArduPilot SITL's airspeed sensor converts, so what the aircraft really flies
/// (22 m/s EAS at 684 m AMSL: 23.15 m/s true).
pub fn eas2tas(alt_amsl_m: f64) -> f64 {
    (RHO0 * GAS_R * (298.15 - LAPSE * alt_amsl_m) / isa_pressure(alt_amsl_m)).sqrt()
}

/// True / equivalent airspeed at the top of a mission's box (`ceiling_z` metres above an
/// origin at `origin_alt_amsl_m`): the factor by which autopilot plans are made at true
/// airspeed (the fastest the aircraft flies in the box, so the widest turns).
pub fn planning_tas_factor(origin_alt_amsl_m: f64, ceiling_z: f64) -> f64 {
    eas2tas(origin_alt_amsl_m + ceiling_z)
}

/// ArduPlane's own estimate of it (from the ground temperature it calibrated with): what
/// scales its loiter radius and WP_RADIUS.
pub fn autopilot_eas2tas(alt_amsl_m: f64, ground_alt_m: f64, ground_temp_c: f64) -> f64 {
    let t = ground_temp_c + 273.15 - LAPSE * (alt_amsl_m - ground_alt_m);
    (RHO0 * GAS_R * t / isa_pressure(alt_amsl_m)).sqrt()
}
