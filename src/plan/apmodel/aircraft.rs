//! The airframe and its autopilot stepped in time: roll, TECS, pitch, the flight path and
//! the waypoint logic (apmodel.py's `ApAircraft`, waypoint legs only).

use super::atmosphere::{GAS_R, LAPSE, RHO0, eas2tas, isa_pressure};
use super::l1::L1;
use super::num::{clamp, wrap_pi};
use super::params::{AutopilotParams, NAV_PERIOD_S};
use super::tecs::{Tecs, TecsInput};
use super::track::{Completion, StartState};
use crate::geometry::{G, Vec3};
use std::f64::consts::PI;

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
pub(super) struct Aircraft {
    p: AutopilotParams,
    wind: Vec3,
    x: f64,
    y: f64,
    h: f64,
    heading: f64,
    tas: f64,
    gamma: f64,
    pub(super) bank: f64,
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
    pub(super) fn new(p: &AutopilotParams, start: StartState, wind: Vec3) -> Aircraft {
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
    pub(super) fn eas(&self) -> f64 {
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
    pub(super) fn begin_waypoint(&mut self, target: Vec3, accept: f64, following: Option<Vec3>) {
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

    pub(super) fn step(&mut self, dt: f64) -> Option<(Completion, f64)> {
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

    pub(super) fn position(&self) -> Vec3 {
        Vec3::new(self.x, self.y, self.h)
    }
}
