//! `rendezvous upload PLAN.json --link URL [--vehicle ID]...`: upload each vehicle's
//! mission, read it back, verify; exit 0 only if every mission verified. The plan is
//! checked first ([`crate::mission::check`]): a bad item or a duplicate system id is exit
//! 2 and nothing is sent.

use super::InputError;
use super::link_args::{LinkArgs, runtime};
use crate::ids::SystemId;
use crate::mission::check::{MissionToCheck, check_missions};
use crate::plandoc::doc::PlanDoc;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The JSON plan (`rendezvous plan --json`).
    pub plan: PathBuf,
    #[command(flatten)]
    pub link: LinkArgs,
    /// Only these vehicles (plan UAV id or system id), repeatable; default all.
    #[arg(long = "vehicle")]
    pub vehicles: Vec<String>,
    /// Seconds to wait for each vehicle's first heartbeat.
    #[arg(long, default_value_t = 30.0)]
    pub wait: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let doc = PlanDoc::load(&args.plan)?;
    let mut jobs = Vec::new();
    for u in &doc.uavs {
        let wanted = args.vehicles.is_empty() || args.vehicles.iter().any(|v| *v == u.id || *v == u.sysid.to_string());
        if wanted {
            if u.mission_items.is_empty() {
                return Err(InputError::Plan {
                    path: args.plan.display().to_string(),
                    what: format!("UAV {} has no mission_items", u.id),
                }
                .into());
            }
            jobs.push((u.id.clone(), SystemId(u.sysid), u.mission_items.clone()));
        }
    }
    for v in &args.vehicles {
        if !doc.uavs.iter().any(|u| *v == u.id || *v == u.sysid.to_string()) {
            return Err(InputError::Plan {
                path: args.plan.display().to_string(),
                what: format!("no UAV `{v}` in the plan"),
            }
            .into());
        }
    }
    // Every item of every mission to send, and the system ids of the whole plan, before
    // any link is opened.
    let missions: Vec<MissionToCheck> = doc
        .uavs
        .iter()
        .map(|u| {
            let sent = jobs.iter().any(|(id, _, _)| *id == u.id);
            MissionToCheck { id: &u.id, sysid: u.sysid, items: if sent { &u.mission_items } else { &[] } }
        })
        .collect();
    if let Err(e) = check_missions(&missions) {
        let file = crate::input::display_name(&args.plan);
        let lines: Vec<String> = e.problems.iter().map(|p| format!("{file}: {p}")).collect();
        return Err(InputError::Checks { problems: lines }.into());
    }
    if !(args.wait.is_finite() && args.wait >= 0.0) {
        return Err(InputError::Seconds { flag: "wait", value: args.wait }.into());
    }
    let wait = Duration::from_secs_f64(args.wait);
    let rt = runtime()?;
    let results = rt.block_on(async {
        let gcs = args.link.open()?;
        let work = jobs.iter().map(|(_, s, items)| (*s, items.clone())).collect();
        Ok::<_, anyhow::Error>(gcs.upload_all(work, wait).await)
    })?;
    let mut failed = 0;
    for ((id, sys, _), (_, r)) in jobs.iter().zip(&results) {
        match r {
            Ok(rep) => println!(
                "{id} (system {sys}): {} items, {} retries, {:.2} s: verified{}",
                rep.items,
                rep.retries(),
                rep.elapsed.as_secs_f64(),
                match (rep.upload.ack_confirmed, rep.conservative_retry) {
                    (_, true) => " (after a second, conservative upload: the first read-back differed)",
                    (false, _) => " (final MISSION_ACK lost; the read-back matches)",
                    _ => "",
                }
            ),
            Err(e) => {
                failed += 1;
                println!("{id} (system {sys}): FAILED: {e}");
            }
        }
    }
    if failed > 0 {
        anyhow::bail!("{failed} of {} uploads failed", jobs.len());
    }
    Ok(())
}
