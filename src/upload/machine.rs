//! The interface every sans-IO protocol machine implements: messages and clock ticks in,
//! messages and one result out. Time is always passed in, never read.

use super::error::MissionError;
use super::timing::RttEstimator;
use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;
use std::time::Instant;

/// Progress of a mission transfer, for a `watch` channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Progress {
    pub direction: Direction,
    /// Distinct items sent (upload) or received (download).
    pub done: u16,
    pub total: u16,
    /// Our retransmissions so far.
    pub retries: u32,
    pub finished: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub enum Direction {
    #[default]
    Upload,
    Download,
}

/// A sans-IO exchange with one vehicle.
///
/// Drive it with: [`Machine::start`] once, then [`Machine::handle_message`] for every frame
/// from the vehicle's system and [`Machine::handle_timeout`] when [`Machine::poll_timeout`]
/// has passed; after each call send everything [`Machine::poll_transmit`] yields and check
/// [`Machine::take_result`].
pub trait Machine: Send {
    type Output: Send + 'static;
    fn start(&mut self, now: Instant);
    fn handle_message(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage);
    fn handle_timeout(&mut self, now: Instant);
    fn poll_transmit(&mut self) -> Option<MavMessage>;
    /// When to call `handle_timeout` next (`None` once finished).
    fn poll_timeout(&self) -> Option<Instant>;
    /// The result, once (afterwards `None`).
    fn take_result(&mut self) -> Option<Result<Self::Output, MissionError>>;
    fn progress(&self) -> Option<Progress> {
        None
    }
    /// The round-trip estimate, carried from one exchange to the next.
    fn rtt(&self) -> RttEstimator;
}
