//! Speed of the ArduPlane flight model (`plan::apmodel`) on a 7.2 km rendezvous-like
//! path at 22 m/s: straights, discretised arcs of 150-250 m (20-30 m chords), a 60 deg
//! corner, a climb and a descent (~330 s of flight, 16 500 steps of 0.02 s).
//!
//! `cargo bench --bench autopilot_model`. Target: under ~5 ms per simulated mission (at the
//! autopilot's 0.02 s control step ~8 ms; at 0.05 s, which changes no completion by more than
//! one 0.1 s navigation tick, ~3 ms).

use criterion::{Criterion, criterion_group, criterion_main};
use rendezvous::geometry::Vec3;
use rendezvous::plan::apmodel::{AutopilotParams, StartState, simulate, steady_circle_radius};
use std::f64::consts::PI;
use std::hint::black_box;

fn arc(wps: &mut Vec<Vec3>, radius: f64, deg: f64, left: bool, chord: f64) {
    let n = wps.len();
    let (a, b) = (wps[n - 2], wps[n - 1]);
    let hd = (b.y - a.y).atan2(b.x - a.x);
    let s = if left { 1.0 } else { -1.0 };
    let c = Vec3::new(b.x - s * radius * hd.sin(), b.y + s * radius * hd.cos(), b.z);
    let a0 = (b.y - c.y).atan2(b.x - c.x);
    let k = ((deg.to_radians() * radius / chord).round() as usize).max(2);
    for i in 1..=k {
        let t = a0 + s * deg.to_radians() * i as f64 / k as f64;
        wps.push(Vec3::new(c.x + radius * t.cos(), c.y + radius * t.sin(), b.z));
    }
}

fn go(wps: &mut Vec<Vec3>, d: f64, turn_deg: f64, dz: f64) {
    let n = wps.len();
    let (a, b) = (wps[n - 2], wps[n - 1]);
    let hd = (b.y - a.y).atan2(b.x - a.x) + turn_deg.to_radians();
    wps.push(Vec3::new(b.x + d * hd.cos(), b.y + d * hd.sin(), b.z + dz));
}

fn mission() -> Vec<Vec3> {
    let mut w = vec![Vec3::new(0.0, 0.0, 100.0), Vec3::new(800.0, 0.0, 100.0)];
    arc(&mut w, 200.0, 90.0, true, 20.0);
    go(&mut w, 600.0, 0.0, 0.0);
    go(&mut w, 1000.0, 0.0, 60.0);
    arc(&mut w, 150.0, 120.0, false, 20.0);
    go(&mut w, 900.0, 0.0, 0.0);
    go(&mut w, 700.0, 60.0, -50.0);
    arc(&mut w, 250.0, 75.0, true, 30.0);
    go(&mut w, 1000.0, 0.0, -10.0);
    arc(&mut w, 200.0, 90.0, false, 20.0);
    go(&mut w, 700.0, 0.0, 0.0);
    w
}

fn bench(c: &mut Criterion) {
    let wps = mission();
    let p = AutopilotParams::default();
    let start = StartState { position: Vec3::new(-600.0, 0.0, 100.0), heading_rad: PI / 2.0, eas: 22.0 };
    let t = simulate(&wps, &[0.0], &p, start, Vec3::zeros(), 0.02).expect("flies");
    let planned: f64 = std::iter::once(start.position)
        .chain(wps.iter().copied())
        .collect::<Vec<_>>()
        .windows(2)
        .map(|w| w[0].metric_distance(&w[1]))
        .sum();
    println!(
        "mission: {} waypoints, {planned:.0} m planned, flown {:.0} m in {:.1} s ({} steps)",
        wps.len(),
        t.length_m,
        t.duration_s,
        t.samples.len() - 1
    );
    let mut g = c.benchmark_group("autopilot_model");
    g.bench_function("simulate_7km_22mps", |b| {
        b.iter(|| black_box(simulate(black_box(&wps), &[0.0], &p, start, Vec3::zeros(), 0.02)))
    });
    // the model is insensitive to the step up to the 0.1 s navigation period: at 0.05 s every
    // waypoint completes within one navigation tick of the 0.02 s run
    let coarse = simulate(&wps, &[0.0], &p, start, Vec3::zeros(), 0.05).expect("flies");
    let worst = t.waypoints.iter().zip(&coarse.waypoints).map(|(a, b)| (a.t - b.t).abs()).fold(0.0, f64::max);
    println!(
        "dt 0.05 s: duration {:.2} s (0.02 s: {:.2} s), waypoints within {worst:.2} s",
        coarse.duration_s, t.duration_s
    );
    g.bench_function("simulate_7km_22mps_dt0.05", |b| {
        b.iter(|| black_box(simulate(black_box(&wps), &[0.0], &p, start, Vec3::zeros(), 0.05)))
    });
    g.bench_function("steady_circle_radius_150m_20m", |b| {
        b.iter(|| black_box(steady_circle_radius(150.0, 20.0, 22.0, 0.0, &p)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
