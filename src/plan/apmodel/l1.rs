//! ArduPlane's L1 waypoint law (`AP_L1_Control`), as the model flies it.

use super::num::{clamp, wrap_pi};
use super::params::{AutopilotParams, NAV_PERIOD_S};
use std::f64::consts::PI;

/// ArduPlane's L1 law uses these truncated values (the 45 deg capture cone and the +-90 deg
/// limit of its angle): kept as they are, so that this model decides as it does.
#[allow(clippy::approx_constant, reason = "ArduPlane's own truncated 1/sqrt(2)")]
const L1_CAPTURE_SIN: f64 = 0.7071;
#[allow(clippy::approx_constant, reason = "ArduPlane's own truncated pi/2")]
const L1_NU_MAX: f64 = 1.5708;

/// The L1 waypoint law; positions and velocities as (north, east).
#[derive(Debug, Clone, Default)]
pub(super) struct L1 {
    xtrack_i: f64,
    last_nu: f64,
    pub(super) l1_dist: f64,
    pub(super) lat_acc: f64,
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
    pub(super) fn waypoint(
        &mut self,
        p: &AutopilotParams,
        a: [f64; 2],
        b: [f64; 2],
        pos: [f64; 2],
        vel: [f64; 2],
        yaw: f64,
    ) {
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
