//! Mission upload (GCS -> vehicle), sans-IO.
//!
//! The vehicle drives an upload: after MISSION_COUNT it requests every item, with
//! MISSION_REQUEST_INT or (ArduPilot) the legacy MISSION_REQUEST, and re-requests on its own
//! timeout (ArduPilot 1 s, MAVSDK 0.5 s, PX4 0.25 s). We answer every request, in any order
//! and any number of times, with MISSION_ITEM_INT. To avoid losing the vehicle's timeout on
//! every lost packet we also keep our own, adaptive one: when the next request is overdue
//! by a few measured round trips we re-send the last item (it was lost) and, with
//! [`MissionTiming::speculative`], the next one too (the request for it was lost). The
//! vehicle accepts whichever it is waiting for and drops or NACKs the other with
//! MAV_MISSION_INVALID_SEQUENCE, which is recoverable and ignored here. Before the first
//! request we re-send MISSION_COUNT (safe: ArduPilot restarts, PX4 re-requests item 0); after
//! the last item we re-send it until MISSION_ACK.

// The legacy MISSION_REQUEST / MISSION_ITEM / MISSION_SET_CURRENT are deprecated in the
// dialect but still part of the protocol as ArduPilot speaks it.
#![allow(deprecated)]

use super::error::{MissionError, Stage};
use super::machine::{Direction, Machine, Progress};
use super::timing::{Backoff, MissionTiming, RttEstimator};
use super::wire::{self, Peer};
use crate::mission::MissionItem;
use mavlink::MavHeader;
use mavlink::dialects::common::{MavMessage, MavMissionResult, MavMissionType};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Statistics of a finished upload.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct UploadStats {
    pub items: usize,
    /// Our own retransmissions (COUNT, items re-sent or sent ahead on timeout).
    pub retries: u32,
    /// Requests for an item that had already been requested (the vehicle's retries or
    /// duplicates on the link).
    pub repeated_requests: u32,
    /// MAV_MISSION_INVALID_SEQUENCE answers (harmless duplicates).
    pub sequence_nacks: u32,
    /// The vehicle's MISSION_ACK(ACCEPTED) was received. `false` when, after every item had
    /// been sent, the vehicle answered a repeated item with MAV_MISSION_ERROR: that is what
    /// ArduPilot says to an item once its upload is complete (when our copy crossed or
    /// followed a lost ACK). Only the read-back can then tell, and it always runs.
    pub ack_confirmed: bool,
    #[serde(with = "secs")]
    pub elapsed: Duration,
    /// Smoothed round trip at the end, if measured.
    #[serde(with = "opt_secs")]
    pub srtt: Option<Duration>,
}

pub(crate) mod secs {
    pub fn serialize<S: serde::Serializer>(d: &std::time::Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(d.as_secs_f64())
    }
}

pub(crate) mod opt_secs {
    pub fn serialize<S: serde::Serializer>(d: &Option<std::time::Duration>, s: S) -> Result<S::Ok, S::Error> {
        match d {
            Some(d) => s.serialize_some(&d.as_secs_f64()),
            None => s.serialize_none(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// MISSION_COUNT sent, no request yet.
    Count,
    /// Requests flowing; `frontier` = highest seq requested so far.
    Items,
    Done,
}

#[derive(Debug)]
pub struct Uploader {
    peer: Peer,
    timing: MissionTiming,
    rtt: RttEstimator,
    /// The MISSION_ITEM_INT of every item, ready to send.
    items: Vec<MavMessage>,
    phase: Phase,
    frontier: Option<u16>,
    /// Per item: time of the first transmission and whether it was transmitted again.
    sent_at: Vec<Option<Instant>>,
    resent: Vec<bool>,
    distinct_sent: u16,
    /// Highest seq sent so far.
    sent_hi: u16,
    /// The one long wait for a deferred final ACK has been armed.
    final_wait_done: bool,
    count_sent_at: Option<Instant>,
    count_resent: bool,
    deadline: Option<Instant>,
    interval: Duration,
    backoff: Backoff,
    /// Set by `start` (time is only ever passed in).
    last_progress: Option<Instant>,
    started: Option<Instant>,
    out: VecDeque<MavMessage>,
    result: Option<Result<UploadStats, MissionError>>,
    retries: u32,
    /// A generic MAV_MISSION_ERROR since the last progress (see the module docs of `upload`).
    error_seen: bool,
    repeated_requests: u32,
    sequence_nacks: u32,
}

/// At most this many items past the last request are sent ahead on a timeout.
const SPECULATION_WINDOW: usize = 8;

impl Uploader {
    /// An upload of `items` (sent as seq 0..n in order; their `seq` fields are ignored).
    /// Items that cannot be encoded fail the upload at [`Machine::start`].
    pub fn new(peer: Peer, items: &[MissionItem], timing: MissionTiming, rtt: RttEstimator) -> Self {
        let mut result = None;
        let mut msgs = Vec::with_capacity(items.len());
        if items.len() > u16::MAX as usize {
            result = Some(Err(MissionError::TooManyItems(items.len())));
        } else {
            for (i, it) in items.iter().enumerate() {
                match wire::item_int(&peer, i as u16, it) {
                    Ok(m) => msgs.push(m),
                    Err(e) => {
                        result = Some(Err(e));
                        break;
                    }
                }
            }
        }
        let n = msgs.len();
        Uploader {
            peer,
            timing,
            rtt,
            items: msgs,
            phase: if result.is_some() { Phase::Done } else { Phase::Count },
            frontier: None,
            sent_at: vec![None; n],
            resent: vec![false; n],
            distinct_sent: 0,
            sent_hi: 0,
            final_wait_done: false,
            count_sent_at: None,
            count_resent: false,
            deadline: None,
            interval: Duration::ZERO,
            backoff: Backoff::default(),
            last_progress: None,
            started: None,
            out: VecDeque::new(),
            result,
            retries: 0,
            error_seen: false,
            repeated_requests: 0,
            sequence_nacks: 0,
        }
    }

    fn n(&self) -> u16 {
        self.items.len() as u16
    }

    fn send_item(&mut self, now: Instant, seq: u16) {
        let i = seq as usize;
        self.sent_hi = self.sent_hi.max(seq);
        match self.sent_at[i] {
            None => {
                self.sent_at[i] = Some(now);
                self.distinct_sent += 1;
            }
            Some(_) => self.resent[i] = true,
        }
        self.out.push_back(self.items[i].clone());
    }

    fn all_sent(&self) -> bool {
        self.sent_at.last().is_none_or(|t| t.is_some())
    }

    fn cap(&self) -> Duration {
        if !self.timing.proactive && self.phase == Phase::Items {
            // Only the vehicle's re-requests (ArduPilot: every 1 s) can make progress.
            return self.timing.ack_timeout;
        }
        match (self.phase, self.frontier) {
            (Phase::Items, Some(f)) if f + 1 < self.n() => self.timing.item_timeout,
            _ => self.timing.ack_timeout,
        }
    }

    fn arm(&mut self, now: Instant) {
        let cap = self.cap();
        let rto = self.rtt.rto(&self.timing, cap);
        self.interval = self.backoff.next_interval(rto, cap);
        if self.phase == Phase::Items && self.frontier == Some(self.n() - 1) && !self.final_wait_done {
            // The first wait for the final ACK, which recent ArduPilot defers by >= 500 ms
            // (once; later re-sends of the last item follow the normal backoff).
            self.final_wait_done = true;
            self.interval = self.interval.max(self.timing.final_ack_wait);
        }
        self.deadline = Some(now + self.interval);
    }

    fn finish(&mut self, now: Instant, r: Result<bool, MissionError>) {
        self.phase = Phase::Done;
        self.deadline = None;
        self.result = Some(r.map(|ack_confirmed| UploadStats {
            items: self.items.len(),
            retries: self.retries,
            repeated_requests: self.repeated_requests,
            sequence_nacks: self.sequence_nacks,
            ack_confirmed,
            elapsed: now - self.started.unwrap_or(now),
            srtt: self.rtt.srtt(),
        }));
    }

    fn on_request(&mut self, now: Instant, seq: u16) {
        if seq >= self.n() {
            return; // not ours to answer; the vehicle will time out or NACK
        }
        if self.phase == Phase::Count {
            if seq == 0
                && !self.count_resent
                && let Some(t) = self.count_sent_at
            {
                self.rtt.sample(now - t);
            }
            self.phase = Phase::Items;
        }
        let advanced = self.frontier.is_none_or(|f| seq > f);
        if advanced {
            if seq > 0 {
                let prev = seq as usize - 1;
                if let (Some(t), false) = (self.sent_at[prev], self.resent[prev]) {
                    self.rtt.sample(now - t);
                }
            }
            self.frontier = Some(seq);
            self.backoff.reset();
            self.error_seen = false;
            self.last_progress = Some(now);
        } else if self.sent_at[seq as usize].is_some() {
            self.repeated_requests += 1;
        }
        self.send_item(now, seq);
        if advanced || self.frontier == Some(seq) {
            self.arm(now);
        }
    }
}

impl Machine for Uploader {
    type Output = UploadStats;

    fn start(&mut self, now: Instant) {
        self.started = Some(now);
        self.last_progress = Some(now);
        if self.phase == Phase::Done {
            return;
        }
        self.out.push_back(wire::count(&self.peer, self.n()));
        self.count_sent_at = Some(now);
        self.arm(now);
    }

    fn handle_message(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage) {
        if self.phase == Phase::Done || !self.peer.is_from_vehicle(header) {
            return;
        }
        self.backoff.heard(now);
        match msg {
            MavMessage::MISSION_REQUEST_INT(r)
                if self.peer.is_for_us(r.target_system, r.target_component)
                    && r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                self.on_request(now, r.seq)
            }
            MavMessage::MISSION_REQUEST(r)
                if self.peer.is_for_us(r.target_system, r.target_component)
                    && r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                self.on_request(now, r.seq)
            }
            MavMessage::MISSION_ACK(a)
                if self.peer.is_for_us(a.target_system, a.target_component)
                    && a.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                match a.mavtype {
                    MavMissionResult::MAV_MISSION_ACCEPTED => {
                        // Only an ACK after the last item was sent (requested, or sent ahead
                        // of a lost request) ends the upload; an earlier ACCEPTED is a stale
                        // answer to something else.
                        if self.all_sent() {
                            self.finish(now, Ok(true));
                        }
                    }
                    MavMissionResult::MAV_MISSION_INVALID_SEQUENCE => self.sequence_nacks += 1,
                    // ArduPilot's answer to an item when it is no longer receiving: after all
                    // items were sent this means "already complete" (our ACK was lost or is
                    // still to come); the read-back decides.
                    MavMissionResult::MAV_MISSION_ERROR if self.all_sent() && self.n() > 0 => {
                        self.finish(now, Ok(false))
                    }
                    // Maybe a stray answer to an earlier exchange: like silence, but remembered.
                    MavMissionResult::MAV_MISSION_ERROR => self.error_seen = true,
                    other => self.finish(now, Err(MissionError::Rejected { stage: Stage::Upload, result: other })),
                }
            }
            _ => {}
        }
    }

    fn handle_timeout(&mut self, now: Instant) {
        let Some(d) = self.deadline else { return };
        if now < d || self.phase == Phase::Done {
            return;
        }
        let cap = self.cap();
        let since = now - self.last_progress.unwrap_or(now);
        let gave_up = self.backoff.miss(now, self.interval, cap, &self.timing, since);
        if self.error_seen && self.interval >= cap {
            let e = MissionError::Rejected { stage: Stage::Upload, result: MavMissionResult::MAV_MISSION_ERROR };
            self.finish(now, Err(e));
            return;
        }
        if gave_up {
            let waiting_for = match (self.phase, self.frontier) {
                (Phase::Count, _) => "to MISSION_COUNT (no MISSION_REQUEST for item 0)".to_string(),
                (_, Some(f)) if f + 1 < self.n() => format!("to item {f} (no request for item {})", f + 1),
                _ => "after the last item (no MISSION_ACK)".to_string(),
            };
            let e = MissionError::Timeout {
                stage: Stage::Upload,
                waiting_for,
                retries: self.retries,
                elapsed: now - self.last_progress.unwrap_or(now),
            };
            self.finish(now, Err(e));
            return;
        }
        match (self.phase, self.frontier) {
            (Phase::Count, _) | (_, None) => {
                self.retries += 1;
                self.count_resent = true;
                self.out.push_back(wire::count(&self.peer, self.n()));
            }
            // Not proactive: wait for the vehicle's own re-request.
            (_, Some(_)) if !self.timing.proactive => {}
            (_, Some(f)) => {
                self.retries += 1;
                // The vehicle wants some seq in f ..= sent_hi + 1: it asked for f and may have
                // taken items we sent ahead. Send that range in order (bounded); it accepts
                // from the one it wants and NACKs or drops the rest.
                let hi = if self.timing.speculative {
                    (self.sent_hi.max(f) as usize + 1).min(self.items.len() - 1).min(f as usize + SPECULATION_WINDOW)
                } else {
                    f as usize
                };
                for seq in f as usize..=hi {
                    self.send_item(now, seq as u16);
                    // Karn: a request that follows an unrequested copy is no RTT sample.
                    self.resent[seq] = true;
                }
            }
        }
        self.arm(now);
    }

    fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.out.pop_front()
    }

    fn poll_timeout(&self) -> Option<Instant> {
        self.deadline
    }

    fn take_result(&mut self) -> Option<Result<UploadStats, MissionError>> {
        self.result.take()
    }

    fn progress(&self) -> Option<Progress> {
        Some(Progress {
            direction: Direction::Upload,
            done: self.distinct_sent,
            total: self.n(),
            retries: self.retries,
            finished: self.phase == Phase::Done,
        })
    }

    fn rtt(&self) -> RttEstimator {
        self.rtt
    }
}
