//! Link and identity flags shared by the subcommands that talk MAVLink.

use super::InputError;
use crate::ids::{ComponentId, SystemId};
use crate::link::{Gcs, GcsIdentity, LinkConfig, LinkOptions, LinkUrl};
use std::path::PathBuf;
use std::time::Duration;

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
    #[arg(long, default_value_t = ComponentId::MISSION_PLANNER.0)]
    pub gcs_compid: u8,
    /// MAVLink 2 signing key file (32 raw bytes or 64 hex digits): sign what we send.
    #[arg(long)]
    pub signing_key: Option<PathBuf>,
    /// With --signing-key: reject unsigned frames.
    #[arg(long, requires = "signing_key")]
    pub require_signing: bool,
    /// Seconds one of two addresses claiming one system id must be silent before the
    /// identity conflict ends (uploads and commands are refused meanwhile); a vehicle
    /// silent this long is followed to a new address.
    #[arg(long, default_value_t = 3.0, value_name = "SECONDS")]
    pub conflict_silence: f64,
    /// UDP receive buffer to ask the OS for, bytes (0: the OS default).
    #[arg(long, default_value_t = crate::link::udp::DEFAULT_RECV_BUFFER, value_name = "BYTES")]
    pub udp_recv_buffer: usize,
    /// Longer UDP datagrams are dropped unparsed (at least 280, one maximum-size frame).
    #[arg(long, default_value_t = crate::link::ingress::DEFAULT_MAX_DATAGRAM, value_name = "BYTES")]
    pub max_datagram: usize,
}

impl LinkArgs {
    /// Validate every link and identity flag (bad URL, key file, sysid 0, ...: [`InputError`]).
    pub fn resolve(&self) -> Result<Vec<(LinkUrl, LinkOptions)>, InputError> {
        self.check_identity()?;
        self.links
            .iter()
            .map(|url| {
                let cfg = LinkConfig {
                    url: url.clone(),
                    signing_key: self.signing_key.clone(),
                    require_signing: self.require_signing,
                    udp_recv_buffer: Some(self.udp_recv_buffer),
                    max_datagram: Some(self.max_datagram),
                };
                cfg.resolve().map_err(|error| InputError::Link { url: url.clone(), error })
            })
            .collect()
    }

    /// Our identity from the flags (call [`LinkArgs::resolve`] first: it checks them).
    pub fn identity(&self) -> GcsIdentity {
        GcsIdentity {
            system: SystemId(self.gcs_sysid),
            component: ComponentId(self.gcs_compid),
            conflict_silence: Duration::try_from_secs_f64(self.conflict_silence)
                .unwrap_or(crate::link::ingress::DEFAULT_CONFLICT_SILENCE),
            ..GcsIdentity::default()
        }
    }

    fn check_identity(&self) -> Result<(), InputError> {
        if self.gcs_sysid == 0 {
            return Err(InputError::Flag {
                flag: "--gcs-sysid",
                reason: "0: 0 is the broadcast address, not a system id".into(),
            });
        }
        if !(self.conflict_silence.is_finite() && self.conflict_silence > 0.0) {
            return Err(InputError::Flag {
                flag: "--conflict-silence",
                reason: format!("{}: not a positive number of seconds", self.conflict_silence),
            });
        }
        Ok(())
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
