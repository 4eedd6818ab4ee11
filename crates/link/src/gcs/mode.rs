//! PX4's custom-mode encoding, which MAVSDK and QGroundControl decode for any autopilot that is
//! not ArduPilot: `HEARTBEAT.custom_mode = main << 16 | sub << 24`, and `MAV_CMD_DO_SET_MODE`
//! with param2 = main, param3 = sub.

use std::fmt;

/// A PX4 flight mode: main mode and sub mode (sub is 0 outside AUTO).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Px4Mode {
    /// `PX4_CUSTOM_MAIN_MODE_*`.
    pub main: u8,
    /// `PX4_CUSTOM_SUB_MODE_AUTO_*` when `main` is AUTO, else 0.
    pub sub: u8,
}

/// PX4 main mode MANUAL.
pub const PX4_MAIN_MODE_MANUAL: u8 = 1;
/// PX4 main mode ALTCTL (altitude control: here, altitude-and-attitude hold).
pub const PX4_MAIN_MODE_ALTCTL: u8 = 2;
/// PX4 main mode POSCTL.
pub const PX4_MAIN_MODE_POSCTL: u8 = 3;
/// PX4 main mode AUTO.
pub const PX4_MAIN_MODE_AUTO: u8 = 4;
/// PX4 main mode ACRO.
pub const PX4_MAIN_MODE_ACRO: u8 = 5;
/// PX4 main mode OFFBOARD.
pub const PX4_MAIN_MODE_OFFBOARD: u8 = 6;
/// PX4 main mode STABILIZED.
pub const PX4_MAIN_MODE_STABILIZED: u8 = 7;
/// PX4 AUTO sub mode READY.
pub const PX4_AUTO_SUB_MODE_READY: u8 = 1;
/// PX4 AUTO sub mode TAKEOFF.
pub const PX4_AUTO_SUB_MODE_TAKEOFF: u8 = 2;
/// PX4 AUTO sub mode LOITER (MAVSDK's "Hold").
pub const PX4_AUTO_SUB_MODE_LOITER: u8 = 3;
/// PX4 AUTO sub mode MISSION: a pre-planned trajectory, which is what a scenario flight is.
pub const PX4_AUTO_SUB_MODE_MISSION: u8 = 4;
/// PX4 AUTO sub mode RTL.
pub const PX4_AUTO_SUB_MODE_RTL: u8 = 5;
/// PX4 AUTO sub mode LAND.
pub const PX4_AUTO_SUB_MODE_LAND: u8 = 6;

impl Px4Mode {
    /// ALTCTL (2): altitude-and-attitude hold.
    pub const ALTCTL: Px4Mode = Px4Mode {
        main: PX4_MAIN_MODE_ALTCTL,
        sub: 0,
    };
    /// OFFBOARD (6): setpoints streamed by a ground tool.
    pub const OFFBOARD: Px4Mode = Px4Mode {
        main: PX4_MAIN_MODE_OFFBOARD,
        sub: 0,
    };
    /// AUTO.TAKEOFF (4/2).
    pub const AUTO_TAKEOFF: Px4Mode = Px4Mode {
        main: PX4_MAIN_MODE_AUTO,
        sub: PX4_AUTO_SUB_MODE_TAKEOFF,
    };
    /// AUTO.LOITER (4/3), MAVSDK's `hold()`.
    pub const AUTO_LOITER: Px4Mode = Px4Mode {
        main: PX4_MAIN_MODE_AUTO,
        sub: PX4_AUTO_SUB_MODE_LOITER,
    };
    /// AUTO.MISSION (4/4): a scenario's trajectory.
    pub const AUTO_MISSION: Px4Mode = Px4Mode {
        main: PX4_MAIN_MODE_AUTO,
        sub: PX4_AUTO_SUB_MODE_MISSION,
    };
    /// AUTO.LAND (4/6).
    pub const AUTO_LAND: Px4Mode = Px4Mode {
        main: PX4_MAIN_MODE_AUTO,
        sub: PX4_AUTO_SUB_MODE_LAND,
    };

    /// A mode from its main and sub mode.
    pub const fn new(main: u8, sub: u8) -> Self {
        Self { main, sub }
    }

    /// The `HEARTBEAT.custom_mode` value: `main << 16 | sub << 24`.
    pub const fn custom_mode(self) -> u32 {
        ((self.main as u32) << 16) | ((self.sub as u32) << 24)
    }

    /// Decodes `HEARTBEAT.custom_mode` (the low 16 bits are unused in PX4's encoding).
    pub const fn from_custom_mode(custom_mode: u32) -> Self {
        Self {
            main: ((custom_mode >> 16) & 0xFF) as u8,
            sub: ((custom_mode >> 24) & 0xFF) as u8,
        }
    }

    /// PX4's name of the mode, as QGroundControl shows it (`"AUTO.LAND"`, `"OFFBOARD"`, …).
    pub fn name(self) -> &'static str {
        match (self.main, self.sub) {
            (PX4_MAIN_MODE_MANUAL, _) => "MANUAL",
            (PX4_MAIN_MODE_ALTCTL, _) => "ALTCTL",
            (PX4_MAIN_MODE_POSCTL, _) => "POSCTL",
            (PX4_MAIN_MODE_AUTO, PX4_AUTO_SUB_MODE_READY) => "AUTO.READY",
            (PX4_MAIN_MODE_AUTO, PX4_AUTO_SUB_MODE_TAKEOFF) => "AUTO.TAKEOFF",
            (PX4_MAIN_MODE_AUTO, PX4_AUTO_SUB_MODE_LOITER) => "AUTO.LOITER",
            (PX4_MAIN_MODE_AUTO, PX4_AUTO_SUB_MODE_MISSION) => "AUTO.MISSION",
            (PX4_MAIN_MODE_AUTO, PX4_AUTO_SUB_MODE_RTL) => "AUTO.RTL",
            (PX4_MAIN_MODE_AUTO, PX4_AUTO_SUB_MODE_LAND) => "AUTO.LAND",
            (PX4_MAIN_MODE_AUTO, _) => "AUTO",
            (PX4_MAIN_MODE_ACRO, _) => "ACRO",
            (PX4_MAIN_MODE_OFFBOARD, _) => "OFFBOARD",
            (PX4_MAIN_MODE_STABILIZED, _) => "STABILIZED",
            _ => "UNKNOWN",
        }
    }
}

impl fmt::Display for Px4Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}/{})", self.name(), self.main, self.sub)
    }
}

/// PX4's custom-mode encoding: `main << 16 | sub << 24`.
pub fn px4_custom_mode(main_mode: u8, sub_mode: u8) -> u32 {
    Px4Mode::new(main_mode, sub_mode).custom_mode()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_mode_matches_px4_numbers() {
        // PX4's commander: OFFBOARD = 6 << 16 = 393216, AUTO.LAND = 4 << 16 | 6 << 24.
        assert_eq!(Px4Mode::OFFBOARD.custom_mode(), 393_216);
        assert_eq!(Px4Mode::ALTCTL.custom_mode(), 131_072);
        assert_eq!(Px4Mode::AUTO_TAKEOFF.custom_mode(), (4 << 16) | (2 << 24));
        assert_eq!(Px4Mode::AUTO_LAND.custom_mode(), 100_925_440);
        for m in [
            Px4Mode::ALTCTL,
            Px4Mode::OFFBOARD,
            Px4Mode::AUTO_TAKEOFF,
            Px4Mode::AUTO_LAND,
            Px4Mode::AUTO_LOITER,
        ] {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), m);
        }
        assert_eq!(Px4Mode::AUTO_LAND.name(), "AUTO.LAND");
    }
}
