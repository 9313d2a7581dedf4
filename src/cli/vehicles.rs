//! `rendezvous vehicles --link URL [--wait S]`: list the vehicles heard on the links.

use super::InputError;
use super::link_args::{LinkArgs, runtime};
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub link: LinkArgs,
    /// Seconds to listen.
    #[arg(long, default_value_t = 3.0)]
    pub wait: f64,
    /// Print JSON (one object per vehicle) instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.wait.is_finite() && args.wait >= 0.0) {
        return Err(InputError::Seconds { flag: "wait", value: args.wait }.into());
    }
    let rt = runtime()?;
    let (states, now) = rt.block_on(async {
        let gcs = args.link.open()?;
        tokio::time::sleep(Duration::from_secs_f64(args.wait)).await;
        Ok::<_, anyhow::Error>((gcs.vehicle_states(), std::time::Instant::now()))
    })?;
    if args.json {
        for s in &states {
            println!("{}", serde_json::to_string(s)?);
        }
        return Ok(());
    }
    if states.is_empty() {
        println!("no vehicles heard on {}", args.link.links.join(", "));
        return Ok(());
    }
    println!(
        "{:>5} {:>4} {:>4} {:>4} {:>6} {:>5} {:>3} {:>24} {:>7} {:>6}  link",
        "sys", "comp", "type", "ap", "mode", "armed", "fix", "position", "batt_V", "stale"
    );
    for s in &states {
        let pos = match s.valid_position() {
            Some(p) => format!("{:.6},{:.6},{:.0}", p.lat_deg, p.lon_deg, p.alt_amsl_m),
            None => "-".into(),
        };
        let batt = s.battery.map_or("-".into(), |b| format!("{:.1}", b.voltage_v));
        let fix = s.gps_fix_type.map_or("-".into(), |f| f.to_string());
        println!(
            "{:>5} {:>4} {:>4} {:>4} {:>6} {:>5} {:>3} {:>24} {:>7} {:>6} {:>6.1}  {}",
            s.system.0,
            s.component.0,
            s.mav_type,
            s.autopilot,
            s.custom_mode,
            s.armed,
            fix,
            pos,
            batt,
            s.stale,
            s.heartbeat_age(now).as_secs_f64(),
            s.link
        );
    }
    for s in &states {
        if let Some(c) = &s.identity_conflict {
            println!(
                "system {}: IDENTITY CONFLICT: heard from {} (kept) and from {}: uploads and commands are refused \
                 until one is silent",
                s.system, c.kept, c.rival
            );
        }
        if s.invalid_samples > 0 {
            println!("system {}: {} telemetry samples out of physical range ignored", s.system, s.invalid_samples);
        }
    }
    Ok(())
}
