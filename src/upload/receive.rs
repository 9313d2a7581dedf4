//! Mission download (vehicle -> GCS), sans-IO. Here the GCS drives: MISSION_REQUEST_LIST,
//! then MISSION_REQUEST_INT for every item in order, re-requested after the adaptive timeout,
//! then MISSION_ACK(ACCEPTED).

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

/// A mission read from the vehicle.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DownloadReport {
    pub items: Vec<MissionItem>,
    /// Our retransmissions (REQUEST_LIST / REQUEST_INT re-sent).
    pub retries: u32,
    #[serde(with = "super::send::secs")]
    pub elapsed: Duration,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    List,
    Items,
    Done,
}

#[derive(Debug)]
pub struct Downloader {
    peer: Peer,
    timing: MissionTiming,
    rtt: RttEstimator,
    phase: Phase,
    count: u16,
    received: u16,
    items: Vec<MissionItem>,
    /// When the current request (list or item) was first sent, and whether it was re-sent.
    asked_at: Option<Instant>,
    asked_again: bool,
    deadline: Option<Instant>,
    interval: Duration,
    backoff: Backoff,
    last_progress: Option<Instant>,
    started: Option<Instant>,
    out: VecDeque<MavMessage>,
    result: Option<Result<DownloadReport, MissionError>>,
    retries: u32,
    /// A generic MAV_MISSION_ERROR since the last progress (see the module docs of `upload`).
    error_seen: bool,
    restarts: u32,
}

impl Downloader {
    pub fn new(peer: Peer, timing: MissionTiming, rtt: RttEstimator) -> Self {
        Downloader {
            peer,
            timing,
            rtt,
            phase: Phase::List,
            count: 0,
            received: 0,
            items: Vec::new(),
            asked_at: None,
            asked_again: false,
            deadline: None,
            interval: Duration::ZERO,
            backoff: Backoff::default(),
            last_progress: None,
            started: None,
            out: VecDeque::new(),
            result: None,
            retries: 0,
            error_seen: false,
            restarts: 0,
        }
    }

    /// Our retransmissions so far.
    pub fn retries(&self) -> u32 {
        self.retries
    }

    fn cap(&self) -> Duration {
        if self.phase == Phase::Items { self.timing.item_timeout } else { self.timing.ack_timeout }
    }

    fn ask(&mut self, now: Instant, first: bool) {
        let msg = match self.phase {
            Phase::List => wire::request_list(&self.peer),
            Phase::Items => wire::request_int(&self.peer, self.items.len() as u16),
            Phase::Done => return,
        };
        self.out.push_back(msg);
        if first {
            self.asked_at = Some(now);
            self.asked_again = false;
        } else {
            self.asked_again = true;
        }
        let cap = self.cap();
        let rto = self.rtt.rto(&self.timing, cap);
        self.interval = self.backoff.next_interval(rto, cap);
        self.deadline = Some(now + self.interval);
    }

    fn progressed(&mut self, now: Instant) {
        if let (Some(t), false) = (self.asked_at, self.asked_again) {
            self.rtt.sample(now - t);
        }
        self.backoff.reset();
        self.last_progress = Some(now);
        self.error_seen = false;
    }

    fn finish(&mut self, now: Instant, r: Result<(), MissionError>) {
        self.phase = Phase::Done;
        self.deadline = None;
        let elapsed = now - self.started.unwrap_or(now);
        let retries = self.retries;
        self.result = Some(r.map(|()| DownloadReport { items: std::mem::take(&mut self.items), retries, elapsed }));
    }

    fn on_item(&mut self, now: Instant, item: MissionItem) {
        if self.phase != Phase::Items || item.seq as usize != self.items.len() {
            return; // a duplicate or a stale answer
        }
        self.progressed(now);
        self.items.push(item);
        self.received += 1;
        if self.items.len() == self.count as usize {
            self.out.push_back(wire::ack(&self.peer, MavMissionResult::MAV_MISSION_ACCEPTED));
            self.finish(now, Ok(()));
        } else {
            self.ask(now, true);
        }
    }
}

impl Machine for Downloader {
    type Output = DownloadReport;

    fn start(&mut self, now: Instant) {
        self.started = Some(now);
        self.last_progress = Some(now);
        self.ask(now, true);
    }

    fn handle_message(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage) {
        if self.phase == Phase::Done || !self.peer.is_from_vehicle(header) {
            return;
        }
        self.backoff.heard(now);
        let mission = MavMissionType::MAV_MISSION_TYPE_MISSION;
        match msg {
            MavMessage::MISSION_COUNT(c)
                if self.peer.is_for_us(c.target_system, c.target_component) && c.mission_type == mission =>
            {
                match self.phase {
                    Phase::List => {
                        self.progressed(now);
                        self.count = c.count;
                        self.items.reserve(c.count as usize);
                        if c.count == 0 {
                            self.out.push_back(wire::ack(&self.peer, MavMissionResult::MAV_MISSION_ACCEPTED));
                            self.finish(now, Ok(()));
                        } else {
                            self.phase = Phase::Items;
                            self.ask(now, true);
                        }
                    }
                    Phase::Items if c.count != self.count => {
                        let message = format!("mission changed during download ({} -> {} items)", self.count, c.count);
                        self.finish(now, Err(MissionError::Protocol { stage: Stage::Download, message }));
                    }
                    _ => {} // a duplicate COUNT (our list request was repeated)
                }
            }
            MavMessage::MISSION_ITEM_INT(d)
                if self.peer.is_for_us(d.target_system, d.target_component) && d.mission_type == mission =>
            {
                self.on_item(now, wire::from_item_int(d))
            }
            MavMessage::MISSION_ITEM(d)
                if self.peer.is_for_us(d.target_system, d.target_component) && d.mission_type == mission =>
            {
                self.on_item(now, wire::from_item_float(d))
            }
            MavMessage::MISSION_ACK(a)
                if self.peer.is_for_us(a.target_system, a.target_component) && a.mission_type == mission =>
            {
                match a.mavtype {
                    // ArduPilot answers a request for an unexpected seq with COUNT + this NACK;
                    // ours will simply be repeated.
                    MavMissionResult::MAV_MISSION_ACCEPTED | MavMissionResult::MAV_MISSION_INVALID_SEQUENCE => {}
                    // A stray answer to an earlier exchange, or PX4 aborting the transfer (it
                    // does on an unexpected request): like silence, but remembered; a timeout
                    // after it starts again from the list.
                    MavMissionResult::MAV_MISSION_ERROR => self.error_seen = true,
                    other => self.finish(now, Err(MissionError::Rejected { stage: Stage::Download, result: other })),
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
        if self.error_seen && self.restarts < 2 {
            // PX4 aborts a download with ERROR and then ignores requests: start again.
            self.error_seen = false;
            self.restarts += 1;
            self.retries += 1;
            self.phase = Phase::List;
            self.items.clear();
            self.received = 0;
            self.count = 0;
            self.backoff.reset();
            self.ask(now, false);
            return;
        }
        if self.error_seen && self.interval >= cap {
            let e = MissionError::Rejected { stage: Stage::Download, result: MavMissionResult::MAV_MISSION_ERROR };
            self.finish(now, Err(e));
            return;
        }
        if gave_up {
            let waiting_for = match self.phase {
                Phase::List => "to MISSION_REQUEST_LIST (no MISSION_COUNT)".to_string(),
                _ => format!("to the request for item {} of {}", self.items.len(), self.count),
            };
            let elapsed = now - self.last_progress.unwrap_or(now);
            let e = MissionError::Timeout { stage: Stage::Download, waiting_for, retries: self.retries, elapsed };
            self.finish(now, Err(e));
            return;
        }
        self.retries += 1;
        self.ask(now, false);
    }

    fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.out.pop_front()
    }

    fn poll_timeout(&self) -> Option<Instant> {
        self.deadline
    }

    fn take_result(&mut self) -> Option<Result<DownloadReport, MissionError>> {
        self.result.take()
    }

    fn progress(&self) -> Option<Progress> {
        Some(Progress {
            direction: Direction::Download,
            done: self.received,
            total: self.count,
            retries: self.retries,
            finished: self.phase == Phase::Done,
        })
    }

    fn rtt(&self) -> RttEstimator {
        self.rtt
    }
}
