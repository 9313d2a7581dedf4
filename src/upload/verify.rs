//! The read-back check: what the vehicle holds must be what was uploaded.

use super::error::{MissionError, Stage};
use crate::mission::MissionItem;

/// How to compare item 0, which ArduPilot replaces by the home position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Item0 {
    /// Compare like every other item.
    #[default]
    Strict,
    /// Only the command must match (ArduPilot: item 0 always reads back as home).
    Loose,
}

/// Compare item by item with [`MissionItem::same_on_vehicle`] (frames 6 = 3, 5 = 0).
pub fn verify(sent: &[MissionItem], got: &[MissionItem], item0: Item0) -> Result<(), MissionError> {
    if sent.len() != got.len() {
        return Err(MissionError::CountMismatch { stage: Stage::Verify, sent: sent.len(), got: got.len() });
    }
    for (i, (s, g)) in sent.iter().zip(got).enumerate() {
        let mut s = *s;
        s.seq = i as u16;
        let ok = if i == 0 && item0 == Item0::Loose { s.command == g.command } else { s.same_on_vehicle(g) };
        if !ok {
            return Err(MissionError::Mismatch { seq: i as u16, sent: Box::new(s), got: Box::new(*g) });
        }
    }
    Ok(())
}
