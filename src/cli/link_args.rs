//! Link and identity flags shared by the subcommands that talk MAVLink.

use super::InputError;
use crate::ids::{ComponentId, SystemId};
use crate::link::{Gcs, GcsIdentity, LinkConfig, LinkOptions, LinkUrl};
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct LinkArgs {
    /// MAVLink link, repeatable: udpin:ADDR:PORT, udpout:HOST:PORT, tcpout:HOST:PORT,
    /// tcpin:ADDR:PORT, serial:PATH:BAUD.
    #[arg(long = "link", required = true)]
    pub links: Vec<String>,
    /// Our MAVLink system id.
    #[arg(long, default_value_t = 255)]
    pub gcs_sysid: u8,
    /// Our MAVLink component id.
    #[arg(long, default_value_t = 190)]
    pub gcs_compid: u8,
    /// MAVLink 2 signing key file (32 raw bytes or 64 hex digits): sign what we send.
    #[arg(long)]
    pub signing_key: Option<PathBuf>,
    /// With --signing-key: reject unsigned frames.
    #[arg(long, requires = "signing_key")]
    pub require_signing: bool,
}

impl LinkArgs {
    /// Validate every link flag (bad URL or key file: [`InputError`]).
    pub fn resolve(&self) -> Result<Vec<(LinkUrl, LinkOptions)>, InputError> {
        self.links
            .iter()
            .map(|url| {
                let cfg = LinkConfig {
                    url: url.clone(),
                    signing_key: self.signing_key.clone(),
                    require_signing: self.require_signing,
                };
                cfg.resolve().map_err(|e| InputError(format!("--link {url}: {e}")))
            })
            .collect()
    }

    /// Our identity from the flags.
    pub fn identity(&self) -> GcsIdentity {
        GcsIdentity {
            system: SystemId(self.gcs_sysid),
            component: ComponentId(self.gcs_compid),
            ..GcsIdentity::default()
        }
    }

    /// Validate the flags and open every link.
    pub fn open(&self) -> Result<Gcs, InputError> {
        let resolved = self.resolve()?;
        let mut gcs = Gcs::new(self.identity());
        for (url, opts) in resolved {
            gcs.open(url, opts);
        }
        Ok(gcs)
    }
}

pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?)
}
