//! The command line: thin wrappers over the library, one file per subcommand.
//!
//! Exit status: 0 success, 1 a failure while doing the job (no path, link down, upload
//! rejected), 2 bad input (a mission or plan file that does not validate, bad flags).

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
#[error("{0}")]
pub struct InputError(pub String);

/// Exit status for an error: 2 for bad input anywhere in the chain, else 1.
pub fn exit_code_for(e: &anyhow::Error) -> u8 {
    let bad_input = e.chain().any(|c| {
        c.is::<InputError>()
            || c.is::<crate::scenario::ScenarioError>()
            || c.is::<crate::planfile::PlanFileError>()
            || c.is::<crate::daemon::ConfigError>()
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
