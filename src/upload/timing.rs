//! Timeouts, retries and the round-trip estimate shared by the protocol machines.

use std::time::{Duration, Instant};

/// Timeouts and retries of the mission protocol, client side.
///
/// The defaults are QGroundControl's (1.5 s ack, 250 ms item, 5 retries) as *upper bounds*:
/// once a round trip has been measured, a missing answer is re-sent after
/// `srtt + 4 * rttvar` (never less than `min_rto`), doubling on every further miss up to
/// the QGC timeout of the phase; the operation fails after `max_retries` misses *at* that
/// full timeout. So a dead vehicle fails about as fast as with QGC, and a lossy link recovers
/// in a few round trips instead of waiting for the vehicle's own (0.25-1 s) re-request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionTiming {
    /// Wait for MISSION_REQUEST after MISSION_COUNT, for MISSION_ACK, for MISSION_COUNT
    /// after MISSION_REQUEST_LIST, for COMMAND_ACK.
    pub ack_timeout: Duration,
    /// Wait for the next request (upload) or item (download).
    pub item_timeout: Duration,
    /// Misses at the full timeout before giving up.
    pub max_retries: u32,
    /// Floor of the adaptive retransmission timeout.
    pub min_rto: Duration,
    /// When the next request of an upload is overdue, re-send the last requested item and
    /// send the following ones unrequested, up to one past the highest sent so far (at
    /// most 8 ahead). This covers a lost request as well as a lost item; autopilots drop or
    /// NACK (MAV_MISSION_INVALID_SEQUENCE) the copies they do not need, and go on.
    pub speculative: bool,
    /// Re-send items on our own timeout at all. `false` leaves recovery to the vehicle's
    /// re-requests (a plain QGC-like uploader), for vehicles that store every item they
    /// receive, duplicates included (MAVSDK's MissionRawServer does).
    pub proactive: bool,
    /// After the last item, wait at least this long before re-sending it: recent ArduPilot
    /// defers its final MISSION_ACK until its mission checksum is ready (500 ms of no change).
    pub final_ack_wait: Duration,
    /// Wait at least this long for a COMMAND_ACK before re-sending a command (execution
    /// takes longer than a round trip; the re-send carries `confirmation` + 1).
    pub command_min_timeout: Duration,
    /// Give up after this long without progress even if the vehicle is heard (alive but
    /// not answering the exchange); misses only count towards `max_retries` while the
    /// vehicle is silent, so a lossy link to a live vehicle is retried until then.
    pub stall_timeout: Duration,
    /// The vehicle counts as alive while anything (heartbeat, telemetry) arrived this
    /// recently.
    pub alive_window: Duration,
    /// After an accepted set-current, how long MISSION_CURRENT may take to name the item
    /// (ArduPilot streams it at its EXT_STAT rate, 1 Hz by default).
    pub confirm_timeout: Duration,
}

impl MissionTiming {
    /// Answer requests only: no re-sent or speculative items (see [`MissionTiming::proactive`]).
    pub fn conservative(self) -> Self {
        MissionTiming { speculative: false, proactive: false, ..self }
    }
}

impl Default for MissionTiming {
    fn default() -> Self {
        MissionTiming {
            ack_timeout: Duration::from_millis(1500),
            item_timeout: Duration::from_millis(250),
            max_retries: 5,
            min_rto: Duration::from_millis(2),
            speculative: true,
            proactive: true,
            final_ack_wait: Duration::from_millis(700),
            command_min_timeout: Duration::from_millis(100),
            stall_timeout: Duration::from_secs(15),
            alive_window: Duration::from_millis(2500),
            confirm_timeout: Duration::from_secs(3),
        }
    }
}

/// Round-trip estimator (RFC 6298: smoothed RTT and variance, Karn's rule applied by the
/// callers, which only sample exchanges whose request was sent once).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RttEstimator {
    srtt: Option<Duration>,
    rttvar: Duration,
    samples: u64,
}

impl RttEstimator {
    pub fn sample(&mut self, r: Duration) {
        self.samples += 1;
        match self.srtt {
            None => {
                self.srtt = Some(r);
                self.rttvar = r / 2;
            }
            Some(s) => {
                let diff = s.abs_diff(r);
                self.rttvar = (self.rttvar * 3 + diff) / 4;
                self.srtt = Some((s * 7 + r) / 8);
            }
        }
    }

    /// Smoothed round trip, once measured.
    pub fn srtt(&self) -> Option<Duration> {
        self.srtt
    }

    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// First retransmission timeout for a phase whose full timeout is `cap`.
    pub fn rto(&self, timing: &MissionTiming, cap: Duration) -> Duration {
        match self.srtt {
            None => cap.min(timing.item_timeout),
            Some(s) => (s + self.rttvar * 4).max(timing.min_rto).min(cap),
        }
    }
}

/// Exponential backoff from the RTO up to the phase's full timeout, counting the misses at
/// the full timeout.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Backoff {
    attempt: u32,
    full_misses: u32,
    last_heard: Option<Instant>,
}

impl Backoff {
    /// Interval before the next retransmission; call once per (re)transmission.
    pub fn next_interval(&mut self, rto: Duration, cap: Duration) -> Duration {
        let iv = rto.saturating_mul(1u32 << self.attempt.min(16)).min(cap);
        self.attempt += 1;
        iv
    }

    /// Something arrived from the vehicle (any message: it is alive, the link is lossy).
    pub fn heard(&mut self, now: Instant) {
        self.last_heard = Some(now);
    }

    /// Record a miss (the deadline passed); true when the operation should give up:
    /// after `max_retries` misses at the full timeout while nothing at all was heard from
    /// the vehicle for `alive_window`, or when nothing has progressed for `stall_timeout`.
    pub fn miss(
        &mut self,
        now: Instant,
        last_interval: Duration,
        cap: Duration,
        timing: &MissionTiming,
        since_progress: Duration,
    ) -> bool {
        if since_progress >= timing.stall_timeout {
            return true;
        }
        let alive = self.last_heard.is_some_and(|t| now.saturating_duration_since(t) < timing.alive_window);
        if last_interval >= cap && !alive {
            self.full_misses += 1;
        }
        self.full_misses > timing.max_retries
    }

    pub fn reset(&mut self) {
        let last_heard = self.last_heard;
        *self = Backoff { last_heard, ..Backoff::default() };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rto_adapts_and_is_bounded() {
        let t = MissionTiming::default();
        let mut e = RttEstimator::default();
        assert_eq!(e.rto(&t, t.ack_timeout), t.item_timeout);
        for _ in 0..20 {
            e.sample(Duration::from_millis(40));
        }
        let rto = e.rto(&t, t.ack_timeout);
        assert!(rto >= Duration::from_millis(40) && rto < Duration::from_millis(60), "{rto:?}");
        e.sample(Duration::from_secs(10));
        assert_eq!(e.rto(&t, t.item_timeout), t.item_timeout);
        let mut fast = RttEstimator::default();
        fast.sample(Duration::from_micros(50));
        assert_eq!(fast.rto(&t, t.item_timeout), t.min_rto);
    }

    #[test]
    fn backoff_doubles_to_cap_then_gives_up_after_max_retries() {
        let t = MissionTiming::default();
        let (rto, cap) = (Duration::from_millis(10), Duration::from_millis(250));
        let mut b = Backoff::default();
        let mut ivs = Vec::new();
        loop {
            let iv = b.next_interval(rto, cap);
            ivs.push(iv.as_millis());
            if b.miss(Instant::now(), iv, cap, &t, Duration::ZERO) {
                break;
            }
        }
        assert_eq!(ivs, vec![10, 20, 40, 80, 160, 250, 250, 250, 250, 250, 250]);
        // A vehicle that is heard is retried until the stall timeout.
        let mut b = Backoff::default();
        let now = Instant::now();
        for _ in 0..100 {
            let iv = b.next_interval(rto, cap);
            b.heard(now);
            assert!(!b.miss(now, iv, cap, &t, Duration::from_secs(1)));
        }
        assert!(b.miss(now, cap, cap, &t, t.stall_timeout));
    }
}
