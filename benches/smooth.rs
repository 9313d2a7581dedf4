//! Smoothing and rendezvous speed on the paper mission (3 UAVs, k = 5, 27 obstacles).
//!
//! `cargo bench --bench smooth`. The waypoint stage runs once outside the timing; the
//! benches time (1) smoothing every candidate of every UAV, clearance checks included,
//! and (2) the whole rendezvous (smoothing, then exact length matching, in both modes).

use criterion::{Criterion, criterion_group, criterion_main};
use rendezvous::plan::flyable::fit::smooth_path;
use rendezvous::plan::rendezvous::match_lengths;
use rendezvous::plan::{rendezvous_input, waypoint_plan};
use rendezvous::scenario::{RendezvousMode, Scenario};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let s = Scenario::load(&root.join("missions/paper-3uav.toml")).expect("paper mission");
    let plan = waypoint_plan(&s, 5).expect("plan");
    let input = rendezvous_input(&s, &plan);
    let corners: usize = input.iter().flat_map(|u| &u.candidates).map(|w| w.len().saturating_sub(1)).sum();
    println!("paper-3uav: {} candidates, {corners} corners", input.iter().map(|u| u.candidates.len()).sum::<usize>());
    let mut g = c.benchmark_group("paper-3uav");
    g.bench_function("smooth_all_candidates", |b| {
        b.iter(|| {
            for u in &input {
                for w in &u.candidates {
                    let _ = black_box(smooth_path(w, u.course, &u.aircraft, &plan.obstacles, &s.bounds));
                }
            }
        })
    });
    g.bench_function("rendezvous_equal_length", |b| {
        b.iter(|| black_box(match_lengths(&input, RendezvousMode::EqualLength, &plan.obstacles, &s.bounds)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
