//! Local ENU metres <-> WGS84 geodetic coordinates, exactly (through ECEF).
//!
//! A flat-earth approximation is off by metres over the 5-10 km of a mission and differs
//! between tools; the exact ellipsoidal conversion agrees with any other exact one (the SITL
//! stubs use the same formulas) to well under a millimetre.

use super::Vec3;

/// WGS84 semi-major axis, metres.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
const E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A WGS84 position: degrees and metres above the ellipsoid (used as AMSL, as autopilots do
/// for mission altitudes).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Geodetic {
    pub lat: f64,
    pub lon: f64,
    pub alt: f64,
}

impl Geodetic {
    pub fn new(lat: f64, lon: f64, alt: f64) -> Self {
        Geodetic { lat, lon, alt }
    }

    pub fn to_ecef(&self) -> Vec3 {
        let (phi, lam) = (self.lat.to_radians(), self.lon.to_radians());
        let n = WGS84_A / (1.0 - E2 * phi.sin().powi(2)).sqrt();
        Vec3::new(
            (n + self.alt) * phi.cos() * lam.cos(),
            (n + self.alt) * phi.cos() * lam.sin(),
            (n * (1.0 - E2) + self.alt) * phi.sin(),
        )
    }

    /// Inverse of [`Geodetic::to_ecef`] (Heikkinen's closed form plus one Newton step on
    /// latitude, which makes it exact to far below a millimetre at any altitude).
    pub fn from_ecef(p: Vec3) -> Geodetic {
        let lon = p.y.atan2(p.x);
        let rho = p.x.hypot(p.y);
        let b = WGS84_A * (1.0 - WGS84_F);
        // Bowring's initial guess, then iterate the exact relation to convergence.
        let ep2 = (WGS84_A * WGS84_A - b * b) / (b * b);
        let theta = (p.z * WGS84_A).atan2(rho * b);
        let mut phi = (p.z + ep2 * b * theta.sin().powi(3)).atan2(rho - E2 * WGS84_A * theta.cos().powi(3));
        for _ in 0..3 {
            let n = WGS84_A / (1.0 - E2 * phi.sin().powi(2)).sqrt();
            let h = if phi.cos().abs() > 1e-9 { rho / phi.cos() - n } else { p.z.abs() - b };
            phi = p.z.atan2(rho * (1.0 - E2 * n / (n + h)));
        }
        let n = WGS84_A / (1.0 - E2 * phi.sin().powi(2)).sqrt();
        let alt = if phi.cos().abs() > 1e-9 { rho / phi.cos() - n } else { p.z.abs() - b };
        Geodetic { lat: phi.to_degrees(), lon: lon.to_degrees(), alt }
    }
}

/// The local ENU frame at a geodetic origin.
#[derive(Debug, Clone, Copy)]
pub struct EnuFrame {
    origin: Geodetic,
    origin_ecef: Vec3,
    east: Vec3,
    north: Vec3,
    up: Vec3,
}

impl EnuFrame {
    pub fn new(origin: Geodetic) -> Self {
        let (phi, lam) = (origin.lat.to_radians(), origin.lon.to_radians());
        EnuFrame {
            origin,
            origin_ecef: origin.to_ecef(),
            east: Vec3::new(-lam.sin(), lam.cos(), 0.0),
            north: Vec3::new(-phi.sin() * lam.cos(), -phi.sin() * lam.sin(), phi.cos()),
            up: Vec3::new(phi.cos() * lam.cos(), phi.cos() * lam.sin(), phi.sin()),
        }
    }

    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    pub fn to_geodetic(&self, enu: Vec3) -> Geodetic {
        Geodetic::from_ecef(self.origin_ecef + self.east * enu.x + self.north * enu.y + self.up * enu.z)
    }

    pub fn to_enu(&self, g: Geodetic) -> Vec3 {
        let d = g.to_ecef() - self.origin_ecef;
        Vec3::new(d.dot(&self.east), d.dot(&self.north), d.dot(&self.up))
    }
}

/// Degrees to MISSION_ITEM_INT's 1e-7 degree integers.
pub fn deg_to_e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

pub fn e7_to_deg(v: i32) -> f64 {
    v as f64 * 1e-7
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_ecef_values() {
        let p = Geodetic::new(0.0, 0.0, 0.0).to_ecef();
        assert!((p.x - WGS84_A).abs() < 1e-9 && p.y.abs() < 1e-9 && p.z.abs() < 1e-9);
        // Polar radius b = 6356752.314245 m.
        let p = Geodetic::new(90.0, 0.0, 0.0).to_ecef();
        assert!((p.z - 6_356_752.314_245).abs() < 1e-6, "{}", p.z);
        // Meridian radius of curvature at the equator a(1 - e^2) = 6335439.327 m, so a
        // milli-degree of latitude there is 110.574 m north.
        let f = EnuFrame::new(Geodetic::new(0.0, 10.0, 0.0));
        let d = f.to_enu(Geodetic::new(1e-3, 10.0, 0.0));
        assert!((d.y - 6_335_439.327 * 1e-3f64.to_radians()).abs() < 1e-3, "{d:?}");
    }

    #[test]
    fn round_trip_under_a_millimetre_over_10_km() {
        for &(lat, lon) in &[(22.3149, 87.3105), (-35.363262, 149.165237), (64.0, -20.0), (0.0, 179.99)] {
            let f = EnuFrame::new(Geodetic::new(lat, lon, 50.0));
            for &p in &[
                Vec3::new(10_000.0, 0.0, 0.0),
                Vec3::new(-7000.0, 7000.0, 600.0),
                Vec3::new(3.0, -10_000.0, 100.0),
                Vec3::new(0.0, 0.0, 0.0),
            ] {
                let g = f.to_geodetic(p);
                let back = f.to_enu(g);
                assert!(back.metric_distance(&p) < 1e-3, "{p:?} -> {g:?} -> {back:?}");
                // And through MISSION_ITEM_INT's 1e-7 degree quantisation: about 1 cm.
                let q = Geodetic::new(e7_to_deg(deg_to_e7(g.lat)), e7_to_deg(deg_to_e7(g.lon)), g.alt);
                assert!(f.to_enu(q).metric_distance(&p) < 0.02);
            }
        }
    }
}
