//! [`TestPeer`]: a [`SimVehicle`] on a real UDP socket (like a SITL instance), with loss,
//! duplication and delay knobs, for integration tests and benchmarks.

use super::{SimConfig, SimStats, SimVehicle};
use crate::link::codec::{self, Decoded, Framer};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Loss, duplication and delay applied by a [`TestPeer`] to what it sends and receives.
#[derive(Debug, Clone)]
pub struct LinkKnobs {
    /// Probability of dropping each datagram, in each direction.
    pub loss: f64,
    /// Probability of sending a datagram twice.
    pub duplicate: f64,
    /// Extra delay of everything the peer sends.
    pub delay: Duration,
    /// Seed of the loss and duplication draws.
    pub seed: u64,
    /// Sign what the peer sends with this key (it does not check incoming signatures).
    pub sign_with: Option<crate::link::SigningKey>,
}

impl Default for LinkKnobs {
    fn default() -> Self {
        LinkKnobs { loss: 0.0, duplicate: 0.0, delay: Duration::ZERO, seed: 1, sign_with: None }
    }
}

impl LinkKnobs {
    pub fn lossy(loss: f64, seed: u64) -> Self {
        LinkKnobs { loss, seed, ..Self::default() }
    }
}

/// A [`SimVehicle`] on a UDP socket, sending to the GCS like a SITL instance does (its own
/// source port; the GCS answers there). The task stops when the `TestPeer` is dropped.
pub struct TestPeer {
    sim: Arc<Mutex<SimVehicle>>,
    task: tokio::task::JoinHandle<()>,
    pub local_addr: SocketAddr,
}

impl TestPeer {
    /// Bind 127.0.0.1:0 and talk to the GCS listening at `gcs` (like SITL's UDP client).
    pub async fn spawn(cfg: SimConfig, knobs: LinkKnobs, gcs: SocketAddr) -> std::io::Result<TestPeer> {
        let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
        Self::from_socket(sock, Some(gcs), cfg, knobs)
    }

    /// Bind 127.0.0.1:0 and wait for a GCS to talk first (for `udpout` GCS links); answers
    /// whoever sent last.
    pub async fn spawn_server(cfg: SimConfig, knobs: LinkKnobs) -> std::io::Result<TestPeer> {
        let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
        Self::from_socket(sock, None, cfg, knobs)
    }

    /// Run on a bound socket, sending to `gcs` (or, if `None`, to the last sender).
    pub fn from_socket(
        sock: tokio::net::UdpSocket,
        gcs: Option<SocketAddr>,
        cfg: SimConfig,
        knobs: LinkKnobs,
    ) -> std::io::Result<TestPeer> {
        let local_addr = sock.local_addr()?;
        let now = tokio::time::Instant::now().into_std();
        let sim = Arc::new(Mutex::new(SimVehicle::new(cfg, now)));
        let task = tokio::spawn(run_peer(sock, gcs, sim.clone(), knobs));
        Ok(TestPeer { sim, task, local_addr })
    }

    /// A GCS with one link on a UDP socket bound to 127.0.0.1:0 and a peer talking to it,
    /// with the peer's vehicle handle once it was heard (within `wait`).
    pub async fn with_gcs(
        cfg: SimConfig,
        knobs: LinkKnobs,
        wait: Duration,
    ) -> Result<(crate::link::Gcs, TestPeer, crate::vehicle::VehicleHandle), Box<dyn std::error::Error>> {
        let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
        let addr = sock.local_addr()?;
        let mut gcs = crate::link::Gcs::new(crate::link::GcsIdentity::default());
        gcs.open_udp_socket(sock, crate::link::LinkOptions::default())?;
        let system = cfg.system;
        let peer = TestPeer::spawn(cfg, knobs, addr).await?;
        let h = gcs.vehicle(system, wait).await?;
        Ok((gcs, peer, h))
    }

    /// Inspect or change the simulated vehicle.
    pub fn with<R>(&self, f: impl FnOnce(&mut SimVehicle) -> R) -> R {
        f(&mut self.sim.lock().expect("sim lock"))
    }

    pub fn stats(&self) -> SimStats {
        self.with(|s| s.stats)
    }

    /// Stop the peer and wait until its socket is closed.
    pub async fn shutdown(mut self) {
        self.task.abort();
        let _ = (&mut self.task).await;
    }
}

impl Drop for TestPeer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn run_peer(
    sock: tokio::net::UdpSocket,
    mut remote: Option<SocketAddr>,
    sim: Arc<Mutex<SimVehicle>>,
    knobs: LinkKnobs,
) {
    use tokio::time::Instant as TInstant;
    let mut rng = fastrand::Rng::with_seed(knobs.seed);
    let mut framer = Framer::new();
    let mut buf = vec![0u8; 4096];
    let mut enc = Vec::with_capacity(300);
    let mut delayed: BTreeMap<(TInstant, u64), Vec<u8>> = BTreeMap::new();
    let mut serial = 0u64;
    let mut seq = 0u8;
    let signing = knobs.sign_with.clone().map(|k| crate::link::Signing::new(k, 0, false));
    loop {
        // Everything the vehicle wants to say, through the lossy link.
        let mut outgoing = Vec::new();
        let next_tick = {
            let mut s = sim.lock().expect("sim lock");
            let mut header = s.header();
            while let Some(m) = s.poll_transmit() {
                header.sequence = seq;
                seq = seq.wrapping_add(1);
                if s.cfg.mavlink1 {
                    codec::encode_v1(header, &m, &mut enc);
                } else {
                    codec::encode_v2(header, &m, signing.as_ref(), &mut enc);
                }
                outgoing.push(enc.clone());
            }
            s.next_deadline()
        };
        let now = TInstant::now();
        let Some(to) = remote else {
            outgoing.clear();
            // Nobody to talk to yet: wait for the first datagram.
            if let Ok((n, from)) = sock.recv_from(&mut buf).await {
                remote = Some(from);
                let now = TInstant::now().into_std();
                let mut s = sim.lock().expect("sim lock");
                framer.decode_datagram(&buf[..n], None, |d| {
                    if let Decoded::Frame(f) = d {
                        s.handle(now, &f.header, &f.msg);
                    }
                });
            }
            continue;
        };
        for bytes in outgoing {
            if rng.f64() < knobs.loss {
                continue;
            }
            let copies = if rng.f64() < knobs.duplicate { 2 } else { 1 };
            for _ in 0..copies {
                if knobs.delay.is_zero() {
                    let _ = sock.send_to(&bytes, to).await;
                } else {
                    serial += 1;
                    delayed.insert((now + knobs.delay, serial), bytes.clone());
                }
            }
        }
        while let Some(e) = delayed.first_entry() {
            if e.key().0 > now {
                break;
            }
            let _ = sock.send_to(&e.remove(), to).await;
        }
        let wake = [next_tick.map(TInstant::from_std), delayed.keys().next().map(|k| k.0)].into_iter().flatten().min();
        let sleep = async {
            match wake {
                Some(t) => tokio::time::sleep_until(t).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            r = sock.recv_from(&mut buf) => {
                let Ok((n, from)) = r else { continue };
                remote = Some(from);
                if rng.f64() < knobs.loss {
                    continue;
                }
                let now = TInstant::now().into_std();
                let mut s = sim.lock().expect("sim lock");
                framer.decode_datagram(&buf[..n], None, |d| {
                    if let Decoded::Frame(f) = d {
                        s.handle(now, &f.header, &f.msg);
                    }
                });
            }
            _ = sleep => {
                sim.lock().expect("sim lock").tick(TInstant::now().into_std());
            }
        }
    }
}
