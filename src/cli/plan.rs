//! `rendezvous plan MISSION.toml [--k N] [--json OUT.json] [--svg OUT.svg]`.

use super::write_file;
use crate::plandoc::report::{mission_report, rendezvous_report, report};
use crate::plandoc::{Planned, UavPlan, plan_scenario, resolve_k};
use crate::scenario::Scenario;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// Candidate paths per UAV (overrides the file's `k`).
    #[arg(long)]
    pub k: Option<usize>,
    /// Write the JSON plan here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a picture of the plan (SVG) here.
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.mission)?;
    let k = resolve_k(args.k, &scenario).map_err(super::InputError::from)?;
    let Planned { plan, doc, missions } = plan_scenario(&scenario, k)?;
    print!("{}", report(&scenario, &plan.waypoints));
    print!("{}", rendezvous_report(&scenario, &plan));
    print!("{}", mission_report(&scenario, &missions, doc.lower_bound_s));
    for w in &doc.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&doc)? + "\n";
        write_file(path, &text)?;
        println!("plan written to {}", path.display());
    }
    if let Some(path) = &args.svg {
        let uavs: Vec<&UavPlan> = doc.uavs.iter().collect();
        write_file(path, &crate::plandoc::export::svg::render(&doc, &uavs))?;
        println!("picture written to {}", path.display());
    }
    Ok(())
}
