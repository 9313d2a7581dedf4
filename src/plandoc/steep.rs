//! Issue 23 item 6: what `guidance = "paper"` does, said aloud. The paper's point-mass model
//! climbs at any angle; an autopilot climbs at most `max_climb_mps` and sinks at most
//! `max_sink_mps`. A paper plan steeper than that gets one warning per UAV with its
//! steepest line or turn (autopilot plans are never steeper: their profile keeps the
//! gradients, and `validate` checks every line).

use crate::geometry::Segment;
use crate::plan::FlyablePlan;
use crate::scenario::Guidance;

/// Steepest climb and sink of `segments` as (rise over run) gradients, both positive.
fn steepest(segments: &[Segment]) -> (f64, f64) {
    let mut up: f64 = 0.0;
    let mut down: f64 = 0.0;
    for s in segments {
        match s {
            Segment::Line { start, end } => {
                let run = (end - start).xy().norm();
                let rise = end.z - start.z;
                let g = if run > 1e-9 {
                    rise.abs() / run
                } else if rise.abs() > 1e-9 {
                    f64::INFINITY
                } else {
                    0.0
                };
                if rise > 0.0 { up = up.max(g) } else { down = down.max(g) }
            }
            Segment::Arc { .. } => {
                // An arc in a plane inclined at theta climbs and sinks at up to tan(theta).
                if let Some(a) = s.as_arc() {
                    let h = a.axis.z.abs().clamp(0.0, 1.0);
                    let g = if h > 1e-12 { (1.0 - h * h).sqrt() / h } else { f64::INFINITY };
                    up = up.max(g);
                    down = down.max(g);
                    // A helix climbs or sinks along its turn.
                    if a.rise > 0.0 { up = up.max(a.gradient()) } else { down = down.max(-a.gradient()) }
                }
            }
        }
    }
    (up, down)
}

/// One warning per paper-guidance UAV whose flown path is steeper than its climb or sink
/// rate allows at its airspeed.
pub fn steep_paper_paths(plan: &FlyablePlan) -> Vec<String> {
    let mut out = Vec::new();
    for (u, r) in plan.planned.uavs.iter().zip(&plan.rendezvous.uavs) {
        let a = &u.aircraft;
        if a.guidance != Guidance::Paper {
            continue;
        }
        let v = r.airspeed_mps.max(f64::MIN_POSITIVE);
        let (up, down) = steepest(&r.final_path.segments);
        let limit = |rate: f64| (rate / v).clamp(0.0, 1.0);
        let angle = |g: f64| g.atan().to_degrees();
        let vertical = |g: f64| v * g.atan().sin();
        for (what, g, rate, key) in
            [("climb", up, a.max_climb_mps, "max_climb_mps"), ("sink", down, a.max_sink_mps, "max_sink_mps")]
        {
            let sin_limit = limit(rate);
            let g_limit = sin_limit / (1.0 - sin_limit * sin_limit).max(1e-12).sqrt();
            if g > g_limit * (1.0 + 1e-9) {
                out.push(format!(
                    "uav \"{}\" (guidance = \"paper\"): its path's steepest {what} is {:.1} deg (gradient {g:.3}, {:.1} m/s vertical at {v:.1} m/s), beyond its {key} {rate:.1} m/s ({:.1} deg): an autopilot cannot fly it (guidance = \"autopilot\" plans within it)",
                    u.id,
                    angle(g),
                    vertical(g),
                    angle(g_limit)
                ));
            }
        }
    }
    out
}
