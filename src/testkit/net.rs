//! A deterministic virtual network joining one protocol [`Machine`] and one
//! [`SimVehicle`] on a virtual clock, with a per-message fate (drop, duplicate, delay), for
//! unit tests.

use super::SimVehicle;
use crate::upload::{Machine, MissionError};
use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Direction of a message on a [`SimNet`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dir {
    ToVehicle,
    ToGcs,
}

/// What happens to one message on a [`SimNet`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fate {
    Deliver,
    Drop,
    Duplicate,
    /// Deliver this much later than normal (reorders it behind later messages).
    Delay(Duration),
}

type FateFn = Box<dyn FnMut(Dir, u64, &MavMessage) -> Fate>;

/// A deterministic virtual network between one protocol [`Machine`] (the GCS side) and one
/// [`SimVehicle`], on a virtual clock. `fate(direction, index, message)` decides each
/// message's fate; `index` counts the messages sent in that direction from 0.
pub struct SimNet {
    pub now: Instant,
    pub latency: Duration,
    fate: FateFn,
    inflight: BTreeMap<(Instant, u64), (Dir, MavMessage)>,
    serial: u64,
    sent: [u64; 2],
    /// Messages delivered, per direction.
    pub delivered: [u64; 2],
}

impl SimNet {
    pub fn new(latency: Duration) -> Self {
        SimNet {
            now: Instant::now(),
            latency,
            fate: Box::new(|_, _, _| Fate::Deliver),
            inflight: BTreeMap::new(),
            serial: 0,
            sent: [0; 2],
            delivered: [0; 2],
        }
    }

    pub fn with_fate(mut self, f: impl FnMut(Dir, u64, &MavMessage) -> Fate + 'static) -> Self {
        self.fate = Box::new(f);
        self
    }

    fn send(&mut self, dir: Dir, msg: MavMessage) {
        let i = dir as usize;
        let idx = self.sent[i];
        self.sent[i] += 1;
        let at = self.now + self.latency;
        let put = |net: &mut SimNet, t: Instant, m: MavMessage| {
            net.serial += 1;
            net.inflight.insert((t, net.serial), (dir, m));
        };
        match (self.fate)(dir, idx, &msg) {
            Fate::Deliver => put(self, at, msg),
            Fate::Drop => {}
            Fate::Duplicate => {
                put(self, at, msg.clone());
                put(self, at + Duration::from_micros(1), msg);
            }
            Fate::Delay(d) => put(self, at + d, msg),
        }
    }

    fn flush<M: Machine>(&mut self, m: &mut M, v: &mut SimVehicle) {
        while let Some(msg) = m.poll_transmit() {
            self.send(Dir::ToVehicle, msg);
        }
        while let Some(msg) = v.poll_transmit() {
            self.send(Dir::ToGcs, msg);
        }
    }

    /// Run `m` against `v` until it has a result. Panics if nothing is left to happen or
    /// the virtual time exceeds `limit` (a machine that never finishes is a bug).
    pub fn run<M: Machine>(
        &mut self,
        m: &mut M,
        v: &mut SimVehicle,
        limit: Duration,
    ) -> Result<M::Output, MissionError> {
        let start = self.now;
        let gcs = MavHeader {
            system_id: crate::ids::SystemId::DEFAULT_GCS.0.into(),
            component_id: crate::ids::ComponentId::MISSION_PLANNER.0,
            sequence: 0,
        };
        m.start(self.now);
        loop {
            self.flush(m, v);
            if let Some(r) = m.take_result() {
                return r;
            }
            let next = [m.poll_timeout(), v.next_deadline(), self.inflight.keys().next().map(|k| k.0)]
                .into_iter()
                .flatten()
                .min()
                .expect("simulation deadlock: nothing in flight and no timer armed");
            assert!(next - start <= limit, "simulation ran past {limit:?} without a result");
            self.now = self.now.max(next);
            while let Some(entry) = self.inflight.first_entry() {
                if entry.key().0 > self.now {
                    break;
                }
                let (dir, msg) = entry.remove();
                self.delivered[dir as usize] += 1;
                match dir {
                    Dir::ToVehicle => v.handle(self.now, &gcs, &msg),
                    Dir::ToGcs => m.handle_message(self.now, &v.header(), &msg),
                }
                self.flush(m, v);
            }
            if m.poll_timeout().is_some_and(|t| t <= self.now) {
                m.handle_timeout(self.now);
            }
            if v.next_deadline().is_some_and(|t| t <= self.now) {
                v.tick(self.now);
            }
        }
    }
}
