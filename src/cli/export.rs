//! `rendezvous export PLAN.json --format qgc|wpl|geojson|svg [--vehicle ID] --out FILE`.
//!
//! QGroundControl and WPL files hold one vehicle's mission: with several vehicles and no
//! `--vehicle`, one file per vehicle is written, named `FILE` with the vehicle id before
//! the extension (`out.plan` -> `out.uav1.plan`).

use crate::cli::InputError;
use crate::cli::write_file;
use crate::plandoc::doc::PlanDoc;
use crate::plandoc::export::{Format, render, select};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A JSON plan written by `rendezvous plan --json`.
    pub plan: PathBuf,
    #[arg(long, value_enum)]
    pub format: Format,
    /// Only this vehicle (its id in the plan).
    #[arg(long)]
    pub vehicle: Option<String>,
    #[arg(long)]
    pub out: PathBuf,
}

fn per_vehicle_path(out: &Path, id: &str) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let name = match out.extension() {
        Some(ext) => format!("{stem}.{id}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{id}"),
    };
    out.with_file_name(name)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let plan = PlanDoc::load(&args.plan)?;
    let uavs = select(&plan, args.vehicle.as_deref()).map_err(InputError::from)?;
    if uavs.is_empty() {
        return Err(InputError::Plan {
            path: args.plan.display().to_string(),
            what: "the plan has no vehicles".into(),
        }
        .into());
    }
    if args.format.single_vehicle() && uavs.len() > 1 {
        for u in &uavs {
            let path = per_vehicle_path(&args.out, &u.id);
            write_file(&path, &render(&plan, args.format, &[u]).map_err(InputError::from)?)?;
            println!("{}: {}", u.id, path.display());
        }
    } else {
        write_file(&args.out, &render(&plan, args.format, &uavs).map_err(InputError::from)?)?;
        println!("{}", args.out.display());
    }
    Ok(())
}
