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
    /// Check the configuration (the file, the overrides, the token file) and exit: 0 and a
    /// summary when the service would start with it, 2 naming what is wrong. Binds nothing,
    /// opens no link and no store.
    #[arg(long)]
    pub check_config: bool,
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
    if args.check_config {
        let token = config.read_token()?;
        let file = args.config.as_deref().map_or("(defaults)".to_string(), |p| p.display().to_string());
        println!("{}", config_summary(&file, &config, token.len()));
        return Ok(());
    }
    let rt = super::link_args::runtime().context("starting the async runtime")?;
    rt.block_on(async {
        // Installed now, before the service says it is listening.
        let signal = crate::server::shutdown_signal();
        let shutdown = async move {
            let s = signal.await;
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

/// What `serve --check-config` says of a configuration the service would start with.
fn config_summary(file: &str, c: &Config, token_chars: usize) -> String {
    let mut out = format!(
        "configuration {file}: OK\n  http: {} (reads {}), token {} ({token_chars} characters)\n  store: {}\n  links: {}",
        c.bind,
        if c.read_requires_token { "need the token" } else { "open" },
        c.token_file.display(),
        c.store_path.display(),
        c.links.len()
    );
    for l in &c.links {
        out.push_str(&format!("\n    {}", l.url));
    }
    if c.links.is_empty() {
        out.push_str(" (no vehicle will be heard)");
    }
    out
}
