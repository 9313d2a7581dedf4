//! `rendezvous serve --config FILE`: the service (HTTP API, store, flights) until SIGINT or
//! SIGTERM. Flags and `RENDEZVOUS_*` environment variables override the file; the first
//! line on standard output is `listening on http://ADDR`.

use crate::server::notify::{Notifier, watchdog_from_env};
use crate::service::{Config, OnAbort, Overrides};
use anyhow::Context;
use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (TOML; see deploy/config.toml). Without one, the defaults.
    #[arg(long, env = "RENDEZVOUS_CONFIG")]
    pub config: Option<PathBuf>,
    /// HTTP address (`127.0.0.1:0` picks a port).
    #[arg(long, env = "RENDEZVOUS_BIND")]
    pub bind: Option<SocketAddr>,
    /// File holding the bearer token.
    #[arg(long, env = "RENDEZVOUS_TOKEN_FILE")]
    pub token_file: Option<PathBuf>,
    /// GETs need the token too (health and the status page excepted).
    #[arg(long, env = "RENDEZVOUS_READ_REQUIRES_TOKEN")]
    pub read_requires_token: Option<bool>,
    /// MAVLink links, replacing the file's (repeatable; the variable: comma-separated).
    #[arg(long = "link", env = "RENDEZVOUS_LINKS", value_delimiter = ',')]
    pub links: Vec<String>,
    /// Signing key for the --link links.
    #[arg(long, env = "RENDEZVOUS_SIGNING_KEY")]
    pub signing_key: Option<PathBuf>,
    #[arg(long, env = "RENDEZVOUS_GCS_SYSID")]
    pub gcs_sysid: Option<u8>,
    #[arg(long, env = "RENDEZVOUS_GCS_COMPID")]
    pub gcs_compid: Option<u8>,
    /// SQLite store file.
    #[arg(long, env = "RENDEZVOUS_STORE")]
    pub store: Option<PathBuf>,
    /// What an abort commands the UAVs to do.
    #[arg(long, value_enum, env = "RENDEZVOUS_ON_ABORT")]
    pub on_abort: Option<OnAbort>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let over = Overrides {
        bind: args.bind,
        token_file: args.token_file,
        read_requires_token: args.read_requires_token,
        links: args.links.into_iter().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect(),
        signing_key: args.signing_key,
        gcs_sysid: args.gcs_sysid,
        gcs_compid: args.gcs_compid,
        store_path: args.store,
        on_abort: args.on_abort,
    };
    let config = Config::load(args.config.as_deref(), &over)?;
    let rt = super::link_args::runtime().context("starting the async runtime")?;
    rt.block_on(async {
        let shutdown = async {
            let s = crate::server::shutdown_signal().await;
            tracing::info!("{s} received");
        };
        crate::server::serve(config, Notifier::from_env(), watchdog_from_env(), shutdown, |started| {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "listening on http://{}", started.http);
            for l in &started.links {
                let _ = writeln!(out, "link {l}");
            }
            let _ = out.flush();
        })
        .await
    })
    .map_err(|e| match e {
        // Bad input keeps its type, for exit status 2.
        crate::server::ServerError::Service(crate::service::ServiceError::Config(c)) => anyhow::Error::from(c),
        other => other.into(),
    })?;
    Ok(())
}
