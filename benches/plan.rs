//! Planning speed: graph construction (with Qhull's share), k-best paths and the whole plan,
//! on the paper mission, the older 10/200 and 50/5000 fields, the dense fields of issue 13
//! (5 km x 5 km x 1.5 km, spheres of 18-130 m, clearance 10 m: 10/200, 20/1000, 50/5000;
//! the paper's guidance), and issue 23's generated `d200` and `d5000` fields
//! (`testkit::family_field`, seed 0, and `d5000` seed 1, which plans) with the default
//! guidance, k = 5. The k-best stage is
//! timed as the planner runs it: for autopilot guidance on the graph with the climb in its
//! weights (`WaypointGraph::with_climb_cost`), for the paper's on the graph filtered by its
//! slopes. The "whole plan" of the one-line summary is `plandoc::plan_scenario`, what
//! `rendezvous plan` runs (missions included); where it fails, the line says why and the
//! criterion groups bench only what succeeds.
//!
//! `cargo bench --bench plan` (criterion). Before the criterion runs it prints one line per
//! field from a single plan: graph ms (Delaunay ms, Qhull ms: 0 unless it was the fallback), k-best ms (distinct paths, no repair),
//! whole plan ms (graph, k-best with shortcut and repair, smoothing and rendezvous), sites,
//! nodes, median corners per path, and the median and worst smoothed / graph polyline ratio.

use criterion::{Criterion, criterion_group, criterion_main};
use rendezvous::geometry::ObstacleIndex;
use rendezvous::plan::flyable::envelope::SlopeLimits;
use rendezvous::plan::graph::{build_graph, timed};
use rendezvous::plan::search::kbest::distance_to_go;
use rendezvous::plan::search::kbest::{DistanceToGo, Rules, distance_to_go_with, distinct_paths};
use rendezvous::plan::{climb_weights, flyable_plan, waypoint_plan};
use rendezvous::plandoc::plan_scenario;
use rendezvous::scenario::Scenario;
use rendezvous::testkit::{DenseSpec, Family, FieldSpec, dense_scenario, family_field, random_scenario};
use std::hint::black_box;
use std::path::Path;

fn fields() -> Vec<(&'static str, Scenario)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let paper = Scenario::load(&root.join("missions/paper-3uav.toml")).expect("paper mission");
    let ten = random_scenario(10, FieldSpec { uavs: 10, obstacles: 200, size_m: 8000.0, ..FieldSpec::default() });
    let fifty = random_scenario(50, FieldSpec { uavs: 50, obstacles: 5000, size_m: 20000.0, ..FieldSpec::default() });
    vec![
        ("paper-3uav", paper),
        ("10uav-200obs", ten),
        ("50uav-5000obs", fifty),
        ("dense-10uav-200obs", dense_scenario(1, DenseSpec::issue(10, 200))),
        ("dense-20uav-1000obs", dense_scenario(1, DenseSpec::issue(20, 1000))),
        ("dense-50uav-5000obs", dense_scenario(1, DenseSpec::issue(50, 5000))),
        ("d200-0-autopilot", family_field(Family::D200, 0)),
        ("d5000-0-autopilot", family_field(Family::D5000, 0)),
        // Seed 0 does not plan yet (issue 23); seed 1 does: the whole plan's time is on it.
        ("d5000-1-autopilot", family_field(Family::D5000, 1)),
    ]
}

/// k-best alone: distinct paths of every UAV (no shortcut, no repair), as the planner
/// searches them: for autopilot guidance on one graph with the climb in its weights per
/// distinct pair of gradients (built here, part of the time), for the paper's on the graph
/// filtered by its slopes, each with its exact distance to go.
fn kbest(g: &rendezvous::plan::graph::WaypointGraph, s: &Scenario, k: usize) {
    let none = rustc_hash::FxHashSet::default();
    let mut cache: Vec<(SlopeLimits, Option<rendezvous::plan::graph::WaypointGraph>, DistanceToGo)> = Vec::new();
    for (u, &node) in s.uavs.iter().zip(&g.uav_nodes) {
        let weights = climb_weights(&u.aircraft);
        if weights.is_limited() {
            if !cache.iter().any(|(l, _, _)| *l == weights) {
                let w = g.with_climb_cost(weights);
                let d = distance_to_go(&w, g.target_node);
                cache.push((weights, Some(w), d));
            }
            let (_, w, dtg) = cache.iter().find(|(l, _, _)| *l == weights).unwrap();
            let all = |_: u32, _: u32| true;
            let rules = Rules { allowed: &all, forbidden: &none, penalty: None };
            let w = w.as_ref().unwrap();
            black_box(distinct_paths(w, dtg, node, g.target_node, k, s.planner.max_overlap, &rules));
            continue;
        }
        let slopes = SlopeLimits::of(&u.aircraft);
        let allowed = |a: u32, b: u32| slopes.allows(g.nodes[a as usize], g.nodes[b as usize]);
        if !cache.iter().any(|(l, _, _)| *l == slopes) {
            cache.push((slopes, None, distance_to_go_with(g, g.target_node, &allowed)));
        }
        let dtg = &cache.iter().find(|(l, _, _)| *l == slopes).unwrap().2;
        let rules = Rules { allowed: &allowed, forbidden: &none, penalty: None };
        black_box(distinct_paths(g, dtg, node, g.target_node, k, s.planner.max_overlap, &rules));
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bench(c: &mut Criterion) {
    for (name, s) in fields() {
        let obstacles = ObstacleIndex::new(s.obstacles.clone());
        let (g, graph_ms) = timed(|| build_graph(&s, &obstacles).expect("graph"));
        let ((), kbest_ms) = timed(|| kbest(&g, &s, 5));
        let (whole, whole_ms) = timed(|| plan_scenario(&s, 5));
        let plan = match whole {
            Ok(p) => p.plan,
            Err(e) => {
                println!(
                    "{name}: graph {graph_ms:.2} ms, k-best {kbest_ms:.2} ms, graph + k-best {:.2} ms; \
                     whole plan FAILS after {whole_ms:.0} ms: {}",
                    graph_ms + kbest_ms,
                    e.to_string().chars().take(300).collect::<String>()
                );
                let mut group = c.benchmark_group(name);
                group.sample_size(10);
                group.bench_function("graph", |b| b.iter(|| black_box(build_graph(&s, &obstacles).unwrap())));
                group.bench_function("kbest", |b| b.iter(|| kbest(&g, &s, 5)));
                group.finish();
                continue;
            }
        };
        let plan_ms = whole_ms;
        let wp = &plan.waypoints;
        let mut corners: Vec<f64> =
            wp.uavs.iter().flat_map(|u| &u.shortcuts).map(|p| (p.nodes.len() - 2) as f64).collect();
        let mut ratios: Vec<f64> = wp
            .uavs
            .iter()
            .zip(&plan.rendezvous.uavs)
            .flat_map(|(u, r)| u.candidates.iter().zip(&r.smoothed))
            .filter_map(|(p, sm)| sm.as_ref().ok().map(|sm| sm.length / p.length))
            .collect();
        let worst = ratios.iter().copied().fold(0.0, f64::max);
        println!(
            "{name}: graph {graph_ms:.2} ms (Delaunay {:.2} ms, Qhull {:.2} ms, {} points), k-best {kbest_ms:.2} ms, graph + k-best {:.2} ms, \
             whole plan {plan_ms:.2} ms; {} sites ({} surface), {} nodes, {} edges; corners per path (median) {}, \
             smoothed / polyline median {:.3} worst {:.3}",
            g.delaunay_ms,
            g.qhull_ms,
            g.stats.qhull_points,
            graph_ms + kbest_ms,
            g.stats.sites,
            g.stats.surface_sites,
            g.len(),
            g.edge_count(),
            median(&mut corners),
            median(&mut ratios),
            worst
        );
        let mut group = c.benchmark_group(name);
        if s.obstacles.len() > 1000 {
            group.sample_size(10);
        }
        group.bench_function("graph", |b| b.iter(|| black_box(build_graph(&s, &obstacles).unwrap())));
        group.bench_function("kbest", |b| b.iter(|| kbest(&g, &s, 5)));
        group.bench_function("waypoints", |b| b.iter(|| black_box(waypoint_plan(&s, 5).unwrap())));
        group.bench_function("plan", |b| b.iter(|| black_box(flyable_plan(&s, 5).unwrap())));
        group.bench_function("plan_scenario", |b| b.iter(|| black_box(plan_scenario(&s, 5).unwrap())));
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
