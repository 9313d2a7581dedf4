//! A MAVLink mission item exactly as it goes on the wire (MISSION_ITEM_INT), in a form
//! that the plan JSON, the exporters and the uploader all share.

use serde::{Deserialize, Serialize};

/// MAV_FRAME numbers used in missions.
pub mod frame {
    pub const GLOBAL: u8 = 0;
    pub const MISSION: u8 = 2;
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    pub const GLOBAL_INT: u8 = 5;
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;
    pub const GLOBAL_TERRAIN_ALT: u8 = 10;
    pub const GLOBAL_TERRAIN_ALT_INT: u8 = 11;

    /// The non-INT twin of an `_INT` frame (ArduPilot reads 6 back as 3 and 5 as 0).
    pub fn canonical(f: u8) -> u8 {
        match f {
            GLOBAL_INT => GLOBAL,
            GLOBAL_RELATIVE_ALT_INT => GLOBAL_RELATIVE_ALT,
            GLOBAL_TERRAIN_ALT_INT => GLOBAL_TERRAIN_ALT,
            other => other,
        }
    }
}

/// MAV_CMD numbers used in missions.
pub mod cmd {
    pub const NAV_WAYPOINT: u16 = 16;
    pub const NAV_LOITER_UNLIM: u16 = 17;
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    pub const DO_CHANGE_SPEED: u16 = 178;
    /// Commands below this are NAV commands in AP_Mission's sense (MAV_CMD_NAV_LAST): the
    /// only ones ArduPlane's MISSION_CURRENT ever names.
    pub const NAV_LAST: u16 = 95;

    pub fn is_nav(command: u16) -> bool {
        command < NAV_LAST
    }
}

/// The first NAV item after home (item 0): where a mission is started with a set-current.
pub fn first_nav_item(items: &[MissionItem]) -> Option<u16> {
    items.iter().skip(1).find(|i| cmd::is_nav(i.command)).map(|i| i.seq)
}

/// One MISSION_ITEM_INT. `x`/`y` are degrees x 1e7 for global frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MissionItem {
    pub seq: u16,
    pub frame: u8,
    pub command: u16,
    pub current: u8,
    pub autocontinue: u8,
    #[serde(with = "nan_as_null")]
    pub param1: f32,
    #[serde(with = "nan_as_null")]
    pub param2: f32,
    #[serde(with = "nan_as_null")]
    pub param3: f32,
    #[serde(with = "nan_as_null")]
    pub param4: f32,
    pub x: i32,
    pub y: i32,
    #[serde(with = "nan_as_null")]
    pub z: f32,
    /// Planned time after the common start at which the aircraft reaches this item
    /// (not sent; for monitoring).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned_time_s: Option<f64>,
}

/// JSON has no NaN; MAVLink uses NaN for "no change" params. Write it as `null`, as
/// QGroundControl does in `.plan` files.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
        if v.is_nan() { s.serialize_none() } else { s.serialize_f32(*v) }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
        Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
    }
}

impl MissionItem {
    /// A NAV_WAYPOINT at (`x`, `y`, `z`) in `frame`, every param 0, autocontinue on.
    pub fn nav_waypoint(seq: u16, frame: u8, x: i32, y: i32, z: f32) -> MissionItem {
        MissionItem {
            seq,
            frame,
            command: cmd::NAV_WAYPOINT,
            current: 0,
            autocontinue: 1,
            param1: 0.0,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            x,
            y,
            z,
            planned_time_s: None,
        }
    }

    /// Equality as a read-back check needs it: frames compared by their non-INT twin,
    /// NaN equal to NaN, floats bit-compared after the f32 round trip the wire imposes.
    pub fn same_on_vehicle(&self, other: &MissionItem) -> bool {
        fn feq(a: f32, b: f32) -> bool {
            (a.is_nan() && b.is_nan()) || a == b
        }
        self.seq == other.seq
            && frame::canonical(self.frame) == frame::canonical(other.frame)
            && self.command == other.command
            && self.autocontinue == other.autocontinue
            && feq(self.param1, other.param1)
            && feq(self.param2, other.param2)
            && feq(self.param3, other.param3)
            && feq(self.param4, other.param4)
            && self.x == other.x
            && self.y == other.y
            && feq(self.z, other.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_round_trips_through_json_as_null() {
        let it = MissionItem {
            seq: 1,
            frame: frame::GLOBAL_RELATIVE_ALT_INT,
            command: cmd::NAV_WAYPOINT,
            current: 0,
            autocontinue: 1,
            param1: 0.0,
            param2: 5.0,
            param3: 0.0,
            param4: f32::NAN,
            x: 223149000,
            y: 873105000,
            z: 200.0,
            planned_time_s: Some(1.5),
        };
        let j = serde_json::to_string(&it).unwrap();
        assert!(j.contains("\"param4\":null"), "{j}");
        let back: MissionItem = serde_json::from_str(&j).unwrap();
        assert!(back.same_on_vehicle(&it));
        let mut readback = it;
        readback.frame = frame::GLOBAL_RELATIVE_ALT;
        assert!(readback.same_on_vehicle(&it));
    }
}
