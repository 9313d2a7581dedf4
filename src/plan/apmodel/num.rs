//! ArduPilot's own small numeric helpers (`constrain_float`, `wrap_PI`), kept as it
//! writes them so the model decides as it does.

use std::f64::consts::PI;

pub(super) fn clamp(v: f64, lo: f64, hi: f64) -> f64 {
    if v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

pub(super) fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}
