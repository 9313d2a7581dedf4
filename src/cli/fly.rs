//! `rendezvous fly MISSION.toml --link URL...`: the whole mission as one command.
//!
//! Waits for the mission's UAVs on the links, holds them in LOITER, plans from where each
//! will be on its loiter circle, uploads and verifies every mission, starts them at one
//! moment, follows them (a live table on a terminal, log lines otherwise) and reports each
//! UAV's arrival, the spread and the plan.

use crate::cli::InputError;
use crate::cli::link_args::{LinkArgs, runtime};
use crate::cli::write_file;
use crate::flight::run::{FlyError, FlyEvent, FlyOptions, FlyReport, UavProgress, fly};
use crate::link::{Gcs, LinkUrl};
use crate::plandoc::export::svg;
use crate::plandoc::resolve_k;
use crate::scenario::Scenario;
use anyhow::Context;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Mission file (TOML).
    pub mission: PathBuf,
    #[command(flatten)]
    pub link: LinkArgs,
    /// Seconds to wait for every UAV's heartbeat and GPS fix.
    #[arg(long, default_value_t = 60.0)]
    pub wait: f64,
    /// Wall seconds from planning to the common start (the aircraft loiter meanwhile).
    #[arg(long, default_value_t = 4.0)]
    pub lead: f64,
    /// Candidate paths per UAV (overrides the file's `k`).
    #[arg(long)]
    pub k: Option<usize>,
    /// Write the flown plan (JSON) here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a picture of the flown plan (SVG) here.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Write the arrival report (JSON) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Fly open loop: no in-flight airspeed commands towards the common time (to compare).
    #[arg(long)]
    pub no_control: bool,
    /// Give up on an aircraft that has not passed the target this many seconds (vehicle
    /// time) after the common time; `fly` then exits 1 naming it.
    #[arg(long, value_name = "SECONDS", default_value_t = 60.0)]
    pub late_after: f64,
    /// Test aid: send UAV ID's start command SECONDS (vehicle time) late, e.g. `uav2=4`,
    /// to see arrival control absorb a late start. Repeatable.
    #[arg(long, value_name = "ID=SECONDS")]
    pub start_delay: Vec<String>,
    /// Test aid: count the plans of the first N tries as failed, to see `fly` plan again
    /// with the aircraft loitering.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub fail_first_plans: usize,
    /// What every aircraft is commanded when the start fails for one of them (others may be
    /// flying the new mission): RTL or LOITER, each confirmed by its ACK and its mode
    #[arg(long, value_enum, default_value = "rtl")]
    pub on_abort: crate::flight::OnAbort,
}

fn start_delays(args: &[String], scenario: &Scenario) -> Result<Vec<(String, f64)>, InputError> {
    args.iter()
        .map(|a| {
            let (id, secs) = a
                .split_once('=')
                .ok_or_else(|| InputError::StartDelay { arg: a.clone(), reason: "expected ID=SECONDS, e.g. uav2=4" })?;
            if scenario.uav(id).is_none() {
                return Err(InputError::StartDelayUav { arg: a.clone(), id: id.to_string() });
            }
            match secs.trim().parse::<f64>() {
                Ok(x) if x.is_finite() && x >= 0.0 => Ok((id.to_string(), x)),
                _ => Err(InputError::StartDelay { arg: a.clone(), reason: "SECONDS must be a non-negative number" }),
            }
        })
        .collect()
}

fn secs(x: f64, what: &'static str) -> anyhow::Result<Duration> {
    if x.is_finite() && x >= 0.0 {
        Ok(Duration::from_secs_f64(x))
    } else {
        Err(InputError::Seconds { flag: what, value: x }.into())
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.mission)?;
    let k = resolve_k(args.k, &scenario).map_err(InputError::from)?;
    let links = args.link.resolve()?;
    let opts = FlyOptions {
        wait: secs(args.wait, "wait")?,
        lead: secs(args.lead, "lead")?,
        k,
        control: !args.no_control,
        late_after_s: secs(args.late_after, "late-after")?.as_secs_f64(),
        start_delays: start_delays(&args.start_delay, &scenario)?,
        fail_first_plans: args.fail_first_plans,
        on_abort: args.on_abort,
        ..FlyOptions::default()
    };
    let rt = runtime().context("starting the async runtime")?;
    let report = rt.block_on(async {
        let mut identity = args.link.identity();
        // The start is one command per vehicle and its timing is the rendezvous: re-send on
        // the measured round trip, not after a fixed execution allowance.
        identity.timing.command_min_timeout = crate::flight::COMMAND_MIN_TIMEOUT;
        let mut gcs = Gcs::new(identity);
        for (url, link_opts) in links {
            // Bind udpin sockets and tcpin listeners here, so that port 0 works and the
            // real port is printed.
            match &url {
                LinkUrl::UdpIn { addr } => {
                    let sock = tokio::net::UdpSocket::bind(addr).await.with_context(|| format!("binding {url}"))?;
                    let local = sock.local_addr()?;
                    gcs.open_udp_socket(sock, link_opts)?;
                    println!("listening on udpin:{local}");
                }
                LinkUrl::TcpIn { addr } => {
                    let listener =
                        tokio::net::TcpListener::bind(addr).await.with_context(|| format!("binding {url}"))?;
                    let local = listener.local_addr()?;
                    gcs.open_tcp_listener(listener, link_opts)?;
                    println!("listening on tcpin:{local}");
                }
                _ => {
                    println!("link {url}");
                    gcs.open(url, link_opts);
                }
            }
        }
        let _ = std::io::stdout().flush();
        let mut display = LiveTable::new();
        let flight = fly(&gcs, &scenario, &opts, |e| display.show(e));
        tokio::select! {
            r = flight => r.map_err(anyhow::Error::from),
            s = crate::server::shutdown_signal() => Err(anyhow::anyhow!("interrupted by {s}; the aircraft keep flying their missions")),
        }
    });
    // A flight some aircraft did not finish still has a plan and arrivals to write.
    let (report, failure) = match report {
        Ok(r) => (r, None),
        Err(e) => match e.downcast_ref::<FlyError>().and_then(FlyError::report).cloned() {
            Some(r) => (r, Some(e)),
            None => return Err(e),
        },
    };
    print_report(&report);
    if let Some(p) = &args.json {
        write_file(p, &(serde_json::to_string_pretty(&report.plan)? + "\n"))?;
        println!("plan written to {}", p.display());
    }
    if let Some(p) = &args.svg {
        let uavs: Vec<_> = report.plan.uavs.iter().collect();
        write_file(p, &svg::render(&report.plan, &uavs))?;
        println!("picture written to {}", p.display());
    }
    if let Some(p) = &args.report {
        let mut r = serde_json::to_value(&report)?;
        if let Some(o) = r.as_object_mut() {
            o.remove("plan");
        }
        write_file(p, &(serde_json::to_string_pretty(&r)? + "\n"))?;
    }
    failure.map_or(Ok(()), Err)
}

fn print_report(r: &FlyReport) {
    println!("\narrivals at the target (vehicle clock, seconds after the common start)");
    println!(
        "  {:<10} {:>10} {:>10} {:>10} {:>8} {:>9} {:>9} {:>12}",
        "UAV", "arrived", "target", "error", "retries", "upload s", "commands", "wind e/n"
    );
    for u in &r.uavs {
        let (retries, up) = u.upload.as_ref().map_or((0, 0.0), |x| (x.retries(), x.elapsed.as_secs_f64()));
        let wind = u.wind_mps.map_or("-".to_string(), |w| format!("{:+.1}/{:+.1}", w[0], w[1]));
        match u.arrival_s {
            Some(t) => println!(
                "  {:<10} {:>10.3} {:>10.3} {:>+10.3} {:>8} {:>9.3} {:>9} {:>12}",
                u.id,
                t,
                r.target_arrival_s,
                t - r.target_arrival_s,
                retries,
                up,
                u.commanded_airspeeds.len(),
                wind
            ),
            None => println!("  {:<10} {:>10} {:>10.3}", u.id, "-", r.target_arrival_s),
        }
    }
    for e in &r.control_events {
        println!("  t+{:.1} s: {}", e.at_s, e.message);
    }
    if let Some(s) = r.spread_s {
        println!(
            "spread of arrivals: {s:.3} s; planned arrival {:.3} s after the start{}",
            r.planned_arrival_s,
            if r.control { ", airspeed control on" } else { ", airspeed control off" }
        );
    }
    if let Some(s) = &r.separation {
        println!(
            "smallest separation measured: {:.1} m ({:.1} m in height) between {} and {} at {:.1} s after the start",
            s.min_m, s.vertical_m, s.uavs[0], s.uavs[1], s.time_s
        );
    }
}

/// A live table on a terminal, plain log lines otherwise.
struct LiveTable {
    tty: bool,
    drawn: usize,
    last_log: Option<std::time::Instant>,
}

impl LiveTable {
    fn new() -> Self {
        LiveTable { tty: std::io::stdout().is_terminal(), drawn: 0, last_log: None }
    }

    fn show(&mut self, e: FlyEvent) {
        let mut out = std::io::stdout().lock();
        match e {
            FlyEvent::Info(m) => {
                self.drawn = 0;
                let _ = writeln!(out, "{m}");
            }
            FlyEvent::Uploaded(id, Ok(r)) => {
                self.drawn = 0;
                let _ = writeln!(
                    out,
                    "{id}: {} items uploaded and verified, {} retries, {:.3} s",
                    r.items,
                    r.retries(),
                    r.elapsed.as_secs_f64()
                );
            }
            FlyEvent::Uploaded(id, Err(e)) => {
                self.drawn = 0;
                let _ = writeln!(out, "{id}: upload FAILED: {e}");
            }
            FlyEvent::Stage(_) | FlyEvent::Planned(_) => {}
            FlyEvent::Progress(rows) => {
                if self.tty {
                    if self.drawn > 0 {
                        let _ = write!(out, "\x1b[{}A", self.drawn);
                    }
                    for r in &rows {
                        let _ = writeln!(out, "\x1b[2K{}", line(r));
                    }
                    let _ = writeln!(out, "\x1b[2K{}", smallest(&rows));
                    self.drawn = rows.len() + 1;
                } else {
                    let due = self.last_log.is_none_or(|t| t.elapsed() >= Duration::from_secs(2));
                    let finished = rows.iter().all(|r| r.arrived_s.is_some());
                    if due || finished {
                        self.last_log = Some(std::time::Instant::now());
                        for r in &rows {
                            let _ = writeln!(out, "{}", line(r));
                        }
                        let _ = writeln!(out, "{}", smallest(&rows));
                    }
                }
            }
        }
        let _ = out.flush();
    }
}

/// The live table's last line: the smallest separation between two aircraft now.
fn smallest(rows: &[UavProgress]) -> String {
    let least = rows.iter().filter_map(|r| r.nearest_m).fold(f64::INFINITY, f64::min);
    if least.is_finite() {
        format!("smallest separation now {least:.0} m")
    } else {
        "smallest separation now -".to_string()
    }
}

fn line(r: &UavProgress) -> String {
    match r.arrived_s {
        Some(t) => format!("{:<10} arrived at {:.3} s", r.id, t),
        None => format!(
            "{:<10} item {:>4}/{:<4} {:>8.0} m to target  t+{:.1} s  arrive {}  ({})  {:.1} m/s  wind {:+.1}/{:+.1}  nearest {}",
            r.id,
            r.current,
            r.total,
            r.distance_to_target_m,
            r.elapsed_s,
            r.predicted_arrival_s.map_or("-".to_string(), |p| format!("{p:.1} s")),
            r.predicted_arrival_s.map_or("-".to_string(), |p| format!("{:+.1} s", p - r.target_arrival_s)),
            r.commanded_airspeed_mps,
            r.wind_mps[0],
            r.wind_mps[1],
            r.nearest_m.map_or("-".to_string(), |d| format!("{d:.0} m"))
        ),
    }
}
