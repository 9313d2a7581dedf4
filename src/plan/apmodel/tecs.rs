//! ArduPlane's total energy control (`AP_TECS`), as the model flies it.

use super::num::clamp;
use super::params::AutopilotParams;
use crate::geometry::G;

/// TECS: throttle for total energy, pitch for its balance (see apmodel.py's `Tecs`).
#[derive(Debug, Clone)]
pub(super) struct Tecs {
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
    pub(super) integ_thr: f64,
    pub(super) integ_seb: f64,
    integ_ke: f64,
    last_pitch_dem: f64,
    pitch_dem_unc: f64,
    last_thr: f64,
    thr_clip: i8,
    seb_clip: i8,
    tas_max: Option<f64>,
}

/// What TECS is fed each step.
pub(super) struct TecsInput {
    pub(super) dt: f64,
    pub(super) hgt_dem_raw: f64,
    pub(super) eas_dem: f64,
    pub(super) h: f64,
    pub(super) climb: f64,
    pub(super) tas: f64,
    pub(super) vdot: f64,
    pub(super) e2t: f64,
    /// The demanded bank (its load factor raises the minimum airspeed).
    pub(super) bank_dem: f64,
    pub(super) cos_bank_sq: f64,
}

impl Tecs {
    pub(super) fn new(h: f64, tas: f64, pitch: f64, throttle: f64) -> Tecs {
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
    pub(super) fn update(&mut self, p: &AutopilotParams, i: &TecsInput) -> (f64, f64) {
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
        let (tas_min, tas_max) = self.update_speed_demand(p, i, tc, ste_dot_max, ste_dot_min);
        self.update_height_demand(p, dt, h_in, (climb_lim, sink_lim), (max_climb_cond, max_desc_cond));
        let e = self.energies(i, dt / (dt + tc));
        let lim = Limits { tc, thr_max, thr_min, pitch_max, pitch_min, tas_min, tas_max, ste_dot_max, ste_dot_min };
        let thr = self.throttle(p, i, &e, &lim);
        let pd = self.pitch(p, i, &e, &lim);
        (thr, pd)
    }

    /// Speed limits and the rate-limited speed demand; returns the (min, max) true airspeed.
    fn update_speed_demand(
        &mut self,
        p: &AutopilotParams,
        i: &TecsInput,
        tc: f64,
        ste_dot_max: f64,
        ste_dot_min: f64,
    ) -> (f64, f64) {
        let dt = i.dt;
        let ste_dot_neg_max = -p.tecs_sink_max * G;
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
        (tas_min, tas_max)
    }

    /// Height demand: 2-point average, rate limit (`limits`: climb, sink), first-order lag,
    /// and the climb and sink scalers (`clipped`: at the climb, descent limit).
    fn update_height_demand(
        &mut self,
        p: &AutopilotParams,
        dt: f64,
        h_in: f64,
        limits: (f64, f64),
        clipped: (bool, bool),
    ) {
        let ((climb_lim, sink_lim), (max_climb_cond, max_desc_cond)) = (limits, clipped);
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
    }

    /// The specific energies, demanded and estimated, and their rates (`a`: the filter
    /// coefficient of the acceleration).
    fn energies(&mut self, i: &TecsInput, a: f64) -> Energies {
        self.vdot_lpf += a * (i.vdot - self.vdot_lpf);
        let (spe_dem, ske_dem) = (self.h_dem * G, 0.5 * self.tas_dem_adj * self.tas_dem_adj);
        let ske_dot_dem = i.tas * (self.tas_rate_dem - self.tas_rate_lpf);
        let (spe_est, ske_est) = (i.h * G, 0.5 * i.tas * i.tas);
        let (spe_dot, ske_dot) = (i.climb * G, i.tas * (i.vdot - self.vdot_lpf));
        Energies { spe_dem, ske_dem, ske_dot_dem, spe_est, ske_est, spe_dot, ske_dot }
    }

    /// Throttle for the total energy.
    fn throttle(&mut self, p: &AutopilotParams, i: &TecsInput, e: &Energies, lim: &Limits) -> f64 {
        let (dt, tc) = (i.dt, lim.tc);
        let Limits { thr_max, thr_min, tas_min, tas_max, ste_dot_max, ste_dot_min, .. } = *lim;
        let spe_err_max = (e.ske_est - 0.5 * tas_min * tas_min).max(0.0);
        let spe_err_min = (e.ske_est - 0.5 * tas_max * tas_max).min(0.0);
        let spe_dot_dem = (e.spe_dem - e.spe_est) / tc;
        let ste_err = clamp(e.spe_dem - e.spe_est, spe_err_min, spe_err_max) + e.ske_dem - e.ske_est;
        let ste_dot_dem = clamp(spe_dot_dem + e.ske_dot_dem, ste_dot_min, ste_dot_max);
        let mut ste_dot_err = ste_dot_dem - e.spe_dot - e.ske_dot;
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
        thr
    }

    /// Pitch for the balance of potential and kinetic energy.
    fn pitch(&mut self, p: &AutopilotParams, i: &TecsInput, e: &Energies, lim: &Limits) -> f64 {
        let (dt, tc, pitch_max, pitch_min) = (i.dt, lim.tc, lim.pitch_max, lim.pitch_min);
        let w_ske0 = clamp(p.tecs_spdweight, 0.0, 2.0);
        let w_spe = (2.0 - w_ske0).min(1.0);
        let w_ske = w_ske0.min(1.0);
        let seb_err = (e.spe_dem * w_spe - e.ske_dem * w_ske) - (e.spe_est * w_spe - e.ske_est * w_ske);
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
        let seb_dot_est = e.spe_dot * w_spe - e.ske_dot * w_ske;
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
            self.integ_ke += (e.ske_est - e.ske_dem) * w_ske * dt / tc;
        }
        self.integ_seb = clamp(self.integ_seb, i_lo, i_hi);
        let kel = 0.25 * (pitch_max - pitch_min) * gain_inv;
        self.integ_ke = clamp(self.integ_ke, -kel, kel);
        self.pitch_dem_unc = (total + self.integ_seb + self.integ_ke) / gain_inv;
        let mut pd = clamp(self.pitch_dem_unc, pitch_min, pitch_max);
        let inc = dt * p.tecs_vert_acc / i.tas.max(3.0);
        pd = clamp(pd, self.last_pitch_dem - inc, self.last_pitch_dem + inc);
        self.last_pitch_dem = pd;
        pd
    }
}

/// The specific energies of one step (per unit mass): potential and kinetic, demanded and
/// estimated, and their rates.
struct Energies {
    spe_dem: f64,
    ske_dem: f64,
    ske_dot_dem: f64,
    spe_est: f64,
    ske_est: f64,
    spe_dot: f64,
    ske_dot: f64,
}

/// The limits of one step: time constant, throttle, pitch (rad), true airspeed and total
/// energy rate.
#[derive(Clone, Copy)]
struct Limits {
    tc: f64,
    thr_max: f64,
    thr_min: f64,
    pitch_max: f64,
    pitch_min: f64,
    tas_min: f64,
    tas_max: f64,
    ste_dot_max: f64,
    ste_dot_min: f64,
}
