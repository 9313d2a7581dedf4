//! Clear, commands (COMMAND_LONG / COMMAND_ACK with retries) and set-current, sans-IO.

// The legacy MISSION_REQUEST / MISSION_ITEM / MISSION_SET_CURRENT are deprecated in the
// dialect but still part of the protocol as ArduPilot speaks it.
#![allow(deprecated)]

use super::error::{MissionError, Stage};
use super::machine::Machine;
use super::timing::{Backoff, MissionTiming, RttEstimator};
use super::wire::{self, Peer};
use crate::wire::modes::ArduPlaneMode;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use num_traits::FromPrimitive;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// One COMMAND_LONG: number and the seven parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    pub command: u16,
    pub params: [f32; 7],
}

impl Command {
    pub fn new(command: MavCmd, params: [f32; 7]) -> Self {
        Command { command: command as u16, params }
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM (param2 = 21196 forces, bypassing checks).
    pub fn arm(arm: bool, force: bool) -> Self {
        let p2 = if force { 21196.0 } else { 0.0 };
        Self::new(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [arm as u8 as f32, p2, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    /// MAV_CMD_DO_SET_MODE with a custom (autopilot-specific) mode, base mode custom-enabled.
    pub fn set_custom_mode(custom_mode: u32) -> Self {
        let base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        Self::new(MavCmd::MAV_CMD_DO_SET_MODE, [base, custom_mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    /// ArduPlane AUTO.
    pub fn set_mode_auto() -> Self {
        Self::set_custom_mode(ArduPlaneMode::Auto.number())
    }

    /// MAV_CMD_MISSION_START (first and last item 0 = whole mission; ArduPlane refuses others).
    pub fn mission_start() -> Self {
        Self::new(MavCmd::MAV_CMD_MISSION_START, [0.0; 7])
    }

    /// MAV_CMD_DO_CHANGE_SPEED: speed type 0 = airspeed, 1 = groundspeed; m/s; throttle -1 = no change.
    pub fn change_speed(speed_type: u8, speed_m_s: f32) -> Self {
        Self::new(MavCmd::MAV_CMD_DO_CHANGE_SPEED, [speed_type as f32, speed_m_s, -1.0, 0.0, 0.0, 0.0, 0.0])
    }

    /// MAV_CMD_REQUEST_MESSAGE: send message `id` once (e.g. 242 HOME_POSITION).
    pub fn request_message(id: u32) -> Self {
        Self::new(MavCmd::MAV_CMD_REQUEST_MESSAGE, [id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: stream message `id` every `interval` (`None` = stop).
    pub fn set_message_interval(id: u32, interval: Option<Duration>) -> Self {
        let us = interval.map_or(-1.0, |d| d.as_micros() as f32);
        Self::new(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [id as f32, us, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    /// MAV_CMD_DO_SET_MISSION_CURRENT (param2 = 0: do not reset the mission).
    pub fn set_mission_current(seq: u16) -> Self {
        Self::new(MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT, [seq as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    fn message(&self, peer: &Peer, confirmation: u8) -> Result<MavMessage, MissionError> {
        let command = MavCmd::from_u16(self.command)
            .ok_or_else(|| MissionError::Unencodable { seq: 0, what: format!("command {}", self.command) })?;
        let p = self.params;
        Ok(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: peer.system.0,
            target_component: peer.component.0,
            confirmation,
        }))
    }
}

/// Shared retransmission bookkeeping for the request/answer machines below.
#[derive(Debug)]
struct Retry {
    timing: MissionTiming,
    rtt: RttEstimator,
    backoff: Backoff,
    interval: Duration,
    deadline: Option<Instant>,
    sent_at: Option<Instant>,
    resent: bool,
    retries: u32,
    started: Option<Instant>,
    /// Lower bound of the first timeout (commands may take a while to execute).
    floor: Duration,
}

impl Retry {
    fn new(timing: MissionTiming, rtt: RttEstimator) -> Self {
        Retry {
            floor: Duration::ZERO,
            timing,
            rtt,
            backoff: Backoff::default(),
            interval: Duration::ZERO,
            deadline: None,
            sent_at: None,
            resent: false,
            retries: 0,
            started: None,
        }
    }

    fn sent(&mut self, now: Instant) {
        if self.sent_at.is_none() {
            self.sent_at = Some(now);
            self.started = Some(now);
        } else {
            self.resent = true;
        }
        let cap = self.timing.ack_timeout;
        let rto = self.rtt.rto(&self.timing, cap).max(self.floor).min(cap);
        self.interval = self.backoff.next_interval(rto, cap);
        self.deadline = Some(now + self.interval);
    }

    fn answered(&mut self, now: Instant) {
        if let (Some(t), false) = (self.sent_at, self.resent) {
            self.rtt.sample(now - t);
        }
        self.deadline = None;
    }

    /// On an expired deadline: `Some(Ok(()))` = re-send, `Some(Err(elapsed))` = give up.
    fn expired(&mut self, now: Instant) -> Option<Result<(), Duration>> {
        let d = self.deadline?;
        if now < d {
            return None;
        }
        let since = now - self.started.unwrap_or(now);
        if self.backoff.miss(now, self.interval, self.timing.ack_timeout, &self.timing, since) {
            self.deadline = None;
            return Some(Err(now - self.started.unwrap_or(now)));
        }
        self.retries += 1;
        Some(Ok(()))
    }
}

/// MISSION_CLEAR_ALL -> MISSION_ACK.
#[derive(Debug)]
pub struct Clearer {
    peer: Peer,
    retry: Retry,
    /// A generic MAV_MISSION_ERROR seen (see the module docs of `upload`).
    error_seen: bool,
    out: VecDeque<MavMessage>,
    result: Option<Result<(), MissionError>>,
}

impl Clearer {
    pub fn new(peer: Peer, timing: MissionTiming, rtt: RttEstimator) -> Self {
        Clearer { peer, retry: Retry::new(timing, rtt), error_seen: false, out: VecDeque::new(), result: None }
    }
}

impl Machine for Clearer {
    type Output = ();

    fn start(&mut self, now: Instant) {
        self.out.push_back(wire::clear_all(&self.peer));
        self.retry.sent(now);
    }

    fn handle_message(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage) {
        if self.result.is_some() || self.retry.deadline.is_none() || !self.peer.is_from_vehicle(header) {
            return;
        }
        self.retry.backoff.heard(now);
        if let MavMessage::MISSION_ACK(a) = msg
            && self.peer.is_for_us(a.target_system, a.target_component)
            && a.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
        {
            if a.mavtype == MavMissionResult::MAV_MISSION_ERROR {
                // Maybe a stray answer to an earlier exchange: like silence, but remembered.
                self.error_seen = true;
                return;
            }
            self.retry.answered(now);
            self.result = Some(match a.mavtype {
                MavMissionResult::MAV_MISSION_ACCEPTED => Ok(()),
                other => Err(MissionError::Rejected { stage: Stage::Clear, result: other }),
            });
        }
    }

    fn handle_timeout(&mut self, now: Instant) {
        let at_cap = self.retry.interval >= self.retry.timing.ack_timeout;
        match self.retry.expired(now) {
            Some(_) if self.error_seen && at_cap => {
                self.retry.deadline = None;
                self.result = Some(Err(MissionError::Rejected {
                    stage: Stage::Clear,
                    result: MavMissionResult::MAV_MISSION_ERROR,
                }));
            }
            Some(Ok(())) => {
                self.out.push_back(wire::clear_all(&self.peer));
                self.retry.sent(now);
            }
            Some(Err(elapsed)) => {
                self.result = Some(Err(MissionError::Timeout {
                    stage: Stage::Clear,
                    waiting_for: "to MISSION_CLEAR_ALL (no MISSION_ACK)".into(),
                    retries: self.retry.retries,
                    elapsed,
                }))
            }
            None => {}
        }
    }

    fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.out.pop_front()
    }

    fn poll_timeout(&self) -> Option<Instant> {
        self.retry.deadline
    }

    fn take_result(&mut self) -> Option<Result<(), MissionError>> {
        self.result.take()
    }

    fn rtt(&self) -> RttEstimator {
        self.retry.rtt
    }
}

/// Outcome of an accepted command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandReport {
    pub retries: u32,
    pub elapsed: Duration,
}

/// COMMAND_LONG -> COMMAND_ACK, re-sent with `confirmation` incremented on timeout;
/// MAV_RESULT_IN_PROGRESS keeps waiting without re-sending.
///
/// A set-current ([`CommandSender::set_current`]) is not idempotent on ArduPlane: every
/// accepted one restarts the mission from that item. So once it is ACCEPTED it is never
/// sent again; the machine then only waits (up to [`MissionTiming::confirm_timeout`]) for
/// MISSION_CURRENT to report the expected item. It is re-sent only while no ACK came at
/// all, when the command itself was most likely lost.
#[derive(Debug)]
pub struct CommandSender {
    peer: Peer,
    command: Command,
    retry: Retry,
    confirmation: u8,
    out: VecDeque<MavMessage>,
    result: Option<Result<CommandReport, MissionError>>,
    /// For set-current: after ACCEPTED, wait for MISSION_CURRENT with this seq.
    confirm_current: Option<u16>,
    acked: bool,
    fallback_sent: bool,
    /// Last MISSION_CURRENT seq seen since the command was first sent.
    current_seen: Option<u16>,
}

impl CommandSender {
    pub fn new(peer: Peer, command: Command, timing: MissionTiming, rtt: RttEstimator) -> Self {
        let mut retry = Retry::new(timing, rtt);
        retry.floor = timing.command_min_timeout;
        CommandSender {
            peer,
            command,
            retry,
            confirmation: 0,
            out: VecDeque::new(),
            result: None,
            confirm_current: None,
            acked: false,
            fallback_sent: false,
            current_seen: None,
        }
    }

    /// MAV_CMD_DO_SET_MISSION_CURRENT to item `seq`, done when it is ACCEPTED and
    /// MISSION_CURRENT reports `expect` (in either order). `expect` differs from `seq` for
    /// a DO item: ArduPlane runs it and reports the next NAV item, never the DO item. Falls
    /// back to the MISSION_SET_CURRENT message if the command is unsupported (no ACK then:
    /// the MISSION_CURRENT report alone confirms it).
    pub fn set_current(peer: Peer, seq: u16, expect: u16, timing: MissionTiming, rtt: RttEstimator) -> Self {
        let mut c = Self::new(peer, Command::set_mission_current(seq), timing, rtt);
        c.confirm_current = Some(expect);
        c
    }

    fn stage(&self) -> Stage {
        if self.confirm_current.is_some() { Stage::SetCurrent } else { Stage::Command }
    }

    fn send(&mut self, now: Instant) {
        if self.fallback_sent {
            let seq = self.command.params[0] as u16;
            self.out.push_back(MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq,
                target_system: self.peer.system.0,
                target_component: self.peer.component.0,
            }));
        } else {
            match self.command.message(&self.peer, self.confirmation) {
                Ok(m) => self.out.push_back(m),
                Err(e) => {
                    self.result = Some(Err(e));
                    self.retry.deadline = None;
                    return;
                }
            }
            self.confirmation = self.confirmation.wrapping_add(1);
        }
        self.retry.sent(now);
    }

    fn done(&mut self, now: Instant) {
        self.retry.deadline = None;
        let elapsed = now - self.retry.started.unwrap_or(now);
        self.result = Some(Ok(CommandReport { retries: self.retry.retries, elapsed }));
    }
}

impl Machine for CommandSender {
    type Output = CommandReport;

    fn start(&mut self, now: Instant) {
        self.send(now);
    }

    fn handle_message(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage) {
        if self.result.is_some() || !self.peer.is_from_vehicle(header) {
            return;
        }
        self.retry.backoff.heard(now);
        match msg {
            MavMessage::COMMAND_ACK(a) if a.command as u16 == self.command.command && !self.acked => {
                if !self.peer.is_for_us(a.target_system, a.target_component) {
                    return;
                }
                match a.result {
                    MavResult::MAV_RESULT_ACCEPTED => {
                        self.retry.answered(now);
                        self.acked = true;
                        if self.confirm_current.is_none() || self.current_seen == self.confirm_current {
                            self.done(now);
                        } else {
                            // Now only wait for MISSION_CURRENT: a second accepted
                            // set-current would restart the item.
                            self.retry.deadline = Some(now + self.retry.timing.confirm_timeout);
                        }
                    }
                    MavResult::MAV_RESULT_IN_PROGRESS => {
                        self.retry.backoff.reset();
                        self.retry.deadline = Some(now + self.retry.timing.ack_timeout);
                    }
                    MavResult::MAV_RESULT_UNSUPPORTED if self.confirm_current.is_some() && !self.fallback_sent => {
                        self.fallback_sent = true;
                        self.acked = true;
                        self.retry.backoff.reset();
                        self.send(now);
                    }
                    other => {
                        self.retry.deadline = None;
                        self.result =
                            Some(Err(MissionError::CommandRejected { command: self.command.command, result: other }));
                    }
                }
            }
            MavMessage::MISSION_CURRENT(c) if self.confirm_current.is_some() => {
                // Done once the command was accepted and the vehicle reports the item (in
                // either order; a lost ACK is recovered by re-sending the command). With
                // the MISSION_SET_CURRENT fallback there is no ACK: the report alone counts.
                self.current_seen = Some(c.seq);
                if (self.acked || self.fallback_sent) && self.confirm_current == Some(c.seq) {
                    self.done(now);
                }
            }
            _ => {}
        }
    }

    fn handle_timeout(&mut self, now: Instant) {
        if self.acked && !self.fallback_sent {
            // Accepted, but MISSION_CURRENT never named the item: never re-sent (it would
            // restart the mission again), so this is the end.
            if self.retry.deadline.is_some_and(|d| now >= d) {
                self.retry.deadline = None;
                let expect = self.confirm_current.unwrap_or(0);
                let last = self.current_seen.map_or("none".to_string(), |s| s.to_string());
                self.result = Some(Err(MissionError::Timeout {
                    stage: self.stage(),
                    waiting_for: format!(
                        "confirming MISSION_CURRENT = {expect} after COMMAND_ACK ACCEPTED (last reported: {last})"
                    ),
                    retries: self.retry.retries,
                    elapsed: now - self.retry.started.unwrap_or(now),
                }));
            }
            return;
        }
        match self.retry.expired(now) {
            Some(Ok(())) => self.send(now),
            Some(Err(elapsed)) => {
                let waiting_for = if self.acked {
                    format!("MISSION_CURRENT = {}", self.confirm_current.unwrap_or(0))
                } else {
                    format!("to command {} (no COMMAND_ACK)", self.command.command)
                };
                let waiting_for = if self.acked { format!("confirming {waiting_for}") } else { waiting_for };
                self.result = Some(Err(MissionError::Timeout {
                    stage: self.stage(),
                    waiting_for,
                    retries: self.retry.retries,
                    elapsed,
                }));
            }
            None => {}
        }
    }

    fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.out.pop_front()
    }

    fn poll_timeout(&self) -> Option<Instant> {
        if self.result.is_some() { None } else { self.retry.deadline }
    }

    fn take_result(&mut self) -> Option<Result<CommandReport, MissionError>> {
        self.result.take()
    }

    fn rtt(&self) -> RttEstimator {
        self.retry.rtt
    }
}
