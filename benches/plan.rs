//! Planning speed: graph construction (with Qhull's share) and k-best paths, separately, on
//! the paper mission, 10 UAVs / 200 obstacles, and 50 UAVs / 5000 obstacles (k = 5).
//!
//! `cargo bench --bench plan` (criterion). Before the criterion runs it prints one line per
//! field with the stage times of a single plan, Qhull's own time beside the graph time.

use criterion::{Criterion, criterion_group, criterion_main};
use rendezvous::geometry::ObstacleIndex;
use rendezvous::plan::graph::build_graph;
use rendezvous::plan::kbest::{distance_to_go, k_shortest_paths};
use rendezvous::plan::waypoint_plan;
use rendezvous::scenario::Scenario;
use rendezvous::testgen::{FieldSpec, random_scenario};
use std::hint::black_box;
use std::path::Path;

fn fields() -> Vec<(&'static str, Scenario)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let paper = Scenario::load(&root.join("missions/paper-3uav.toml")).expect("paper mission");
    let ten = random_scenario(10, FieldSpec { uavs: 10, obstacles: 200, size_m: 8000.0, ..FieldSpec::default() });
    let fifty = random_scenario(50, FieldSpec { uavs: 50, obstacles: 5000, size_m: 20000.0, ..FieldSpec::default() });
    vec![("paper-3uav", paper), ("10uav-200obs", ten), ("50uav-5000obs", fifty)]
}

fn bench(c: &mut Criterion) {
    for (name, s) in fields() {
        let plan = waypoint_plan(&s, 5).expect("plan");
        let t = plan.times;
        println!(
            "{name}: graph {:.2} ms (Qhull {:.2} ms, {} points), k-best {:.2} ms, total {:.2} ms; {} nodes, {} edges",
            t.graph_ms,
            t.qhull_ms,
            plan.graph.stats.qhull_points,
            t.kbest_ms,
            t.graph_ms + t.kbest_ms,
            plan.graph.len(),
            plan.graph.edge_count()
        );
        let mut group = c.benchmark_group(name);
        if s.obstacles.len() > 1000 {
            group.sample_size(10);
        }
        let obstacles = ObstacleIndex::new(s.obstacles.clone());
        group.bench_function("graph", |b| b.iter(|| black_box(build_graph(&s, &obstacles).unwrap())));
        let g = &plan.graph;
        group.bench_function("kbest", |b| {
            b.iter(|| {
                let dtg = distance_to_go(g, g.target_node);
                for &u in &g.uav_nodes {
                    black_box(k_shortest_paths(g, &dtg, u, g.target_node, 5));
                }
            })
        });
        group.bench_function("all", |b| b.iter(|| black_box(waypoint_plan(&s, 5).unwrap())));
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
