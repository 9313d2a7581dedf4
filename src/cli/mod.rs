//! The command line: thin wrappers over the library, one file per subcommand.
//!
//! Exit status: 0 success, 1 a failure while doing the job (no path, link down, upload
//! rejected), 2 bad input (a mission or plan file that does not validate, bad flags).
//!
//! May import anything of the library; nothing imports it but `main.rs`.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

pub mod export;
pub mod fly;
pub mod link_args;
pub mod plan;
pub mod serve;
pub mod upload;
pub mod vehicles;

#[derive(Debug, Parser)]
#[command(name = "rendezvous", version, about = "Simultaneous rendezvous of fixed-wing UAVs over MAVLink")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Plan a mission file: waypoint graph, k-best paths, flyable equal-length paths.
    Plan(plan::Args),
    /// Export a JSON plan for other tools: QGroundControl, Mission Planner/MAVProxy, GIS, a picture.
    Export(export::Args),
    /// The whole mission: wait for the UAVs, plan from live telemetry, upload, start, follow, report arrivals.
    Fly(fly::Args),
    /// Upload each vehicle's mission from a plan, read it back and verify it.
    Upload(upload::Args),
    /// List the vehicles heard on a link.
    Vehicles(vehicles::Args),
    /// The service: HTTP API, store and flights, until SIGINT/SIGTERM.
    Serve(serve::Args),
}

/// An error caused by what the user gave us (exit status 2).
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// A flag whose value it does not take.
    #[error("{flag} {reason}")]
    Flag { flag: &'static str, reason: String },
    /// A number of seconds that is negative or not a number.
    #[error("--{flag} must be a non-negative number of seconds, got {value}")]
    Seconds { flag: &'static str, value: f64 },
    #[error("--link {url}: {error}")]
    Link { url: String, error: crate::link::LinkConfigError },
    #[error("--start-delay {arg:?}: {reason}")]
    StartDelay { arg: String, reason: &'static str },
    #[error("--start-delay {arg:?}: the mission has no UAV {id:?}")]
    StartDelayUav { arg: String, id: String },
    /// A plan file that does not hold what was asked of it.
    #[error("{path}: {what}")]
    Plan { path: String, what: String },
    #[error("nothing sent, the plan does not pass the checks:\n{}", .problems.join("\n"))]
    Checks { problems: Vec<String> },
    #[error(transparent)]
    Export(#[from] crate::plandoc::export::ExportError),
    /// `--k` out of range (the message reads "--k must be within ...").
    #[error("--{0}")]
    K(crate::plandoc::KError),
}

impl From<crate::plandoc::KError> for InputError {
    fn from(e: crate::plandoc::KError) -> Self {
        InputError::K(e)
    }
}

/// Write `text` to `path`, creating its directory.
pub fn write_file(path: &std::path::Path, text: &str) -> anyhow::Result<()> {
    use anyhow::Context;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Exit status for an error: 2 for bad input anywhere in the chain, else 1.
pub fn exit_code_for(e: &anyhow::Error) -> u8 {
    let bad_input = e.chain().any(|c| {
        c.is::<InputError>()
            || c.is::<crate::scenario::ScenarioError>()
            || c.is::<crate::plandoc::PlanFileError>()
            || c.is::<crate::service::ConfigError>()
    });
    if bad_input { 2 } else { 1 }
}

pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    init_tracing();
    let result = match cli.command {
        Command::Plan(a) => plan::run(a),
        Command::Export(a) => export::run(a),
        Command::Fly(a) => fly::run(a),
        Command::Upload(a) => upload::run(a),
        Command::Vehicles(a) => vehicles::run(a),
        Command::Serve(a) => serve::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit_code_for(&e))
        }
    }
}

/// Logs on standard error: colours only on a terminal; under systemd (`JOURNAL_STREAM`
/// set) without timestamps, which journald adds itself.
fn init_tracing() {
    use std::io::IsTerminal;
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_env("RENDEZVOUS_LOG").unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::stderr().is_terminal());
    let _ = if std::env::var_os("JOURNAL_STREAM").is_some() {
        builder.without_time().try_init()
    } else {
        builder.try_init()
    };
}
