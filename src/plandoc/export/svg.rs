//! A picture of the plan, hand-written SVG: the top view (obstacles, candidate paths
//! faint, chosen paths bold, one colour per UAV, the target) and beside it altitude against
//! distance flown, with a legend and a scale bar; in the top view's corner a close-up of the
//! arrival (the ring or the stack and every UAV's arrival point).

use crate::geometry::{Obstacle, Path, Vec3};
use crate::plandoc::doc::{ArrivalDoc, PlanDoc, UavPlan};
use crate::scenario::ArrivalGeometry;
use std::fmt::Write as _;

const PANEL: f64 = 560.0;
const MARGIN: f64 = 50.0;
const WIDTH: f64 = 2.0 * PANEL + 3.0 * MARGIN + 260.0;
const HEIGHT: f64 = PANEL + 2.0 * MARGIN;
const DRAW_TOLERANCE_M: f64 = 1.0;
const COLOURS: [&str; 10] =
    ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f"];

fn colour(i: usize) -> &'static str {
    COLOURS[i % COLOURS.len()]
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A round length near `x` (1, 2 or 5 times a power of ten).
fn nice(x: f64) -> f64 {
    let p = 10f64.powf(x.log10().floor());
    let m = x / p;
    p * if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    }
}

pub fn render(plan: &PlanDoc, uavs: &[&UavPlan]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let title = match plan.arrival_time_s {
        Some(t) => format!("{}: common arrival {:.1} s after start", plan.mission, t),
        None => plan.mission.clone(),
    };
    let _ = writeln!(s, r#"<text x="{MARGIN}" y="24" font-size="16" font-weight="bold">{}</text>"#, esc(&title));
    top_view(&mut s, plan, uavs);
    let x0 = 2.0 * MARGIN + PANEL;
    profile(&mut s, plan, uavs, x0);
    legend(&mut s, uavs, x0 + PANEL + MARGIN);
    s.push_str("</svg>\n");
    s
}

fn polyline(pts: &[Vec3], f: &dyn Fn(Vec3) -> (f64, f64)) -> String {
    pts.iter().map(|&p| f(p)).map(|(x, y)| format!("{x:.1},{y:.1}")).collect::<Vec<_>>().join(" ")
}

/// The top view: the box, obstacles, candidates faint, chosen paths bold, the target and
/// a scale bar.
fn top_view(s: &mut String, plan: &PlanDoc, uavs: &[&UavPlan]) {
    let (lo, hi) = (plan.bounds.min, plan.bounds.max);
    let span = (hi.x - lo.x).max(hi.y - lo.y);
    let scale = PANEL / span;
    let tx = |p: Vec3| (MARGIN + (p.x - lo.x) * scale, MARGIN + PANEL - (p.y - lo.y) * scale);
    // Top view frame.
    let (bx0, by0) = tx(lo);
    let (bx1, by1) = tx(hi);
    let _ = writeln!(
        s,
        r##"<rect x="{bx0:.1}" y="{by1:.1}" width="{:.1}" height="{:.1}" fill="#fafafa" stroke="#999"/>"##,
        bx1 - bx0,
        by0 - by1
    );
    let _ = writeln!(s, r#"<text x="{MARGIN}" y="{:.1}">top view (x east, y north)</text>"#, MARGIN - 8.0);
    for o in &plan.obstacles {
        let (c, r, fill) = match *o {
            Obstacle::Sphere { center, radius } => (center, radius, "#b0b0b0"),
            Obstacle::Cylinder { cx, cy, radius, .. } => (Vec3::new(cx, cy, 0.0), radius, "#707070"),
        };
        let (x, y) = tx(c);
        let _ = writeln!(
            s,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="{:.2}" fill="{fill}" fill-opacity="0.8"/>"#,
            (r * scale).max(1.0)
        );
    }
    for (i, u) in uavs.iter().enumerate() {
        for c in &u.candidates {
            let pts = if c.segments.is_empty() {
                c.waypoints.clone()
            } else {
                Path::new(c.segments.clone()).sample_chord(DRAW_TOLERANCE_M)
            };
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1" stroke-opacity="0.25"/>"#,
                polyline(&pts, &tx),
                colour(i)
            );
        }
    }
    for (i, u) in uavs.iter().enumerate() {
        let pts = Path::new(u.segments.clone()).sample_chord(DRAW_TOLERANCE_M);
        if pts.len() >= 2 {
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2.5"/>"#,
                polyline(&pts, &tx),
                colour(i)
            );
            let (x, y) = tx(pts[0]);
            let _ = writeln!(s, r#"<circle cx="{x:.1}" cy="{y:.1}" r="5" fill="{}"/>"#, colour(i));
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" fill="{}">{}</text>"#,
                x + 7.0,
                y - 7.0,
                colour(i),
                esc(&u.id)
            );
        }
    }
    let (x, y) = tx(plan.target);
    let star: Vec<String> = (0..10)
        .map(|k| {
            let a = std::f64::consts::PI * k as f64 / 5.0 - std::f64::consts::FRAC_PI_2;
            let r = if k % 2 == 0 { 10.0 } else { 4.0 };
            format!("{:.1},{:.1}", x + r * a.cos(), y + r * a.sin())
        })
        .collect();
    let _ = writeln!(s, r#"<polygon points="{}" fill="gold" stroke="black"/>"#, star.join(" "));
    if let Some(a) = &plan.arrival {
        arrival_marks(s, plan, a, &tx, scale);
        arrival_inset(s, plan, uavs, a);
    }
    // Scale bar.
    let bar = nice(span / 5.0);
    let (sx, sy) = (MARGIN + 10.0, MARGIN + PANEL - 12.0);
    let _ = writeln!(
        s,
        r#"<line x1="{sx:.1}" y1="{sy:.1}" x2="{:.1}" y2="{sy:.1}" stroke="black" stroke-width="3"/>"#,
        sx + bar * scale
    );
    let _ = writeln!(s, r#"<text x="{sx:.1}" y="{:.1}">{} m</text>"#, sy - 6.0, bar);
}

/// The ring (dashed, round the target) and each UAV's arrival point (a ring of its colour)
/// on the top view.
fn arrival_marks(s: &mut String, plan: &PlanDoc, a: &ArrivalDoc, tx: &dyn Fn(Vec3) -> (f64, f64), scale: f64) {
    let (x, y) = tx(plan.target);
    if let Some(r) = a.ring_radius_m {
        let _ = writeln!(
            s,
            r##"<circle cx="{x:.1}" cy="{y:.1}" r="{:.1}" fill="none" stroke="#333" stroke-dasharray="3,2"/>"##,
            (r * scale).max(3.0)
        );
    }
    for (i, p) in a.points.iter().enumerate() {
        let (px, py) = tx(*p);
        let _ = writeln!(s, r#"<circle cx="{px:.1}" cy="{py:.1}" r="3" fill="white" stroke="{}"/>"#, colour(i));
    }
}

/// Side of the arrival inset, pixels, in the top view's upper-left corner.
const INSET: f64 = 170.0;

/// A close-up of the arrival in the top view's corner: the ring (or the stack's point),
/// every UAV's arrival point with its height and the last of its path, and the geometry.
fn arrival_inset(s: &mut String, plan: &PlanDoc, uavs: &[&UavPlan], a: &ArrivalDoc) {
    let t = plan.target;
    let reach = a.points.iter().map(|p| (p - t).xy().norm()).fold(a.ring_radius_m.unwrap_or(0.0), f64::max);
    let half = (reach * 2.5).max(4.0 * a.separation_m);
    let k = INSET / (2.0 * half);
    let (ox, oy) = (MARGIN + 6.0, MARGIN + 6.0);
    let tx = |p: Vec3| (ox + INSET / 2.0 + (p.x - t.x) * k, oy + INSET / 2.0 - (p.y - t.y) * k);
    let _ =
        writeln!(s, r##"<rect x="{ox:.1}" y="{oy:.1}" width="{INSET}" height="{INSET}" fill="white" stroke="#333"/>"##);
    let inside = |p: Vec3| (p.x - t.x).abs() <= half && (p.y - t.y).abs() <= half;
    for (i, u) in uavs.iter().enumerate() {
        // Long lines are sampled too, so the part of each inside the close-up is drawn.
        let step = half / 25.0;
        let mut pts: Vec<Vec3> = Vec::new();
        for w in Path::new(u.segments.clone()).sample_chord(DRAW_TOLERANCE_M).windows(2) {
            let n = ((w[1] - w[0]).norm() / step).ceil().max(1.0) as usize;
            pts.extend((0..n).map(|j| w[0].lerp(&w[1], j as f64 / n as f64)).filter(|p| inside(*p)));
        }
        if let Some(&end) = u.segments.last().map(|g| g.end()).as_ref().filter(|p| inside(**p)) {
            pts.push(end);
        }
        if pts.len() >= 2 {
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.5"/>"#,
                polyline(&pts, &tx),
                colour(i)
            );
        }
    }
    let (cx, cy) = tx(t);
    if let Some(r) = a.ring_radius_m {
        let _ = writeln!(
            s,
            r##"<circle cx="{cx:.1}" cy="{cy:.1}" r="{:.1}" fill="none" stroke="#333" stroke-dasharray="4,3"/>"##,
            r * k
        );
    }
    let _ = writeln!(s, r#"<circle cx="{cx:.1}" cy="{cy:.1}" r="3" fill="gold" stroke="black"/>"#);
    for (i, p) in a.points.iter().enumerate() {
        let (px, py) = tx(*p);
        let _ = writeln!(s, r#"<circle cx="{px:.1}" cy="{py:.1}" r="4" fill="{}" stroke="black"/>"#, colour(i));
        if a.ring_radius_m.is_none() {
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" font-size="10" fill="{}">{:.0} m</text>"#,
                px + 8.0,
                py - 4.0 + 11.0 * i as f64,
                colour(i),
                p.z
            );
        }
    }
    let what = match (a.geometry, a.ring_radius_m) {
        (ArrivalGeometry::Ring, Some(r)) if a.ring_levels_m.len() > 1 => {
            format!("ring r {r:.0} m in {} tiers, {} m apart", a.ring_levels_m.len(), a.separation_m)
        }
        (ArrivalGeometry::Ring, Some(r)) => format!("ring r {r:.0} m, {} m apart", a.separation_m),
        (ArrivalGeometry::Stack, _) => format!("stack, {} m apart in height", a.vertical_separation_m),
        _ => "one point".to_string(),
    };
    let _ =
        writeln!(s, r#"<text x="{:.1}" y="{:.1}" font-size="11">arrival: {}</text>"#, ox + 4.0, oy + 13.0, esc(&what));
}

/// Altitude against distance flown, beside the top view at `x0`.
fn profile(s: &mut String, plan: &PlanDoc, uavs: &[&UavPlan], x0: f64) {
    let (lo, hi) = (plan.bounds.min, plan.bounds.max);
    // Altitude against distance flown.
    let max_len = uavs.iter().map(|u| Path::new(u.segments.clone()).length()).fold(1.0, f64::max);
    let (zlo, zhi) = (lo.z, hi.z);
    let px = |d: f64| x0 + d / max_len * PANEL;
    let pz = |z: f64| MARGIN + PANEL - (z - zlo) / (zhi - zlo) * PANEL;
    let _ = writeln!(
        s,
        r##"<rect x="{x0:.1}" y="{MARGIN}" width="{PANEL}" height="{PANEL}" fill="#fafafa" stroke="#999"/>"##
    );
    let _ = writeln!(
        s,
        r#"<text x="{x0:.1}" y="{:.1}">altitude above origin (m) against distance flown (m)</text>"#,
        MARGIN - 8.0
    );
    let dstep = nice(max_len / 6.0);
    let mut d = 0.0;
    while d <= max_len + 1e-9 {
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#ddd"/>"##,
            px(d),
            MARGIN,
            px(d),
            MARGIN + PANEL
        );
        let _ =
            writeln!(s, r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{d}</text>"#, px(d), MARGIN + PANEL + 16.0);
        d += dstep;
    }
    let zstep = nice((zhi - zlo) / 6.0);
    let mut z = (zlo / zstep).ceil() * zstep;
    while z <= zhi + 1e-9 {
        let _ = writeln!(
            s,
            r##"<line x1="{x0:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#ddd"/>"##,
            pz(z),
            x0 + PANEL,
            pz(z)
        );
        let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{z}</text>"#, x0 - 4.0, pz(z) + 4.0);
        z += zstep;
    }
    for (i, u) in uavs.iter().enumerate() {
        let path = Path::new(u.segments.clone());
        let pts = path.sample_chord(DRAW_TOLERANCE_M);
        let mut acc = 0.0;
        let mut coords = Vec::with_capacity(pts.len());
        for (k, p) in pts.iter().enumerate() {
            if k > 0 {
                acc += p.metric_distance(&pts[k - 1]);
            }
            coords.push(format!("{:.1},{:.1}", px(acc), pz(p.z)));
        }
        let _ = writeln!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2"/>"#,
            coords.join(" "),
            colour(i)
        );
    }
}

/// One line per UAV (its path, length and envelope), then the symbols, at `lx`.
fn legend(s: &mut String, uavs: &[&UavPlan], lx: f64) {
    // Legend.
    let _ = writeln!(s, r#"<text x="{lx:.1}" y="{:.1}" font-weight="bold">legend</text>"#, MARGIN + 10.0);
    for (i, u) in uavs.iter().enumerate() {
        let y = MARGIN + 30.0 + 20.0 * i as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{lx:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{}" stroke-width="3"/>"#,
            lx + 24.0,
            colour(i)
        );
        let mut label = match (u.chosen_rank, u.final_length_m) {
            (Some(r), Some(l)) => format!("{} (path {r}, {l:.0} m)", u.id),
            _ => u.id.clone(),
        };
        // The envelope it was planned in: level turns and climb limits for an autopilot.
        if let Some(e) = &u.envelope {
            match (e.turn_radius_m, e.climb_gradient, e.sink_gradient) {
                (Some(r), Some(c), Some(d)) => {
                    let _ = write!(label, ", level turns {r:.0} m, climb {:.1}% / sink {:.1}%", 100.0 * c, 100.0 * d);
                }
                _ => label.push_str(", inclined-plane turns"),
            }
        }
        let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}">{}</text>"#, lx + 30.0, y + 4.0, esc(&label));
    }
    let y = MARGIN + 40.0 + 20.0 * uavs.len() as f64;
    let _ = writeln!(
        s,
        r##"<line x1="{lx:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#444" stroke-opacity="0.3"/><text x="{:.1}" y="{:.1}">candidate paths</text>"##,
        lx + 24.0,
        lx + 30.0,
        y + 4.0
    );
    let _ = writeln!(
        s,
        r##"<circle cx="{:.1}" cy="{:.1}" r="6" fill="#b0b0b0"/><text x="{:.1}" y="{:.1}">obstacle</text>"##,
        lx + 12.0,
        y + 20.0,
        lx + 30.0,
        y + 24.0
    );
    let _ = writeln!(
        s,
        r##"<circle cx="{:.1}" cy="{:.1}" r="6" fill="#707070"/><text x="{:.1}" y="{:.1}">building</text>"##,
        lx + 12.0,
        y + 40.0,
        lx + 30.0,
        y + 44.0
    );
    let _ = writeln!(
        s,
        r#"<circle cx="{:.1}" cy="{:.1}" r="6" fill="gold" stroke="black"/><text x="{:.1}" y="{:.1}">target</text>"#,
        lx + 12.0,
        y + 60.0,
        lx + 30.0,
        y + 64.0
    );
}
