//! Link and identity flags shared by the subcommands that talk MAVLink.

use super::InputError;
use crate::ids::{ComponentId, SystemId};
use crate::link::{Gcs, GcsIdentity, LinkOptions, LinkUrl, SigningKey, SigningOptions};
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
    /// Validate the flags and open every link.
    pub fn open(&self) -> Result<Gcs, InputError> {
        let urls = self
            .links
            .iter()
            .map(|l| l.parse::<LinkUrl>().map_err(|e| InputError(e.to_string())))
            .collect::<Result<Vec<_>, _>>()?;
        let signing = match &self.signing_key {
            Some(p) => Some(SigningOptions {
                key: SigningKey::load(p).map_err(|e| InputError(e.to_string()))?,
                require: self.require_signing,
                link_id: 0,
            }),
            None => None,
        };
        let identity = GcsIdentity {
            system: SystemId(self.gcs_sysid),
            component: ComponentId(self.gcs_compid),
            ..GcsIdentity::default()
        };
        let mut gcs = Gcs::new(identity);
        for url in urls {
            gcs.open(url, LinkOptions { signing: signing.clone() });
        }
        Ok(gcs)
    }
}

pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?)
}
