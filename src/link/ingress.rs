//! The receive side of one link, sans-IO: datagrams (or stream bytes) and clock ticks in;
//! frames, new vehicles and identity changes out. The link task owns one and does the I/O.
//!
//! # Identity
//!
//! On a UDP port many vehicles send from their own addresses, and MAVLink has no other
//! notion of who is who than the system id a frame claims. The peer table keeps, per
//! system id, the address its HEARTBEATs come from (and the component that sent them).
//! Frames claiming that system id from any other address are never delivered:
//!
//! * from the same component, while the known address has been heard within
//!   `conflict_silence` (3 s by default): an **identity conflict** (a spoofer, or two
//!   vehicles configured with one id). The first address is kept, the conflict is counted
//!   ([`super::LinkStatus::identity_conflicts`]), logged (WARN, at most every
//!   [`CONFLICT_WARN_INTERVAL`], naming both addresses) and published in the vehicle's
//!   state; the vehicle refuses uploads and commands until one of the two addresses has
//!   been silent for `conflict_silence`;
//! * a HEARTBEAT from the same component after the known address has been silent that
//!   long: the vehicle **moved** (it rebooted, or its radio reconnected from a new port)
//!   and is followed there;
//! * anything else (another component elsewhere, or a non-heartbeat frame after the
//!   silence): dropped and counted in [`super::LinkStatus::foreign_frames`].
//!
//! Without signing, whoever outlasts the real vehicle's silence takes its place: that is
//! what following a rebooted vehicle means, and UDP source addresses can be forged
//! anyway. With a signing key only correctly signed frames reach this table when signing
//! is required; when it is not, a system once heard signed is only accepted signed from
//! then on (its unsigned frames count as `rejected_unsigned`).
//!
//! System id 0 (broadcast) is never a sender: such frames are dropped and counted in
//! `rejected_sysid`. Vehicles are ids 1..=254 ([`SystemId::VEHICLES`]) other than ours.
//!
//! # Datagram size
//!
//! A datagram holds whole frames back to back (ArduPilot, PX4, QGroundControl and
//! MAVProxy send one per datagram; some routers pack several). One longer than
//! `max_datagram` ([`DEFAULT_MAX_DATAGRAM`]: 16 frames of the largest size) cannot come
//! from a MAVLink sender we know: it is counted in `oversize_datagrams` and dropped
//! without being parsed.

use super::codec::{Decoded, Frame, Framer, MAX_FRAME_LEN, Reject};
use super::signing::Signing;
use super::status::LinkStatus;
use crate::ids::{ComponentId, SystemId};
use crate::wire::{Identity, IdentityConflict};
use mavlink::dialects::common::{MavAutopilot, MavMessage, MavType};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tracing::{debug, info, warn};

/// How long one of two addresses claiming a system id must be silent before the conflict
/// is over (the default of [`super::GcsIdentity::conflict_silence`]): three missed
/// heartbeats at the usual 1 Hz.
pub const DEFAULT_CONFLICT_SILENCE: Duration = Duration::from_secs(3);
/// A continuing conflict is logged again at most this often.
pub const CONFLICT_WARN_INTERVAL: Duration = Duration::from_secs(10);
/// Default largest datagram accepted: 16 maximum-size frames (4480 bytes).
pub const DEFAULT_MAX_DATAGRAM: usize = 16 * MAX_FRAME_LEN;

/// What the ingress found.
// Frames are the common case; boxing them would cost an allocation per frame.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum IngressEvent {
    /// The first HEARTBEAT of a vehicle (raw MAV_TYPE and MAV_AUTOPILOT numbers).
    NewVehicle { system: SystemId, component: ComponentId, mav_type: u8, autopilot: u8 },
    /// A vehicle's address or conflict changed.
    Identity { system: SystemId, identity: Identity },
    /// A frame from a system at its own address (or on a stream link).
    Frame(Frame),
}

#[derive(Debug, Clone)]
pub struct IngressConfig {
    /// The link's name, for logs.
    pub name: String,
    pub gcs_system: SystemId,
    pub gcs_component: ComponentId,
    pub conflict_silence: Duration,
    pub max_datagram: usize,
}

#[derive(Debug)]
struct Rival {
    addr: SocketAddr,
    since: Instant,
    last_heard: Instant,
    frames: u64,
    last_warn: Instant,
}

#[derive(Debug)]
struct Peer {
    /// `None` on a stream link (one peer, no addresses).
    addr: Option<SocketAddr>,
    /// The component whose HEARTBEAT gave the address.
    component: ComponentId,
    vehicle: bool,
    /// Heard with a verified signature: from now on only signed frames count.
    signed: bool,
    last_heard: Instant,
    moves: u32,
    rival: Option<Rival>,
}

/// The receive side of one link (see the module doc).
#[derive(Debug)]
pub struct Ingress {
    cfg: IngressConfig,
    framer: Framer,
    peers: HashMap<SystemId, Peer>,
    scratch: Vec<Decoded>,
}

impl Ingress {
    pub fn new(cfg: IngressConfig) -> Self {
        Ingress { cfg, framer: Framer::new(), peers: HashMap::new(), scratch: Vec::new() }
    }

    /// One UDP datagram from `from`.
    pub fn datagram(
        &mut self,
        now: Instant,
        from: SocketAddr,
        bytes: &[u8],
        signing: Option<&Signing>,
        stats: &mut LinkStatus,
        out: &mut Vec<IngressEvent>,
    ) {
        if bytes.len() > self.cfg.max_datagram {
            stats.oversize_datagrams += 1;
            return;
        }
        let mut decoded = std::mem::take(&mut self.scratch);
        self.framer.decode_datagram(bytes, signing, |d| decoded.push(d));
        for d in decoded.drain(..) {
            self.decoded(now, Some(from), signing.is_some(), d, stats, out);
        }
        self.scratch = decoded;
        self.framer_stats(stats);
    }

    /// Bytes of a stream link (TCP, serial): one peer, no addresses.
    pub fn stream(
        &mut self,
        now: Instant,
        bytes: &[u8],
        signing: Option<&Signing>,
        stats: &mut LinkStatus,
        out: &mut Vec<IngressEvent>,
    ) {
        self.framer.push(bytes);
        while let Some(d) = self.framer.next(signing) {
            self.decoded(now, None, signing.is_some(), d, stats, out);
        }
        self.framer_stats(stats);
    }

    /// A stream link was re-opened: drop a partial frame of the old connection.
    pub fn reset_stream(&mut self) {
        self.framer.clear();
    }

    /// End conflicts in which one side has been silent long enough.
    pub fn tick(&mut self, now: Instant, out: &mut Vec<IngressEvent>) {
        let silence = self.cfg.conflict_silence;
        for (sys, p) in self.peers.iter_mut() {
            let Some(r) = &p.rival else { continue };
            let rival_quiet = now.saturating_duration_since(r.last_heard) >= silence;
            let kept_quiet = now.saturating_duration_since(p.last_heard) >= silence;
            if !(rival_quiet || kept_quiet) {
                continue;
            }
            let quiet = if rival_quiet { r.addr } else { p.addr.expect("conflicts need addresses") };
            info!(
                "link {}: system {sys}: identity conflict over after {:.1} s ({quiet} silent for {silence:?}; {} frames \
                 from {} dropped)",
                self.cfg.name,
                now.saturating_duration_since(r.since).as_secs_f64(),
                r.frames,
                r.addr
            );
            p.rival = None;
            if p.vehicle {
                out.push(IngressEvent::Identity { system: *sys, identity: identity(p, silence) });
            }
        }
    }

    /// Where to send to `system` (UDP links).
    pub fn route(&self, system: SystemId) -> Option<SocketAddr> {
        self.peers.get(&system).and_then(|p| p.addr)
    }

    /// Every known peer address, once each (for the GCS heartbeat).
    pub fn addresses(&self) -> Vec<SocketAddr> {
        let mut a: Vec<_> = self.peers.values().filter_map(|p| p.addr).collect();
        a.sort();
        a.dedup();
        a
    }

    /// The current identity of `system`, if heard.
    pub fn identity(&self, system: SystemId) -> Option<Identity> {
        self.peers.get(&system).map(|p| identity(p, self.cfg.conflict_silence))
    }

    fn framer_stats(&self, stats: &mut LinkStatus) {
        let f = self.framer.stats;
        stats.garbage_bytes = f.garbage_bytes;
        stats.unknown_messages = f.unknown_messages;
        stats.lenient_decodes = f.lenient;
        stats.resync_budget_exhausted = f.budget_exhausted;
    }

    fn decoded(
        &mut self,
        now: Instant,
        from: Option<SocketAddr>,
        verified: bool,
        d: Decoded,
        stats: &mut LinkStatus,
        out: &mut Vec<IngressEvent>,
    ) {
        let f = match d {
            Decoded::Frame(f) => f,
            Decoded::Rejected(r) => {
                match r {
                    Reject::Crc => stats.rejected_crc += 1,
                    Reject::Decode => stats.rejected_decode += 1,
                    Reject::Unsigned => stats.rejected_unsigned += 1,
                    Reject::BadSignature => stats.rejected_bad_signature += 1,
                }
                return;
            }
        };
        stats.frames_in += 1;
        let Ok(sys) = u8::try_from(f.header.system_id) else { return };
        let (sys, comp) = (SystemId(sys), ComponentId(f.header.component_id));
        if sys == SystemId::BROADCAST {
            stats.rejected_sysid += 1;
            return;
        }
        if sys == self.cfg.gcs_system && comp == self.cfg.gcs_component {
            return; // our own frames echoed back
        }
        let heartbeat = heartbeat_numbers(&f);
        let seen = Seen {
            now,
            from,
            sys,
            comp,
            signed: verified && f.signed,
            vehicle: heartbeat.is_some_and(|(t, a)| self.is_vehicle(sys, t, a)),
            heartbeat,
            silence: self.cfg.conflict_silence,
            name: &self.cfg.name,
        };
        let Some(p) = self.peers.get_mut(&sys) else {
            if let Some(p) = seen.first(f, out) {
                self.peers.insert(sys, p);
            }
            return;
        };
        if p.signed && !seen.signed {
            stats.rejected_unsigned += 1;
            return;
        }
        if from == p.addr {
            seen.at_its_address(p, f, out);
            return;
        }
        let (Some(addr), Some(kept)) = (from, p.addr) else { return };
        if comp != p.component {
            seen.other_component(p, addr, f, stats, out);
        } else if now.saturating_duration_since(p.last_heard) >= seen.silence {
            seen.after_silence(p, addr, kept, f, stats, out);
        } else {
            seen.conflict(p, addr, kept, stats, out);
        }
    }

    fn is_vehicle(&self, sys: SystemId, mav_type: u8, autopilot: u8) -> bool {
        sys.is_vehicle_id()
            && sys != self.cfg.gcs_system
            && autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID as u8
            && mav_type != MavType::MAV_TYPE_GCS as u8
    }
}

/// MAV_TYPE and MAV_AUTOPILOT of a HEARTBEAT, as sent (also when the dialect does not
/// know them).
fn heartbeat_numbers(f: &Frame) -> Option<(u8, u8)> {
    let MavMessage::HEARTBEAT(h) = &f.msg else { return None };
    let t = f.unknown_value("type").map_or(h.mavtype as u8, |v| v as u8);
    let a = f.unknown_value("autopilot").map_or(h.autopilot as u8, |v| v as u8);
    Some((t, a))
}

fn identity(p: &Peer, silence: Duration) -> Identity {
    Identity {
        address: p.addr,
        address_changes: p.moves,
        conflict: match (&p.rival, p.addr) {
            (Some(r), Some(kept)) => Some(IdentityConflict { kept, rival: r.addr }),
            _ => None,
        },
        conflict_silence: silence,
    }
}

fn show(a: Option<SocketAddr>) -> String {
    a.map_or_else(|| "the stream".into(), |a| a.to_string())
}

/// One frame of a system as the peer table sees it.
struct Seen<'a> {
    now: Instant,
    from: Option<SocketAddr>,
    sys: SystemId,
    comp: ComponentId,
    /// With a verified signature.
    signed: bool,
    /// A HEARTBEAT of a vehicle.
    vehicle: bool,
    /// A HEARTBEAT's raw MAV_TYPE and MAV_AUTOPILOT.
    heartbeat: Option<(u8, u8)>,
    silence: Duration,
    /// The link's name, for logs.
    name: &'a str,
}

impl Seen<'_> {
    fn peer(&self) -> Peer {
        Peer {
            addr: self.from,
            component: self.comp,
            vehicle: self.vehicle,
            signed: self.signed,
            last_heard: self.now,
            moves: 0,
            rival: None,
        }
    }

    fn new_vehicle(&self, p: &Peer, out: &mut Vec<IngressEvent>) {
        if let Some((mav_type, autopilot)) = self.heartbeat {
            out.push(IngressEvent::NewVehicle { system: self.sys, component: self.comp, mav_type, autopilot });
        }
        out.push(IngressEvent::Identity { system: self.sys, identity: identity(p, self.silence) });
    }

    /// A system not in the table: only a HEARTBEAT makes it a peer.
    fn first(&self, f: Frame, out: &mut Vec<IngressEvent>) -> Option<Peer> {
        self.heartbeat?;
        let p = self.peer();
        debug!("link {}: system {} (component {}) at {}", self.name, self.sys, self.comp, show(self.from));
        if self.vehicle {
            self.new_vehicle(&p, out);
        }
        out.push(IngressEvent::Frame(f));
        Some(p)
    }

    /// From the system's own address (or on a stream link).
    fn at_its_address(&self, p: &mut Peer, f: Frame, out: &mut Vec<IngressEvent>) {
        p.last_heard = self.now;
        p.signed |= self.signed;
        if self.vehicle && !p.vehicle {
            p.vehicle = true;
            p.component = self.comp;
            self.new_vehicle(p, out);
        }
        out.push(IngressEvent::Frame(f));
    }

    /// Another component than the one whose HEARTBEAT gave the address.
    fn other_component(
        &self,
        p: &mut Peer,
        addr: SocketAddr,
        f: Frame,
        stats: &mut LinkStatus,
        out: &mut Vec<IngressEvent>,
    ) {
        if self.vehicle && !p.vehicle {
            // The address was learned from another component (a companion, a GCS); this
            // is the vehicle itself.
            info!("link {}: vehicle {} (component {}) at {addr}", self.name, self.sys, self.comp);
            *p = self.peer();
            self.new_vehicle(p, out);
            out.push(IngressEvent::Frame(f));
        } else {
            stats.foreign_frames += 1;
        }
    }

    /// From a new address after the known one was silent for the conflict period: a
    /// HEARTBEAT moves the system there.
    fn after_silence(
        &self,
        p: &mut Peer,
        addr: SocketAddr,
        kept: SocketAddr,
        f: Frame,
        stats: &mut LinkStatus,
        out: &mut Vec<IngressEvent>,
    ) {
        if self.heartbeat.is_none() {
            stats.foreign_frames += 1;
            return;
        }
        let (name, sys) = (self.name, self.sys);
        let quiet = self.now.saturating_duration_since(p.last_heard);
        if p.rival.take().is_some_and(|r| r.addr == addr) {
            warn!(
                "link {name}: system {sys} moved from {kept} to {addr}, which it was in conflict with, after \
                 {kept} was silent for {:.1} s",
                quiet.as_secs_f64()
            );
        } else {
            info!(
                "link {name}: system {sys} moved from {kept} to {addr} after {:.1} s of silence",
                quiet.as_secs_f64()
            );
        }
        p.addr = Some(addr);
        p.last_heard = self.now;
        p.signed |= self.signed;
        p.moves += 1;
        if p.vehicle {
            out.push(IngressEvent::Identity { system: sys, identity: identity(p, self.silence) });
        }
        out.push(IngressEvent::Frame(f));
    }

    /// From a new address while the known one is alive: an identity conflict.
    fn conflict(
        &self,
        p: &mut Peer,
        addr: SocketAddr,
        kept: SocketAddr,
        stats: &mut LinkStatus,
        out: &mut Vec<IngressEvent>,
    ) {
        let (name, sys, now, silence) = (self.name, self.sys, self.now, self.silence);
        stats.foreign_frames += 1;
        match p.rival.as_mut() {
            Some(r) if r.addr == addr => {
                r.last_heard = now;
                r.frames += 1;
                if now.saturating_duration_since(r.last_warn) >= CONFLICT_WARN_INTERVAL {
                    r.last_warn = now;
                    warn!(
                        "link {name}: system {sys}: identity conflict goes on: {addr} still claims it while {kept} is \
                         alive ({} frames dropped in {:.0} s); uploads and commands stay refused",
                        r.frames,
                        now.saturating_duration_since(r.since).as_secs_f64()
                    );
                }
            }
            _ => {
                stats.identity_conflicts += 1;
                warn!(
                    "link {name}: system {sys}: identity conflict: heard from {addr} while {kept} is alive; keeping \
                     {kept}, dropping frames from {addr}, refusing uploads and commands until one is silent for \
                     {silence:?} (a spoofer, or two vehicles with one system id)"
                );
                p.rival = Some(Rival { addr, since: now, last_heard: now, frames: 1, last_warn: now });
                if p.vehicle {
                    out.push(IngressEvent::Identity { system: sys, identity: identity(p, silence) });
                }
            }
        }
    }
}

#[cfg(test)]
#[path = "ingress_tests.rs"]
mod tests;
