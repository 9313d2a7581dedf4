//! The read-back check: what the vehicle holds must be what was uploaded.

use super::error::{MissionError, Stage};
use crate::mission::MissionItem;
use crate::mission::items::{cmd, frame};

/// How to compare item 0, which ArduPilot replaces by the home position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Item0 {
    /// Compare like every other item.
    #[default]
    Strict,
    /// Only the command must match (ArduPilot: item 0 always reads back as home).
    Loose,
}

/// What the vehicle is expected to do to an item when it stores it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Storage {
    /// Stored as sent (PX4, MAVSDK); only `_INT` frames may come back as their twins.
    #[default]
    Exact,
    /// ArduPlane's `AP_Mission` packing (see [`ardupilot_plane_stored`]).
    ArduPlane,
}

/// The item as ArduPlane reads it back, from `AP_Mission::mavlink_int_to_mission_cmd` and
/// `mission_cmd_to_mavlink_int`: every read-back starts from param1..4 = 0, frame 0 and
/// autocontinue 1; positions are kept (the altitude to the centimetre); per command:
/// NAV_WAYPOINT keeps param2 (acceptance radius) and param3 (pass-by) as whole metres
/// 0..255 and drops param1 and param4; NAV_LOITER_UNLIM keeps the radius in param3 (whole
/// metres, sign = direction); DO_CHANGE_SPEED keeps param1 (speed type, whole), param2 and
/// param3 and has no position (frame 0). Items of other commands are returned unchanged
/// (not modelled: compared as sent).
pub fn ardupilot_plane_stored(item: &MissionItem) -> MissionItem {
    fn byte(v: f32) -> f32 {
        if v.is_finite() && v >= 0.0 { v.trunc().min(255.0) } else { v }
    }
    let mut it = *item;
    // (The altitude is kept in int32 centimetres: [`verify_stored`] allows 1 cm.)
    let positional = |it: &mut MissionItem| it.frame = frame::canonical(it.frame);
    match item.command {
        cmd::NAV_WAYPOINT => {
            it.param1 = 0.0;
            it.param2 = byte(item.param2);
            it.param3 = byte(item.param3);
            it.param4 = 0.0;
            positional(&mut it);
        }
        cmd::NAV_LOITER_UNLIM => {
            it.param1 = 0.0;
            it.param2 = 0.0;
            if item.param3.is_finite() {
                it.param3 = item.param3.abs().trunc().min(65535.0).copysign(item.param3);
            }
            it.param4 = 0.0;
            positional(&mut it);
        }
        cmd::NAV_RETURN_TO_LAUNCH => {
            it.param1 = 0.0;
            it.param2 = 0.0;
            it.param3 = 0.0;
            it.param4 = 0.0;
            it.frame = frame::GLOBAL;
            it.x = 0;
            it.y = 0;
            it.z = 0.0;
        }
        cmd::DO_CHANGE_SPEED => {
            if item.param1.is_finite() && item.param1 >= 0.0 {
                it.param1 = item.param1.trunc();
            }
            it.param4 = 0.0;
            it.frame = frame::GLOBAL;
            it.x = 0;
            it.y = 0;
            it.z = 0.0;
        }
        _ => return it,
    }
    it.autocontinue = 1;
    it
}

/// Compare item by item with [`MissionItem::same_on_vehicle`] (frames 6 = 3, 5 = 0).
pub fn verify(sent: &[MissionItem], got: &[MissionItem], item0: Item0) -> Result<(), MissionError> {
    verify_stored(sent, got, item0, Storage::Exact)
}

/// [`verify`], also accepting each item as the vehicle's known storage rules change it
/// (with [`Storage::ArduPlane`] an item matches as sent or as ArduPlane stores it).
pub fn verify_stored(
    sent: &[MissionItem],
    got: &[MissionItem],
    item0: Item0,
    storage: Storage,
) -> Result<(), MissionError> {
    if sent.len() != got.len() {
        return Err(MissionError::CountMismatch { stage: Stage::Verify, sent: sent.len(), got: got.len() });
    }
    for (i, (s, g)) in sent.iter().zip(got).enumerate() {
        let mut exact = *s;
        exact.seq = i as u16;
        let ok = if i == 0 && item0 == Item0::Loose {
            exact.command == g.command
        } else {
            exact.same_on_vehicle(g)
                || storage == Storage::ArduPlane && {
                    // As ArduPlane stores it (emulators that store items as sent pass above).
                    let mut stored = ardupilot_plane_stored(&exact);
                    if (stored.z - g.z).abs() <= 0.0101 {
                        stored.z = g.z; // int32 centimetres on the vehicle
                    }
                    stored.same_on_vehicle(g)
                }
        };
        if !ok {
            let expected = if storage == Storage::ArduPlane { ardupilot_plane_stored(&exact) } else { exact };
            return Err(MissionError::Mismatch { seq: i as u16, sent: Box::new(expected), got: Box::new(*g) });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp() -> MissionItem {
        MissionItem {
            seq: 0,
            frame: frame::GLOBAL_RELATIVE_ALT_INT,
            command: cmd::NAV_WAYPOINT,
            current: 0,
            autocontinue: 1,
            param1: 3.0,
            param2: 12.7,
            param3: 300.0,
            param4: f32::NAN,
            x: 223_149_000,
            y: 873_105_000,
            z: 120.0,
            planned_time_s: None,
        }
    }

    #[test]
    fn ardupilot_plane_storage_rules() {
        let s = ardupilot_plane_stored(&wp());
        assert_eq!((s.param1, s.param2, s.param3, s.param4), (0.0, 12.0, 255.0, 0.0));
        assert_eq!(s.frame, frame::GLOBAL_RELATIVE_ALT);
        assert_eq!((s.x, s.y, s.z), (223_149_000, 873_105_000, 120.0));
        let speed = MissionItem {
            seq: 1,
            command: cmd::DO_CHANGE_SPEED,
            frame: frame::MISSION,
            param1: 0.0,
            param2: 22.5,
            param3: -1.0,
            x: 0,
            y: 0,
            z: 0.0,
            ..wp()
        };
        let s = ardupilot_plane_stored(&speed);
        assert_eq!((s.frame, s.param1, s.param2, s.param3, s.param4), (frame::GLOBAL, 0.0, 22.5, -1.0, 0.0));
        // Exact storage would flag it; the ArduPlane rules accept the read-back.
        assert!(verify(&[wp()], &[ardupilot_plane_stored(&wp())], Item0::Strict).is_err());
        verify_stored(&[wp(), speed], &[ardupilot_plane_stored(&wp()), s], Item0::Strict, Storage::ArduPlane).unwrap();
        // Centimetre altitude rounding is fine; a real difference is still one.
        let mut back = ardupilot_plane_stored(&wp());
        back.z = 120.009;
        verify_stored(&[wp()], &[back], Item0::Strict, Storage::ArduPlane).unwrap();
        back.z = 120.02;
        assert!(verify_stored(&[wp()], &[back], Item0::Strict, Storage::ArduPlane).is_err());
        let mut moved = ardupilot_plane_stored(&wp());
        moved.x += 1;
        assert!(verify_stored(&[wp()], &[moved], Item0::Strict, Storage::ArduPlane).is_err());
    }
}
