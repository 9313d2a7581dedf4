//! Reading named parameters (PARAM_REQUEST_READ -> PARAM_VALUE), sans-IO.
//!
//! Every name is asked for at once (the requests are independent and tiny), and the names
//! still unanswered are asked for again on each timeout, with the interval doubling from
//! the measured round trip up to the ack timeout. A name that is never answered is not an
//! error: an autopilot stays silent for a parameter it does not have (ArduPilot does), and
//! the caller falls back on its own value for it. So the exchange ends when every name is
//! answered or has had `max_retries + 1` requests, whichever comes first.

use super::error::MissionError;
use super::machine::Machine;
use super::timing::{Backoff, MissionTiming, RttEstimator};
use super::wire::Peer;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

/// The longest parameter name MAVLink carries (PARAM_REQUEST_READ.param_id).
pub const MAX_PARAM_NAME: usize = 16;

/// What the vehicle answered, and what it did not.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct ParamReport {
    pub values: BTreeMap<String, f32>,
    /// Names the vehicle never answered for (unknown to it, or every request lost).
    pub missing: Vec<String>,
    pub retries: u32,
    #[serde(skip)]
    pub elapsed: Duration,
}

/// Reads a set of parameters by name.
#[derive(Debug)]
pub struct ParamReader {
    peer: Peer,
    timing: MissionTiming,
    rtt: RttEstimator,
    backoff: Backoff,
    /// Names not yet answered, in request order.
    pending: Vec<String>,
    values: BTreeMap<String, f32>,
    requests: u32,
    retries: u32,
    started: Option<Instant>,
    sent_at: Option<Instant>,
    deadline: Option<Instant>,
    out: VecDeque<MavMessage>,
    result: Option<Result<ParamReport, MissionError>>,
}

impl ParamReader {
    /// Names longer than [`MAX_PARAM_NAME`] cannot be asked for: the error names them.
    pub fn new(
        peer: Peer,
        names: &[&str],
        timing: MissionTiming,
        rtt: RttEstimator,
    ) -> Result<ParamReader, MissionError> {
        if let Some(n) = names.iter().find(|n| n.is_empty() || n.len() > MAX_PARAM_NAME || !n.is_ascii()) {
            return Err(MissionError::Protocol {
                stage: super::Stage::Command,
                message: format!("parameter name {n:?} is not 1..={MAX_PARAM_NAME} ASCII characters"),
            });
        }
        let mut pending: Vec<String> = Vec::new();
        for n in names {
            if !pending.iter().any(|p| p == n) {
                pending.push(n.to_string());
            }
        }
        Ok(ParamReader {
            peer,
            timing,
            rtt,
            backoff: Backoff::default(),
            pending,
            values: BTreeMap::new(),
            requests: 0,
            retries: 0,
            started: None,
            sent_at: None,
            deadline: None,
            out: VecDeque::new(),
            result: None,
        })
    }

    fn request_pending(&mut self, now: Instant) {
        for name in &self.pending {
            self.out.push_back(MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: self.peer.system.0,
                target_component: self.peer.component.0,
                param_id: name.as_str().into(),
            }));
        }
        if self.requests > 0 {
            self.retries += self.pending.len() as u32;
        }
        self.requests += 1;
        self.sent_at = Some(now);
        let cap = self.timing.ack_timeout;
        let rto = self.rtt.rto(&self.timing, cap).max(self.timing.command_min_timeout).min(cap);
        self.deadline = Some(now + self.backoff.next_interval(rto, cap));
    }

    fn finish(&mut self, now: Instant) {
        self.deadline = None;
        self.result = Some(Ok(ParamReport {
            values: std::mem::take(&mut self.values),
            missing: std::mem::take(&mut self.pending),
            retries: self.retries,
            elapsed: now - self.started.unwrap_or(now),
        }));
    }
}

/// The name in a PARAM_VALUE (NUL-padded, or exactly 16 bytes without a NUL).
pub fn param_name(id: &[u8]) -> String {
    let end = id.iter().position(|&b| b == 0).unwrap_or(id.len());
    String::from_utf8_lossy(&id[..end]).into_owned()
}

impl Machine for ParamReader {
    type Output = ParamReport;

    fn start(&mut self, now: Instant) {
        self.started = Some(now);
        if self.pending.is_empty() {
            self.finish(now);
        } else {
            self.request_pending(now);
        }
    }

    fn handle_message(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage) {
        if self.result.is_some() || !self.peer.is_from_vehicle(header) {
            return;
        }
        self.backoff.heard(now);
        let MavMessage::PARAM_VALUE(v) = msg else { return };
        let name = param_name(&v.param_id[..]);
        let Some(i) = self.pending.iter().position(|p| *p == name) else { return };
        self.pending.remove(i);
        // Karn's rule: only the first round of requests gives a clean round-trip sample.
        if self.requests == 1
            && let Some(t) = self.sent_at
        {
            self.rtt.sample(now - t);
        }
        self.values.insert(name, v.param_value);
        if self.pending.is_empty() {
            self.finish(now);
        }
    }

    fn handle_timeout(&mut self, now: Instant) {
        let Some(d) = self.deadline else { return };
        if now < d {
            return;
        }
        if self.requests > self.timing.max_retries {
            self.finish(now);
        } else {
            self.request_pending(now);
        }
    }

    fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.out.pop_front()
    }

    fn poll_timeout(&self) -> Option<Instant> {
        if self.result.is_some() { None } else { self.deadline }
    }

    fn take_result(&mut self) -> Option<Result<ParamReport, MissionError>> {
        self.result.take()
    }

    fn rtt(&self) -> RttEstimator {
        self.rtt
    }
}
