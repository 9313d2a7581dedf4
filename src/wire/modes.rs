//! Autopilot flight modes as numbers on the wire (HEARTBEAT.custom_mode and
//! MAV_CMD_DO_SET_MODE's param2), in one place.

/// ArduPlane's custom modes (`Plane::Mode::Number` in ArduPilot 4.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ArduPlaneMode {
    Manual = 0,
    Circle = 1,
    Stabilize = 2,
    Training = 3,
    Acro = 4,
    FlyByWireA = 5,
    FlyByWireB = 6,
    Cruise = 7,
    Autotune = 8,
    Auto = 10,
    Rtl = 11,
    Loiter = 12,
    Takeoff = 13,
    AvoidAdsb = 14,
    Guided = 15,
}

impl ArduPlaneMode {
    pub const ALL: [ArduPlaneMode; 15] = [
        Self::Manual,
        Self::Circle,
        Self::Stabilize,
        Self::Training,
        Self::Acro,
        Self::FlyByWireA,
        Self::FlyByWireB,
        Self::Cruise,
        Self::Autotune,
        Self::Auto,
        Self::Rtl,
        Self::Loiter,
        Self::Takeoff,
        Self::AvoidAdsb,
        Self::Guided,
    ];

    /// The number ArduPlane sends and takes.
    pub const fn number(self) -> u32 {
        self as u32
    }

    /// The mode of a HEARTBEAT's `custom_mode`, if ArduPlane has one by that number.
    pub fn from_number(n: u32) -> Option<ArduPlaneMode> {
        Self::ALL.into_iter().find(|m| m.number() == n)
    }

    /// The name ArduPilot's ground stations show.
    pub fn name(self) -> &'static str {
        match self {
            Self::Manual => "MANUAL",
            Self::Circle => "CIRCLE",
            Self::Stabilize => "STABILIZE",
            Self::Training => "TRAINING",
            Self::Acro => "ACRO",
            Self::FlyByWireA => "FBWA",
            Self::FlyByWireB => "FBWB",
            Self::Cruise => "CRUISE",
            Self::Autotune => "AUTOTUNE",
            Self::Auto => "AUTO",
            Self::Rtl => "RTL",
            Self::Loiter => "LOITER",
            Self::Takeoff => "TAKEOFF",
            Self::AvoidAdsb => "AVOID_ADSB",
            Self::Guided => "GUIDED",
        }
    }

    /// Whether ArduPlane obeys DO_CHANGE_SPEED in this mode (AUTO and GUIDED only).
    pub fn takes_speed_commands(self) -> bool {
        matches!(self, Self::Auto | Self::Guided)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip_and_have_names() {
        for m in ArduPlaneMode::ALL {
            assert_eq!(ArduPlaneMode::from_number(m.number()), Some(m));
            assert!(!m.name().is_empty());
        }
        assert_eq!(ArduPlaneMode::Auto.number(), 10);
        assert_eq!(ArduPlaneMode::from_number(9), None);
    }
}
