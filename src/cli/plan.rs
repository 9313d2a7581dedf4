//! `rendezvous plan MISSION.toml [--k N] [--json OUT.json]`.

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
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.mission)?;
    println!("{}: {} UAVs, {} obstacles", scenario.name, scenario.uavs.len(), scenario.obstacles.len());
    Ok(())
}
