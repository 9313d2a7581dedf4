//! The ArduPlane parameters the model reads, the airframe SITL flies, and ArduPlane's
//! navigation rate.

/// ArduPlane's navigation rate (L1, mission, altitude target): 10 Hz.
pub const NAV_PERIOD_S: f64 = 0.1;

/// The ArduPlane 4.5 parameters the model reads (named as ArduPlane names them, in snake
/// case), with ArduPilot SITL's `plane.parm` values (firmware defaults where it has none).
#[derive(Debug, Clone, PartialEq)]
pub struct AutopilotParams {
    pub airspeed_cruise: f64,
    pub airspeed_min: f64,
    pub airspeed_max: f64,
    pub roll_limit_deg: f64,
    pub ptch_lim_max_deg: f64,
    pub ptch_lim_min_deg: f64,
    pub tecs_clmb_max: f64,
    pub tecs_sink_max: f64,
    pub tecs_sink_min: f64,
    pub tecs_time_const: f64,
    pub tecs_hdem_tconst: f64,
    pub tecs_thr_damp: f64,
    pub tecs_integ_gain: f64,
    pub tecs_ptch_damp: f64,
    pub tecs_rll2thr: f64,
    pub tecs_spdweight: f64,
    pub tecs_pitch_max: f64,
    pub tecs_pitch_min: f64,
    pub tecs_vert_acc: f64,
    pub navl1_period: f64,
    pub navl1_damping: f64,
    pub navl1_xtrack_i: f64,
    pub wp_radius: f64,
    pub glide_slope_min: f64,
    pub glide_slope_thr: f64,
    pub trim_throttle: f64,
    pub thr_max: f64,
    pub thr_min: f64,
    pub thr_slewrate: f64,
    pub rll2srv_tconst: f64,
    pub rll2srv_rmax: f64,
    pub ptch2srv_tconst: f64,
    pub ptch2srv_rmax_up: f64,
    pub ptch2srv_rmax_dn: f64,
    pub ptch2srv_rll: f64,
    pub stall_prevention: bool,
    /// Altitude of the local frame's z = 0 (the mission origin / home), m AMSL: sets EAS2TAS.
    pub origin_alt_amsl_m: f64,
    pub airframe: Airframe,
}

impl Default for AutopilotParams {
    fn default() -> Self {
        AutopilotParams {
            airspeed_cruise: 22.0,
            airspeed_min: 10.0,
            airspeed_max: 30.0,
            roll_limit_deg: 65.0,
            ptch_lim_max_deg: 25.0,
            ptch_lim_min_deg: -20.0,
            tecs_clmb_max: 5.0,
            tecs_sink_max: 5.0,
            tecs_sink_min: 2.0,
            tecs_time_const: 5.0,
            tecs_hdem_tconst: 3.0,
            tecs_thr_damp: 0.5,
            tecs_integ_gain: 0.3,
            tecs_ptch_damp: 0.3,
            tecs_rll2thr: 10.0,
            tecs_spdweight: 1.0,
            tecs_pitch_max: 15.0,
            tecs_pitch_min: 0.0,
            tecs_vert_acc: 7.0,
            navl1_period: 15.0,
            navl1_damping: 0.75,
            navl1_xtrack_i: 0.02,
            wp_radius: 50.0,
            glide_slope_min: 15.0,
            glide_slope_thr: 5.0,
            trim_throttle: 50.0,
            thr_max: 100.0,
            thr_min: 0.0,
            thr_slewrate: 100.0,
            rll2srv_tconst: 0.25,
            rll2srv_rmax: 90.0,
            ptch2srv_tconst: 0.25,
            ptch2srv_rmax_up: 90.0,
            ptch2srv_rmax_dn: 90.0,
            ptch2srv_rll: 1.0,
            stall_prevention: true,
            origin_alt_amsl_m: 584.0,
            airframe: Airframe::default(),
        }
    }
}

/// ArduPilot SITL's default fixed-wing airframe, and what was measured on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Airframe {
    pub mass_kg: f64,
    pub wing_area_m2: f64,
    pub span_m: f64,
    pub cd0: f64,
    pub oswald: f64,
    pub cl0: f64,
    pub cl_alpha: f64,
    /// Full-throttle thrust / weight.
    pub thrust_per_g: f64,
    /// Lateral acceleration / (g tan bank) in a steady turn (the airframe sideslips).
    pub turn_efficiency: f64,
    /// Roll rate reaching its demand, s.
    pub roll_lag_s: f64,
    /// Body pitch rate reaching its demand, s.
    pub pitch_rate_lag_s: f64,
    pub throttle_lag_s: f64,
    /// The sideslip (the turn-efficiency loss) building up after a roll-in, s.
    pub sideslip_lag_s: f64,
    /// The autopilot's calibration temperature, deg C (its own EAS2TAS).
    pub ground_temp_c: f64,
}

impl Default for Airframe {
    fn default() -> Self {
        Airframe {
            mass_kg: 2.0,
            wing_area_m2: 0.45,
            span_m: 1.88,
            cd0: 0.1,
            oswald: 0.9,
            cl0: 0.56,
            cl_alpha: 6.9,
            thrust_per_g: 1.0 / 0.7,
            turn_efficiency: 0.725,
            roll_lag_s: 0.08,
            pitch_rate_lag_s: 0.1,
            throttle_lag_s: 0.05,
            sideslip_lag_s: 0.5,
            ground_temp_c: 28.7,
        }
    }
}

impl Airframe {
    pub(super) fn aspect(&self) -> f64 {
        self.span_m * self.span_m / self.wing_area_m2
    }
}
