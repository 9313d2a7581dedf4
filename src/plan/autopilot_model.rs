//! How ArduPlane really flies a waypoint polyline in AUTO: the time and place at which each
//! waypoint completes, the flown track and its length.
//!
//! The planner times a path by its length, but ArduPlane tracks each leg with its L1
//! look-ahead (wide at corners, ~24 m outside a 150 m arc of 20 m chords), turns flat
//! within its bank limit on an airframe that sideslips, climbs and sinks at TECS's limits,
//! flies true airspeed = EAS x EAS2TAS and completes waypoints by its own rules. This module
//! is the Rust copy of the pymavlink stubs' "ap" guidance (`sitl/rendezvous_sitl/apmodel.py`,
//! whose module doc describes the laws); that model is checked against the ArduPlane 4.5.6
//! SITL binary by `sitl/tools/compare_flight.py` (the time at the last waypoint within 0.38 %
//! on each of 62 flights, 0.14 s on a 7.6 km path) and this copy against it by the golden
//! test below (the same navigation ticks, positions within 0.1 mm).
//!
//! Positions are ENU metres of the frame the aircraft flies in: for ArduPilot SITL that is
//! its own flat lat/lon <-> metres (111318.8 m per degree of latitude), not WGS84; north-south
//! legs planned in WGS84 metres are 0.33 % longer there (see `sitl/README.md`).
//!
//! The step `dt` may be up to the 0.1 s navigation period: at 0.05 s every waypoint
//! completes within one navigation tick of the 0.02 s (control-rate) result, in ~40 % of
//! the time (`cargo bench --bench autopilot_model`).
//!
//! Pure: no I/O, no async, no randomness (steady wind only).

use crate::geometry::{Vec3, Vec3Ext};
use std::f64::consts::PI;

/// Standard gravity, m/s^2.
pub const G: f64 = 9.80665;
/// Sea-level density of the ISA, kg/m^3 (also what SITL's airframe uses at every height).
const RHO0: f64 = 1.225;
/// The gas constant ArduPilot uses, J/(kg K).
const GAS_R: f64 = 287.26;
/// ISA temperature lapse, K/m.
const LAPSE: f64 = 0.0065;
/// ArduPlane's navigation rate (L1, mission, altitude target): 10 Hz.
pub const NAV_PERIOD_S: f64 = 0.1;
/// Simulated time allowed per metre of path (at 1 m/s), beyond a fixed margin, before a
/// waypoint counts as never reached.
const TIME_LIMIT_PER_M: f64 = 10.0;
const TIME_LIMIT_MARGIN_S: f64 = 600.0;
/// ArduPlane's L1 law uses these truncated values (the 45 deg capture cone and the +-90 deg
/// limit of its angle): kept as they are, so that this model decides as it does.
#[allow(clippy::approx_constant, reason = "ArduPlane's own truncated 1/sqrt(2)")]
const L1_CAPTURE_SIN: f64 = 0.7071;
#[allow(clippy::approx_constant, reason = "ArduPlane's own truncated pi/2")]
const L1_NU_MAX: f64 = 1.5708;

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
    fn aspect(&self) -> f64 {
        self.span_m * self.span_m / self.wing_area_m2
    }
}

/// Steady level flight at the start: where, which way the air velocity points (radians
/// from north, clockwise) and the equivalent airspeed. The first leg starts here (as after
/// AUTO starts), the others at the previous waypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartState {
    pub position: Vec3,
    pub heading_rad: f64,
    pub eas: f64,
}

/// How ArduPlane decided that a waypoint was done (its STATUSTEXT says which).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Completion {
    /// Within the acceptance distance.
    Reached,
    /// Past the line through the waypoint perpendicular to the leg, outside it.
    Passed,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaypointCompletion {
    pub index: usize,
    /// Simulated seconds from the start.
    pub t: f64,
    pub position: Vec3,
    pub how: Completion,
    /// Horizontal distance to the waypoint at completion, m.
    pub distance_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub position: Vec3,
    /// What the airspeed sensor reads, m/s.
    pub eas: f64,
    pub bank_rad: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FlownTrack {
    /// Every step, starting at t = 0.
    pub samples: Vec<Sample>,
    pub waypoints: Vec<WaypointCompletion>,
    /// Length of the 3-D ground track until the last waypoint completed, m.
    pub length_m: f64,
    pub duration_s: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("{radii} acceptance radii for {waypoints} waypoints (give one for all or one per waypoint)")]
    RadiiCount { waypoints: usize, radii: usize },
    #[error("time step {0} s: must be positive and at most the 0.1 s navigation period")]
    BadTimeStep(f64),
    #[error("{what} is not finite")]
    NonFinite { what: &'static str },
    #[error("{what} = {value}: must be positive")]
    NotPositive { what: &'static str, value: f64 },
    #[error("waypoint {index} not reached within {after_s:.0} s of simulated flight")]
    NotReached { index: usize, after_s: f64 },
}

fn clamp(v: f64, lo: f64, hi: f64) -> f64 {
    if v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

fn isa_pressure(alt_amsl: f64) -> f64 {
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

/// TECS: throttle for total energy, pitch for its balance (see apmodel.py's `Tecs`).
#[derive(Debug, Clone)]
struct Tecs {
    h_in_prev: f64,
    h_rate_ltd: f64,
    h_lpf: f64,
    h_dem: f64,
    h_dem_prev: f64,
    h_rate_dem: f64,
    climb_scaler: f64,
    sink_scaler: f64,
    tas_dem_adj: f64,
    tas_rate_dem: f64,
    tas_rate_lpf: f64,
    vdot_lpf: f64,
    ste_dot_err_last: f64,
    integ_thr: f64,
    integ_seb: f64,
    integ_ke: f64,
    last_pitch_dem: f64,
    pitch_dem_unc: f64,
    last_thr: f64,
    thr_clip: i8,
    seb_clip: i8,
    tas_max: Option<f64>,
}

/// What TECS is fed each step.
struct TecsInput {
    dt: f64,
    hgt_dem_raw: f64,
    eas_dem: f64,
    h: f64,
    climb: f64,
    tas: f64,
    vdot: f64,
    e2t: f64,
    /// The demanded bank (its load factor raises the minimum airspeed).
    bank_dem: f64,
    cos_bank_sq: f64,
}

impl Tecs {
    fn new(h: f64, tas: f64, pitch: f64, throttle: f64) -> Tecs {
        Tecs {
            h_in_prev: h,
            h_rate_ltd: h,
            h_lpf: h,
            h_dem: h,
            h_dem_prev: h,
            h_rate_dem: 0.0,
            climb_scaler: 1.0,
            sink_scaler: 1.0,
            tas_dem_adj: tas,
            tas_rate_dem: 0.0,
            tas_rate_lpf: 0.0,
            vdot_lpf: 0.0,
            ste_dot_err_last: 0.0,
            integ_thr: 0.0,
            integ_seb: 0.0,
            integ_ke: 0.0,
            last_pitch_dem: pitch,
            pitch_dem_unc: pitch,
            last_thr: throttle,
            thr_clip: 0,
            seb_clip: 0,
            tas_max: None,
        }
    }

    /// One step; returns (throttle 0..1, pitch demand rad).
    fn update(&mut self, p: &AutopilotParams, i: &TecsInput) -> (f64, f64) {
        let dt = i.dt;
        let tc = p.tecs_time_const.max(0.1);
        let (thr_max, thr_min) = (p.thr_max / 100.0, p.thr_min / 100.0);
        let pitch_max =
            (if p.tecs_pitch_max > 0.0 { p.tecs_pitch_max.min(p.ptch_lim_max_deg) } else { p.ptch_lim_max_deg })
                .to_radians();
        let pitch_min =
            (if p.tecs_pitch_min >= 0.0 { p.ptch_lim_min_deg } else { p.tecs_pitch_min.max(p.ptch_lim_min_deg) })
                .to_radians();
        let max_climb_cond = self.pitch_dem_unc > pitch_max || self.thr_clip > 0;
        let max_desc_cond = self.pitch_dem_unc < pitch_min || self.thr_clip < 0;
        let h_in = if (max_climb_cond && i.hgt_dem_raw > self.h_in_prev)
            || (max_desc_cond && i.hgt_dem_raw < self.h_in_prev)
        {
            self.h_in_prev
        } else {
            i.hgt_dem_raw
        };
        let climb_lim = p.tecs_clmb_max * self.climb_scaler;
        let sink_lim = p.tecs_sink_max * self.sink_scaler;
        let ste_dot_max = climb_lim * G;
        let ste_dot_min = -p.tecs_sink_min * G;
        let ste_dot_neg_max = -p.tecs_sink_max * G;
        // speed limits and demand
        let mut tas_min = p.airspeed_min * i.e2t;
        let mut tmax = self.tas_max.unwrap_or(p.airspeed_max * i.e2t);
        if self.thr_clip > 0 {
            tmax += dt * 0.5 * ste_dot_min / i.tas.max(tas_min);
            tmax = tmax.max(p.airspeed_cruise * i.e2t);
        } else {
            tmax += dt * 0.5 * ste_dot_max / i.tas.max(tas_min);
        }
        tmax = tmax.min(p.airspeed_max * i.e2t);
        self.tas_max = Some(tmax);
        if p.stall_prevention {
            tas_min /= i.bank_dem.abs().min(85f64.to_radians()).cos().max(1e-3).sqrt();
        }
        let tas_max = tmax.max(tas_min);
        let tas_dem = clamp(i.eas_dem * i.e2t, tas_min, tas_max);
        let tas_cruise = p.airspeed_cruise * i.e2t;
        let up = 0.5 * ste_dot_max / i.tas.max(3.0);
        let dn_max = 0.9 * ste_dot_neg_max / tas_max;
        let dn_cruise = 0.9 * ste_dot_min / tas_cruise;
        let dn = if tas_max - tas_cruise > 1e-6 {
            let f = clamp((i.tas - tas_cruise) / (tas_max - tas_cruise), 0.0, 1.0);
            dn_cruise + f * (dn_max - dn_cruise)
        } else {
            dn_cruise
        };
        let prev = self.tas_dem_adj;
        if tas_dem - prev > up * dt {
            self.tas_dem_adj = prev + up * dt;
            self.tas_rate_dem = up;
        } else if tas_dem - prev < dn * dt {
            self.tas_dem_adj = prev + dn * dt;
            self.tas_rate_dem = dn;
        } else {
            self.tas_rate_dem = (tas_dem - prev) / dt;
            self.tas_dem_adj = tas_dem;
        }
        let a = dt / (dt + tc);
        self.tas_rate_lpf += a * (self.tas_rate_dem - self.tas_rate_lpf);
        self.tas_dem_adj = clamp(self.tas_dem_adj, tas_min, tas_max);
        // height demand: 2-point average, rate limit, first-order lag
        let hd = 0.5 * (h_in + self.h_in_prev);
        self.h_in_prev = h_in;
        if hd - self.h_rate_ltd > climb_lim * dt {
            self.h_rate_ltd += climb_lim * dt;
        } else if hd - self.h_rate_ltd < -sink_lim * dt {
            self.h_rate_ltd -= sink_lim * dt;
        } else {
            self.h_rate_ltd = hd;
        }
        let htc = p.tecs_hdem_tconst;
        let coef = (dt / (dt + htc.max(dt))).min(1.0);
        self.h_rate_dem = (self.h_rate_ltd - self.h_lpf) / htc.max(dt);
        self.h_lpf = self.h_rate_ltd * coef + (1.0 - coef) * self.h_lpf;
        self.h_dem = self.h_lpf;
        let alpha_h = dt / (dt + htc).max(dt);
        if (max_climb_cond || self.seb_clip > 0) && self.h_dem > self.h_dem_prev {
            self.climb_scaler *= 1.0 - alpha_h;
        } else if (max_desc_cond || self.seb_clip < 0) && self.h_dem < self.h_dem_prev {
            self.sink_scaler *= 1.0 - alpha_h;
        } else {
            self.climb_scaler = self.climb_scaler * (1.0 - alpha_h) + alpha_h;
            self.sink_scaler = self.sink_scaler * (1.0 - alpha_h) + alpha_h;
        }
        self.h_dem_prev = self.h_dem;
        // energies
        self.vdot_lpf += a * (i.vdot - self.vdot_lpf);
        let (spe_dem, ske_dem) = (self.h_dem * G, 0.5 * self.tas_dem_adj * self.tas_dem_adj);
        let ske_dot_dem = i.tas * (self.tas_rate_dem - self.tas_rate_lpf);
        let (spe_est, ske_est) = (i.h * G, 0.5 * i.tas * i.tas);
        let (spe_dot, ske_dot) = (i.climb * G, i.tas * (i.vdot - self.vdot_lpf));
        // throttle
        let spe_err_max = (ske_est - 0.5 * tas_min * tas_min).max(0.0);
        let spe_err_min = (ske_est - 0.5 * tas_max * tas_max).min(0.0);
        let spe_dot_dem = (spe_dem - spe_est) / tc;
        let ste_err = clamp(spe_dem - spe_est, spe_err_min, spe_err_max) + ske_dem - ske_est;
        let ste_dot_dem = clamp(spe_dot_dem + ske_dot_dem, ste_dot_min, ste_dot_max);
        let mut ste_dot_err = ste_dot_dem - spe_dot - ske_dot;
        let fc = 2.0 * dt;
        ste_dot_err = fc * ste_dot_err + (1.0 - fc) * self.ste_dot_err_last;
        self.ste_dot_err_last = ste_dot_err;
        let k_ste = 1.0 / (tc * (ste_dot_max - ste_dot_min) / (thr_max - thr_min));
        let nom = p.trim_throttle / 100.0;
        let ste_dot_ff = ste_dot_dem + p.tecs_rll2thr * (1.0 / clamp(i.cos_bank_sq, 0.1, 1.0) - 1.0);
        let ff = nom + ste_dot_ff / (ste_dot_max - ste_dot_min) * (thr_max - thr_min);
        let mut thr = (ste_err + ste_dot_err * p.tecs_thr_damp) * k_ste + ff;
        let thr_min0 = clamp(thr_min, 0.0, thr_max);
        let amp = 0.5 * (thr_max - thr_min0);
        let i_max = clamp(thr_max - thr + 0.1, -amp, amp);
        let i_min = clamp(thr_min - thr - 0.1, -amp, amp);
        self.integ_thr = clamp(self.integ_thr + ste_err * p.tecs_integ_gain * dt * k_ste, i_min, i_max);
        if p.thr_slewrate != 0.0 {
            let inc = dt * (thr_max - thr_min0) * p.thr_slewrate * 0.01;
            thr = clamp(thr, self.last_thr - inc, self.last_thr + inc);
            self.last_thr = thr;
        }
        thr += self.integ_thr;
        if thr > thr_max {
            self.thr_clip = 1;
            thr = thr_max;
        } else if thr < thr_min {
            self.thr_clip = -1;
            thr = thr_min;
        } else {
            self.thr_clip = 0;
        }
        // pitch: balance of potential and kinetic energy
        let w_ske0 = clamp(p.tecs_spdweight, 0.0, 2.0);
        let w_spe = (2.0 - w_ske0).min(1.0);
        let w_ske = w_ske0.min(1.0);
        let seb_err = (spe_dem * w_spe - ske_dem * w_ske) - (spe_est * w_spe - ske_est * w_ske);
        let mut seb_dot_dem = self.h_rate_dem * G * w_spe + seb_err / tc;
        let (lo, hi) = (-p.tecs_sink_max * G, p.tecs_clmb_max * G);
        if seb_dot_dem < lo {
            seb_dot_dem = lo;
            self.seb_clip = -1;
        } else if seb_dot_dem > hi {
            seb_dot_dem = hi;
            self.seb_clip = 1;
        } else {
            self.seb_clip = 0;
        }
        let seb_dot_est = spe_dot * w_spe - ske_dot * w_ske;
        let seb_dot_err = seb_dot_dem - seb_dot_est;
        let total = seb_dot_dem + seb_dot_err * p.tecs_ptch_damp;
        let gain_inv = i.tas.max(3.0) * G;
        let i_lo = gain_inv * (pitch_min - 5f64.to_radians()) - total;
        let i_hi = gain_inv * (pitch_max + 5f64.to_radians()) - total;
        let rng = i_hi - i_lo;
        let delta = clamp(seb_dot_err * p.tecs_integ_gain * dt, -0.1 * rng, 0.1 * rng);
        let unc = (total + self.integ_seb + delta + self.integ_ke) / gain_inv;
        if (unc > pitch_max && delta > 0.0) || (unc < pitch_min && delta < 0.0) {
            let c = 1.0 - dt / (dt + tc);
            self.integ_seb *= c;
            self.integ_ke *= c;
        } else {
            self.integ_seb += delta;
            self.integ_ke += (ske_est - ske_dem) * w_ske * dt / tc;
        }
        self.integ_seb = clamp(self.integ_seb, i_lo, i_hi);
        let kel = 0.25 * (pitch_max - pitch_min) * gain_inv;
        self.integ_ke = clamp(self.integ_ke, -kel, kel);
        self.pitch_dem_unc = (total + self.integ_seb + self.integ_ke) / gain_inv;
        let mut pd = clamp(self.pitch_dem_unc, pitch_min, pitch_max);
        let inc = dt * p.tecs_vert_acc / i.tas.max(3.0);
        pd = clamp(pd, self.last_pitch_dem - inc, self.last_pitch_dem + inc);
        self.last_pitch_dem = pd;
        (thr, pd)
    }
}

/// The L1 waypoint law; positions and velocities as (north, east).
#[derive(Debug, Clone, Default)]
struct L1 {
    xtrack_i: f64,
    last_nu: f64,
    l1_dist: f64,
    lat_acc: f64,
    target_bearing: f64,
}

impl L1 {
    fn indecision(&self, nu: f64, yaw: f64) -> f64 {
        let lim = 0.9 * PI;
        if nu.abs() > lim
            && self.last_nu.abs() > lim
            && wrap_pi(self.target_bearing - yaw).abs() > 120f64.to_radians()
            && nu * self.last_nu < 0.0
        {
            self.last_nu
        } else {
            nu
        }
    }

    /// Track line a -> b from `pos` with ground velocity `vel`.
    fn waypoint(&mut self, p: &AutopilotParams, a: [f64; 2], b: [f64; 2], pos: [f64; 2], vel: [f64; 2], yaw: f64) {
        let k = 4.0 * p.navl1_damping * p.navl1_damping;
        let (mut vn, mut ve) = (vel[0], vel[1]);
        let mut gs = vn.hypot(ve);
        self.target_bearing = (b[1] - pos[1]).atan2(b[0] - pos[0]);
        let forwards = wrap_pi(ve.atan2(vn) - yaw).abs() < PI / 2.0;
        if gs < 0.1 || !forwards {
            gs = 0.1;
            vn = yaw.cos() * gs;
            ve = yaw.sin() * gs;
        }
        self.l1_dist = (p.navl1_damping * p.navl1_period * gs / PI).max(0.0);
        let (mut abn, mut abe) = (b[0] - a[0], b[1] - a[1]);
        let ab_len = abn.hypot(abe);
        if ab_len < 1e-6 {
            abn = b[0] - pos[0];
            abe = b[1] - pos[1];
            if abn.hypot(abe) < 1e-6 {
                abn = yaw.cos();
                abe = yaw.sin();
            }
        }
        let n = abn.hypot(abe);
        abn /= n;
        abe /= n;
        let (an, ae) = (pos[0] - a[0], pos[1] - a[1]);
        let crosstrack = an * abe - ae * abn;
        let wp_a_dist = an.hypot(ae);
        let along = an * abn + ae * abe;
        let mut nu = if wp_a_dist > self.l1_dist && along / wp_a_dist.max(1.0) < -L1_CAPTURE_SIN {
            let (un, ue) = (-an / wp_a_dist, -ae / wp_a_dist);
            (vn * ue - ve * un).atan2(vn * un + ve * ue)
        } else if along > ab_len + gs * 3.0 {
            let (bn, be) = (pos[0] - b[0], pos[1] - b[1]);
            let d = bn.hypot(be).max(1e-9);
            let (un, ue) = (-bn / d, -be / d);
            (vn * ue - ve * un).atan2(vn * un + ve * ue)
        } else {
            let nu2 = (vn * abe - ve * abn).atan2(vn * abn + ve * abe);
            let s1 = clamp(crosstrack / self.l1_dist.max(0.1), -L1_CAPTURE_SIN, L1_CAPTURE_SIN);
            let nu1 = s1.asin();
            if p.navl1_xtrack_i <= 0.0 {
                self.xtrack_i = 0.0;
            } else if nu1.abs() < 5f64.to_radians() {
                self.xtrack_i = clamp(self.xtrack_i + nu1 * p.navl1_xtrack_i * NAV_PERIOD_S, -0.1, 0.1);
            }
            nu1 + self.xtrack_i + nu2
        };
        nu = self.indecision(nu, yaw);
        self.last_nu = nu;
        nu = clamp(nu, -L1_NU_MAX, L1_NU_MAX);
        self.lat_acc = k * gs * gs / self.l1_dist.max(1e-3) * nu.sin();
    }
}

/// The current leg as ArduPlane holds it (prev_WP, next_WP and friends).
#[derive(Debug, Clone)]
struct Leg {
    target: Vec3,
    prev: Vec3,
    crosstrack: bool,
    accept: f64,
    turn_angle_deg: f64,
    /// Glide slope: target height - previous height; 0 = none.
    offset: f64,
}

/// The aircraft and its autopilot (apmodel.py's `ApAircraft`, waypoint legs only).
#[derive(Debug, Clone)]
struct Aircraft {
    p: AutopilotParams,
    wind: Vec3,
    x: f64,
    y: f64,
    h: f64,
    heading: f64,
    tas: f64,
    gamma: f64,
    bank: f64,
    roll_rate: f64,
    pitch: f64,
    throttle: f64,
    alpha: f64,
    q: f64,
    vdot: f64,
    /// Lateral acceleration lost to sideslip.
    side: f64,
    nav_roll: f64,
    nav_clock: f64,
    /// EAS2TAS of the sensor and of the autopilot at the current height (updated once per step).
    e2t: f64,
    ap_e2t: f64,
    alt_target: f64,
    next_wp_crosstrack: bool,
    leg: Option<Leg>,
    l1: L1,
    tecs: Tecs,
}

impl Aircraft {
    fn new(p: &AutopilotParams, start: StartState, wind: Vec3) -> Aircraft {
        let h = start.position.z;
        let mut a = Aircraft {
            p: p.clone(),
            wind,
            x: start.position.x,
            y: start.position.y,
            h,
            heading: start.heading_rad.rem_euclid(2.0 * PI),
            tas: start.eas * eas2tas(p.origin_alt_amsl_m + h),
            gamma: 0.0,
            bank: 0.0,
            roll_rate: 0.0,
            pitch: 0.0,
            throttle: 0.5,
            alpha: 0.0,
            q: 0.0,
            vdot: 0.0,
            side: 0.0,
            nav_roll: 0.0,
            nav_clock: 0.0,
            e2t: 1.0,
            ap_e2t: 1.0,
            alt_target: h,
            next_wp_crosstrack: false,
            leg: None,
            l1: L1::default(),
            tecs: Tecs::new(h, 0.0, 0.0, 0.5),
        };
        a.update_atmosphere();
        a.trim();
        a
    }

    fn update_atmosphere(&mut self) {
        let alt = self.p.origin_alt_amsl_m + self.h;
        let pr = isa_pressure(alt);
        self.e2t = (RHO0 * GAS_R * (298.15 - LAPSE * alt) / pr).sqrt();
        let t = self.p.airframe.ground_temp_c + 273.15 - LAPSE * (alt - self.p.origin_alt_amsl_m);
        self.ap_e2t = (RHO0 * GAS_R * t / pr).sqrt();
    }

    fn e2t(&self) -> f64 {
        self.e2t
    }

    fn ap_e2t(&self) -> f64 {
        self.ap_e2t
    }

    fn ground_velocity(&self) -> Vec3 {
        let vh = self.tas * self.gamma.cos();
        Vec3::new(vh * self.heading.sin(), vh * self.heading.cos(), self.tas * self.gamma.sin()) + self.wind
    }

    /// What the airspeed sensor reads: TAS cos(alpha) as equivalent airspeed.
    fn eas(&self) -> f64 {
        self.tas * self.alpha.cos() / self.e2t()
    }

    fn aero(&self, tas: f64, load: f64) -> (f64, f64) {
        let af = &self.p.airframe;
        let q_m = 0.5 * RHO0 * tas * tas * af.wing_area_m2 / af.mass_kg;
        let cl = load * G / q_m.max(1e-6);
        let cd = af.cd0 + cl * cl / (PI * af.oswald * af.aspect());
        (q_m * cd, (cl - af.cl0) / af.cl_alpha)
    }

    fn trim(&mut self) {
        let eas = self.tas / self.e2t();
        let (mut drag, mut alpha) = (0.0, 0.0);
        for _ in 0..3 {
            (drag, alpha) = self.aero(self.tas, 1.0);
            self.tas = eas * self.e2t() / alpha.cos();
        }
        self.alpha = alpha;
        self.gamma = 0.0;
        self.pitch = alpha;
        self.throttle = clamp(drag / (G * self.p.airframe.thrust_per_g), 0.0, 1.0);
        let tas_tecs = eas * self.ap_e2t();
        self.tecs = Tecs::new(self.h, tas_tecs, self.pitch, self.throttle);
        self.tecs.integ_thr = self.throttle - self.p.trim_throttle / 100.0;
        self.tecs.integ_seb = self.pitch * tas_tecs * G;
        self.alt_target = self.h;
    }

    fn proportion(&self, a: Vec3, b: Vec3) -> f64 {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let d2 = dx * dx + dy * dy;
        if d2 < 0.001 { 1.0 } else { ((self.x - a.x) * dx + (self.y - a.y) * dy) / d2 }
    }

    /// ArduPlane's set_next_WP for a NAV_WAYPOINT; `following`: the next waypoint (turn angle).
    fn begin_waypoint(&mut self, target: Vec3, accept: f64, following: Option<Vec3>) {
        let here = Vec3::new(self.x, self.y, self.h);
        let (prev, cross) = match (&self.leg, self.next_wp_crosstrack) {
            (Some(l), true) => (l.target, true),
            _ => {
                self.next_wp_crosstrack = true;
                (here, false)
            }
        };
        // AP_Mission keeps param2 as whole metres up to 255
        let accept = if accept < 256.0 { accept.max(0.0).trunc() } else { 255.0 };
        let mut leg = Leg { target, prev, crosstrack: cross, accept, turn_angle_deg: 90.0, offset: 0.0 };
        if self.proportion(leg.prev, leg.target) >= 1.0 {
            leg.prev = here;
        }
        let off = leg.target.z - leg.prev.z;
        leg.offset = if self.p.glide_slope_min <= 0.0 || off.abs() < self.p.glide_slope_min { 0.0 } else { off };
        if let Some(f) = following {
            let c1 = (target.x - leg.prev.x).atan2(target.y - leg.prev.y);
            let c2 = (f.x - target.x).atan2(f.y - target.y);
            leg.turn_angle_deg = wrap_pi(c2 - c1).to_degrees();
        }
        self.leg = Some(leg);
        self.update_alt_target();
    }

    fn update_alt_target(&mut self) {
        let Some(leg) = &self.leg else { return };
        let tgt = leg.target.z;
        let prop_raw = self.proportion(leg.prev, leg.target);
        if leg.offset != 0.0 && prop_raw < 1.0 {
            let prop = clamp(1.0 - prop_raw, 0.0, 1.0);
            let mut offset = leg.offset;
            let mut t = tgt - offset * prop;
            if self.p.glide_slope_thr > 0.0 && offset > 0.0 && (t - self.h) < -self.p.glide_slope_thr {
                offset = tgt - self.h;
                t = tgt - offset * prop;
                if prop > 0.0 {
                    offset /= prop;
                }
            }
            let (lo, hi) = if leg.prev.z <= tgt { (leg.prev.z, tgt) } else { (tgt, leg.prev.z) };
            self.alt_target = clamp(t, lo, hi);
            if let Some(l) = &mut self.leg {
                l.offset = offset;
            }
        } else {
            self.alt_target = tgt;
        }
    }

    fn turn_distance(&self, leg: &Leg) -> f64 {
        let d90 = (self.p.wp_radius * self.ap_e2t().powi(2)).min(self.l1.l1_dist);
        let a = leg.turn_angle_deg.abs();
        if a >= 90.0 { d90 } else { d90 * a / 90.0 }
    }

    /// L1 update and waypoint verification.
    fn nav_tick(&mut self) -> Option<(Completion, f64)> {
        let leg = self.leg.clone()?;
        let v = self.ground_velocity();
        let pos = [self.y, self.x];
        let vel = [v.y, v.x];
        let (tx, ty) = (leg.target.x, leg.target.y);
        let a = if leg.crosstrack { [leg.prev.y, leg.prev.x] } else { pos };
        let p = self.p.clone();
        self.l1.waypoint(&p, a, [ty, tx], pos, vel, self.heading);
        let acc = if leg.accept > 0.0 { leg.accept } else { self.turn_distance(&leg) };
        let dist = (tx - self.x).hypot(ty - self.y);
        let done = if dist <= acc {
            Some((Completion::Reached, dist))
        } else if self.proportion(leg.prev, leg.target) >= 1.0 {
            Some((Completion::Passed, dist))
        } else {
            None
        };
        self.update_alt_target();
        done
    }

    fn step(&mut self, dt: f64) -> Option<(Completion, f64)> {
        let mut done = None;
        self.nav_clock += dt;
        if self.nav_clock >= NAV_PERIOD_S - 1e-9 {
            self.nav_clock -= NAV_PERIOD_S;
            done = self.nav_tick();
        }
        let p = &self.p;
        let af = &p.airframe;
        let eas = self.eas();
        let e2t = self.ap_e2t();
        let tas_meas = eas * e2t;
        // roll: demand from the lateral acceleration, limits, rate-limited first-order response
        let lim = p.roll_limit_deg.to_radians();
        let cos_pitch = self.pitch.cos();
        let cp = if self.pitch.abs() <= 60f64.to_radians() {
            cos_pitch
        } else {
            clamp(self.pitch, -60f64.to_radians(), 60f64.to_radians()).cos()
        };
        let mut roll_dem = (self.l1.lat_acc / (G * cp)).atan();
        roll_dem = clamp(roll_dem, -lim, lim);
        if p.stall_prevention {
            let lf_max = eas / p.airspeed_min.max(1.0);
            let dem = roll_dem.abs().min(85f64.to_radians());
            let lf = 1.0 / dem.cos().max(1e-6).sqrt();
            if lf_max <= 1.0 {
                roll_dem = clamp(roll_dem, -25f64.to_radians(), 25f64.to_radians());
            } else if lf_max < lf {
                let rl = (1.0 / (lf_max * lf_max)).min(1.0).acos().max(25f64.to_radians());
                roll_dem = clamp(roll_dem, -rl, rl);
            }
        }
        self.nav_roll = roll_dem;
        let rmax = if p.rll2srv_rmax > 0.0 { p.rll2srv_rmax.to_radians() } else { f64::INFINITY };
        let rate_dem = clamp((roll_dem - self.bank) / p.rll2srv_tconst.max(0.05), -rmax, rmax);
        self.roll_rate += (rate_dem - self.roll_rate) * (dt / af.roll_lag_s.max(1e-3)).min(1.0);
        self.bank += self.roll_rate * dt;
        // TECS
        let (sg0, cg0) = self.gamma.sin_cos();
        let (sb, cb) = self.bank.sin_cos();
        let climb = self.tas * sg0 + self.wind.z;
        let input = TecsInput {
            dt,
            hgt_dem_raw: self.alt_target,
            eas_dem: p.airspeed_cruise,
            h: self.h,
            climb,
            tas: tas_meas,
            vdot: self.vdot,
            e2t,
            bank_dem: self.nav_roll,
            cos_bank_sq: cb * cb,
        };
        let (thr, pitch_dem) = self.tecs.update(p, &input);
        self.throttle += (thr - self.throttle) * (dt / af.throttle_lag_s.max(1e-3)).min(1.0);
        // pitch rate from the attitude error plus the turn coordination rate; it moves the
        // angle of attack, whose lift turns the flight path
        let v = self.tas.max(3.0);
        let up_max = (if p.ptch2srv_rmax_up != 0.0 { p.ptch2srv_rmax_up } else { 1e3 }).to_radians();
        let dn_max = (if p.ptch2srv_rmax_dn != 0.0 { p.ptch2srv_rmax_dn } else { 1e3 }).to_radians();
        let mut q_dem = clamp((pitch_dem - self.pitch) / p.ptch2srv_tconst.max(0.05), -dn_max, up_max);
        if self.pitch.abs() < 70f64.to_radians() {
            let b = clamp(self.bank, -80f64.to_radians(), 80f64.to_radians());
            let sin_b = if b == self.bank { sb } else { b.sin() };
            q_dem += cos_pitch * G / tas_meas.max(p.airspeed_min * e2t).max(1.0) * b.tan() * sin_b * p.ptch2srv_rll;
        }
        self.q += (q_dem - self.q) * (dt / af.pitch_rate_lag_s.max(1e-3)).min(1.0);
        let q_m = 0.5 * RHO0 * v * v * af.wing_area_m2 / af.mass_kg;
        let g_n = G * cg0 * cb;
        let k_a = q_m * af.cl_alpha / v;
        self.alpha = (self.alpha + dt * (self.q - (q_m * af.cl0 - g_n) / v)) / (1.0 + dt * k_a);
        let cl = af.cl0 + af.cl_alpha * self.alpha;
        let lift = q_m * cl;
        let drag = q_m * (af.cd0 + cl * cl / (PI * af.oswald * af.aspect()));
        self.gamma = clamp(self.gamma + dt * (lift * cb - G * cg0) / v, -1.4, 1.4);
        let (sg, cg) = self.gamma.sin_cos();
        self.pitch = self.gamma + self.alpha * cb;
        let thrust = self.throttle * af.thrust_per_g * G;
        let vdot = thrust - drag - G * sg;
        self.vdot = vdot;
        let vh = self.tas * cg;
        let lat = lift * sb;
        let loss = (1.0 - af.turn_efficiency) * lat;
        self.side = if af.sideslip_lag_s <= 0.0 {
            loss
        } else {
            self.side + (loss - self.side) * (dt / af.sideslip_lag_s).min(1.0)
        };
        let turn_rate = (lat - self.side) / vh.max(1.0);
        let hmid = self.heading + 0.5 * turn_rate * dt;
        let tas_mid = self.tas + 0.5 * vdot * dt;
        let vhm = tas_mid * cg;
        let (sh, ch) = hmid.sin_cos();
        self.x += (vhm * sh + self.wind.x) * dt;
        self.y += (vhm * ch + self.wind.y) * dt;
        self.h += (tas_mid * sg + self.wind.z) * dt;
        self.heading = (self.heading + turn_rate * dt).rem_euclid(2.0 * PI);
        self.tas = (self.tas + vdot * dt).max(3.0);
        self.update_atmosphere();
        done
    }

    fn position(&self) -> Vec3 {
        Vec3::new(self.x, self.y, self.h)
    }
}

fn check(params: &AutopilotParams, start: &StartState, wind: Vec3, dt: f64) -> Result<(), ModelError> {
    if !(dt > 0.0 && dt <= NAV_PERIOD_S) {
        return Err(ModelError::BadTimeStep(dt));
    }
    if !start.position.is_finite() || !start.heading_rad.is_finite() || !start.eas.is_finite() {
        return Err(ModelError::NonFinite { what: "the start state" });
    }
    if !wind.is_finite() {
        return Err(ModelError::NonFinite { what: "the wind" });
    }
    for (what, value) in [
        ("start EAS", start.eas),
        ("airspeed_cruise", params.airspeed_cruise),
        ("navl1_period", params.navl1_period),
        ("navl1_damping", params.navl1_damping),
        ("roll_limit_deg", params.roll_limit_deg),
        ("tecs_clmb_max", params.tecs_clmb_max),
        ("tecs_sink_max", params.tecs_sink_max),
    ] {
        if value.is_nan() || value <= 0.0 {
            return Err(ModelError::NotPositive { what, value });
        }
    }
    Ok(())
}

/// Fly `waypoints` (ENU metres, z above the origin) as ArduPlane does in AUTO from `start`,
/// in a steady `wind` (m/s the air moves towards), with time step `dt` (0.02 s: its control
/// rate). `acceptance_radius_m`: each waypoint's param2 (0 = ArduPlane's turn distance from
/// WP_RADIUS), one for all or one per waypoint. Ends when the last waypoint completes.
pub fn simulate(
    waypoints: &[Vec3],
    acceptance_radius_m: &[f64],
    params: &AutopilotParams,
    start: StartState,
    wind: Vec3,
    dt: f64,
) -> Result<FlownTrack, ModelError> {
    let n = waypoints.len();
    if acceptance_radius_m.len() != 1 && acceptance_radius_m.len() != n {
        return Err(ModelError::RadiiCount { waypoints: n, radii: acceptance_radius_m.len() });
    }
    check(params, &start, wind, dt)?;
    if waypoints.iter().any(|w| !w.is_finite()) || acceptance_radius_m.iter().any(|r| !r.is_finite()) {
        return Err(ModelError::NonFinite { what: "a waypoint or acceptance radius" });
    }
    let radius =
        |i: usize| if acceptance_radius_m.len() == n { acceptance_radius_m[i] } else { acceptance_radius_m[0] };
    let mut path = 0.0;
    let mut last = start.position;
    for w in waypoints {
        path += last.metric_distance(w);
        last = *w;
    }
    let limit = TIME_LIMIT_MARGIN_S + TIME_LIMIT_PER_M * path / start.eas.max(1.0);
    let mut ac = Aircraft::new(params, start, wind);
    let mut samples = Vec::with_capacity((limit.min(path / start.eas.max(1.0) * 1.3 + 60.0) / dt) as usize);
    samples.push(Sample { t: 0.0, position: ac.position(), eas: ac.eas(), bank_rad: 0.0 });
    let mut done_wps = Vec::with_capacity(n);
    let (mut flown, mut t, mut k) = (0.0, 0.0, 0u64);
    let mut i = 0;
    if n > 0 {
        ac.begin_waypoint(waypoints[0], radius(0), waypoints.get(1).copied());
    }
    while i < n {
        if t > limit {
            return Err(ModelError::NotReached { index: i, after_s: limit });
        }
        let p0 = ac.position();
        let done = ac.step(dt);
        k += 1;
        t = k as f64 * dt;
        let p1 = ac.position();
        flown += p0.metric_distance(&p1);
        samples.push(Sample { t, position: p1, eas: ac.eas(), bank_rad: ac.bank });
        if let Some((how, distance_m)) = done {
            done_wps.push(WaypointCompletion { index: i, t, position: p1, how, distance_m });
            i += 1;
            if i < n {
                ac.begin_waypoint(waypoints[i], radius(i), waypoints.get(i + 1).copied());
            }
        }
    }
    Ok(FlownTrack { samples, waypoints: done_wps, length_m: flown, duration_s: t })
}

/// The steady radius ArduPlane flies on a circle of radius `radius_m` discretised into
/// waypoints `chord_m` apart (each with `acceptance_radius_m`), at airspeed `eas` with
/// `params` (its L1 period and damping, bank limit): the mean distance from the centre over
/// the second of two turns, entered on a tangent. ~24 m more than 150 m at 22 m/s, 20 m
/// chords and NAVL1_PERIOD 15 s; the flown arc's length is this radius x the angle.
pub fn steady_circle_radius(
    radius_m: f64,
    chord_m: f64,
    eas: f64,
    acceptance_radius_m: f64,
    params: &AutopilotParams,
) -> Result<f64, ModelError> {
    for (what, value) in [("radius_m", radius_m), ("chord_m", chord_m), ("eas", eas)] {
        if value.is_nan() || value <= 0.0 || !value.is_finite() {
            return Err(ModelError::NotPositive { what, value });
        }
    }
    let dth = 2.0 * (chord_m / (2.0 * radius_m)).min(1.0).asin();
    let per_turn = ((2.0 * PI / dth).round() as usize).max(3);
    let dth = 2.0 * PI / per_turn as f64;
    let z = 100.0;
    // a left-hand circle about (0, R), entered at the origin heading east
    let wps: Vec<Vec3> = (1..=2 * per_turn)
        .map(|k| {
            let a = k as f64 * dth;
            Vec3::new(radius_m * a.sin(), radius_m - radius_m * a.cos(), z)
        })
        .collect();
    let mut p = params.clone();
    p.airspeed_cruise = eas;
    let start = StartState { position: Vec3::new(-300.0, 0.0, z), heading_rad: PI / 2.0, eas };
    let mut lead = vec![Vec3::new(0.0, 0.0, z)];
    lead.extend(wps);
    let track = simulate(&lead, &[acceptance_radius_m], &p, start, Vec3::zeros(), 0.02)?;
    let t0 = track.waypoints[1 + per_turn].t;
    let centre = Vec3::new(0.0, radius_m, z);
    let (sum, count) = track
        .samples
        .iter()
        .filter(|s| s.t >= t0)
        .fold((0.0, 0usize), |(s, c), x| (s + (x.position - centre).horizontal().norm(), c + 1));
    Ok(sum / count.max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight_start(eas: f64) -> StartState {
        StartState { position: Vec3::new(0.0, 0.0, 100.0), heading_rad: 0.0, eas }
    }

    #[test]
    fn flies_true_airspeed_on_a_straight_leg() {
        let p = AutopilotParams::default();
        let t =
            simulate(&[Vec3::new(0.0, 2000.0, 100.0)], &[2.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
        let tas = 22.0 * eas2tas(684.0);
        assert_eq!(t.waypoints.len(), 1);
        assert_eq!(t.waypoints[0].how, Completion::Reached);
        // 2000 m at the true airspeed (the pitot reads TAS cos(alpha): ~0.2 % more)
        let expect = 2000.0 / tas;
        assert!((t.duration_s - expect).abs() < 0.006 * expect, "{} vs {expect}", t.duration_s);
        assert!((t.length_m - 2000.0).abs() < 3.0, "{}", t.length_m);
    }

    #[test]
    fn sea_level_eas2tas_and_the_autopilots_estimate() {
        assert!((eas2tas(684.0) - 1.0521).abs() < 2e-4);
        assert!((150.0 * autopilot_eas2tas(684.0, 584.0, 28.7).powi(2) - 170.2).abs() < 0.5);
    }

    #[test]
    fn corner_overshoots_and_costs_time() {
        let p = AutopilotParams::default();
        let wps = [Vec3::new(0.0, 1000.0, 100.0), Vec3::new(1000.0, 1000.0, 100.0)];
        let t = simulate(&wps, &[2.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
        let swing = t.samples.iter().map(|s| s.position.y - 1000.0).fold(f64::MIN, f64::max);
        assert!(swing > 40.0 && swing < 90.0, "swing {swing}");
        let straight = 2000.0 / (22.0 * eas2tas(684.0));
        assert!(t.duration_s > straight + 1.0, "{} vs {straight}", t.duration_s);
        // bank within ROLL_LIMIT_DEG (+ a little overshoot of the roll response)
        assert!(t.samples.iter().all(|s| s.bank_rad.abs() < (p.roll_limit_deg + 3.0).to_radians()));
    }

    #[test]
    fn climb_limited_by_tecs() {
        let p = AutopilotParams::default();
        // 200 m up over 800 m: far steeper than 5 m/s at 23 m/s
        let wps = [Vec3::new(0.0, 800.0, 300.0), Vec3::new(0.0, 3000.0, 300.0)];
        let t = simulate(&wps, &[2.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
        let max_rate = t
            .samples
            .windows(2)
            .map(|w| (w[1].position.z - w[0].position.z) / (w[1].t - w[0].t))
            .fold(f64::MIN, f64::max);
        assert!(max_rate > 4.5 && max_rate < 5.5, "climb {max_rate}");
        // the first waypoint completes (horizontally) well below its altitude
        assert!(t.waypoints[0].position.z < 260.0);
    }

    #[test]
    fn headwind_makes_it_late() {
        let p = AutopilotParams::default();
        let wps = [Vec3::new(0.0, 3000.0, 100.0)];
        let calm = simulate(&wps, &[2.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
        let head = simulate(&wps, &[2.0], &p, straight_start(22.0), Vec3::new(0.0, -5.0, 0.0), 0.02).unwrap();
        let tas = 22.0 * eas2tas(684.0);
        let ratio = head.duration_s / calm.duration_s;
        assert!((ratio - tas / (tas - 5.0)).abs() < 0.01, "{ratio}");
    }

    #[test]
    fn dense_circle_flown_outside_like_arduplane() {
        // measured on ArduPlane 4.5.6 SITL: 174.0 m for 150 m, 20 m chords, 22 m/s; 100.2 for 60/10
        let p = AutopilotParams::default();
        let r150 = steady_circle_radius(150.0, 20.0, 22.0, 0.0, &p).unwrap();
        assert!((r150 - 174.0).abs() < 2.0, "{r150}");
        let r60 = steady_circle_radius(60.0, 10.0, 22.0, 0.0, &p).unwrap();
        assert!((r60 - 100.2).abs() < 3.0, "{r60}");
        let mut p10 = p.clone();
        p10.navl1_period = 10.0;
        let r100p10 = steady_circle_radius(100.0, 20.0, 22.0, 0.0, &p10).unwrap();
        assert!((r100p10 - 115.9).abs() < 2.0, "{r100p10}");
    }

    #[test]
    fn turn_distance_from_wp_radius_without_param2() {
        let p = AutopilotParams::default();
        let wps = [Vec3::new(0.0, 800.0, 100.0), Vec3::new(800.0, 800.0, 100.0)];
        let t = simulate(&wps, &[0.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
        let d = t.waypoints[0].distance_m;
        let expect = 50.0 * autopilot_eas2tas(684.0, 584.0, 28.7).powi(2);
        assert!(d <= expect && d > expect - 2.6, "{d} vs {expect}");
        assert_eq!(t.waypoints[0].how, Completion::Reached);
    }

    #[test]
    fn bad_input_is_refused_with_what_is_wrong() {
        let p = AutopilotParams::default();
        let wps = [Vec3::new(0.0, 100.0, 100.0), Vec3::new(0.0, 200.0, 100.0)];
        let s = straight_start(22.0);
        let e = simulate(&wps, &[1.0, 2.0, 3.0], &p, s, Vec3::zeros(), 0.02).unwrap_err();
        assert_eq!(e, ModelError::RadiiCount { waypoints: 2, radii: 3 });
        assert!(e.to_string().contains("3 acceptance radii for 2 waypoints"));
        assert_eq!(simulate(&wps, &[1.0], &p, s, Vec3::zeros(), 0.0).unwrap_err(), ModelError::BadTimeStep(0.0));
        assert!(matches!(
            simulate(&wps, &[1.0], &p, StartState { eas: 0.0, ..s }, Vec3::zeros(), 0.02),
            Err(ModelError::NotPositive { what: "start EAS", .. })
        ));
        assert!(matches!(
            simulate(&[Vec3::new(f64::NAN, 0.0, 0.0)], &[1.0], &p, s, Vec3::zeros(), 0.02),
            Err(ModelError::NonFinite { .. })
        ));
        assert!(simulate(&[], &[0.0], &p, s, Vec3::zeros(), 0.02).is_ok());
        // a headwind faster than the aircraft: never arrives, said so instead of looping
        let e = simulate(&wps, &[1.0], &p, s, Vec3::new(0.0, -40.0, 0.0), 0.02).unwrap_err();
        assert!(matches!(e, ModelError::NotReached { index: 0, .. }), "{e}");
    }

    /// The Python stub's model (sitl/rendezvous_sitl/apmodel.py `simulate`) on the missions of
    /// `tests/data/autopilot_model_golden.json` (written by sitl/tools/record_model_golden.py):
    /// this copy completes each waypoint at the same time and place.
    #[test]
    fn agrees_with_the_python_stub_model() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/autopilot_model_golden.json");
        let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let missions = doc["missions"].as_array().unwrap();
        assert!(missions.len() >= 5);
        let num = |v: &serde_json::Value| v.as_f64().unwrap();
        let vec = |v: &serde_json::Value| Vec3::new(num(&v[0]), num(&v[1]), num(&v[2]));
        for m in missions {
            let name = m["name"].as_str().unwrap();
            let wps: Vec<Vec3> = m["waypoints"].as_array().unwrap().iter().map(vec).collect();
            let radii: Vec<f64> = m["radii"].as_array().unwrap().iter().map(num).collect();
            let mut p = AutopilotParams::default();
            for (k, v) in m["params"].as_object().unwrap() {
                match k.as_str() {
                    "AIRSPEED_CRUISE" => p.airspeed_cruise = num(v),
                    "NAVL1_PERIOD" => p.navl1_period = num(v),
                    "ROLL_LIMIT_DEG" => p.roll_limit_deg = num(v),
                    "TECS_CLMB_MAX" => p.tecs_clmb_max = num(v),
                    other => panic!("{name}: parameter {other} not mapped in this test"),
                }
            }
            p.origin_alt_amsl_m = num(&m["origin_alt"]);
            let st = &m["start"];
            let start = StartState {
                position: Vec3::new(num(&st[0]), num(&st[1]), num(&st[2])),
                heading_rad: num(&st[3]).to_radians(),
                eas: num(&st[4]),
            };
            let t = simulate(&wps, &radii, &p, start, vec(&m["wind"]), num(&m["dt"])).unwrap();
            let want = m["events"].as_array().unwrap();
            assert_eq!(t.waypoints.len(), want.len(), "{name}");
            let (mut dt_max, mut dp_max) = (0.0f64, 0.0f64);
            for (got, w) in t.waypoints.iter().zip(want) {
                let (wt, wp) = (num(&w[1]), Vec3::new(num(&w[2]), num(&w[3]), num(&w[4])));
                dt_max = dt_max.max((got.t - wt).abs());
                dp_max = dp_max.max(got.position.metric_distance(&wp));
                // the same navigation tick and (to rounding) the same place: one model in two languages
                assert!((got.t - wt).abs() <= 1e-6, "{name} wp {}: t {} vs {wt}", got.index, got.t);
                assert!(
                    got.position.metric_distance(&wp) < 0.01,
                    "{name} wp {}: {:?} vs {wp:?}",
                    got.index,
                    got.position
                );
                let how = if w[5] == "Reached" { Completion::Reached } else { Completion::Passed };
                assert_eq!(got.how, how, "{name} wp {}", got.index);
            }
            let (wl, wd) = (num(&m["length_m"]), num(&m["duration_s"]));
            eprintln!(
                "{name}: waypoint times within {dt_max:.3} s, positions within {dp_max:.4} m of the Python model"
            );
            assert!((t.length_m - wl).abs() < 0.01, "{name}: length {} vs {wl}", t.length_m);
            assert!((t.duration_s - wd).abs() <= 1e-6, "{name}: duration {} vs {wd}", t.duration_s);
        }
    }
}
