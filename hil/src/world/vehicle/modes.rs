//! ArduCopter flight modes (custom_mode numbers as ArduPilot reports them in HEARTBEAT).

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CopterMode {
    Stabilize,
    AltHold,
    Guided,
    Loiter,
    Rtl,
    Land,
    Brake,
}

impl CopterMode {
    pub const ALL: [CopterMode; 7] = [
        CopterMode::Stabilize,
        CopterMode::AltHold,
        CopterMode::Guided,
        CopterMode::Loiter,
        CopterMode::Rtl,
        CopterMode::Land,
        CopterMode::Brake,
    ];

    pub fn custom_mode(self) -> u32 {
        match self {
            CopterMode::Stabilize => 0,
            CopterMode::AltHold => 2,
            CopterMode::Guided => 4,
            CopterMode::Loiter => 5,
            CopterMode::Rtl => 6,
            CopterMode::Land => 9,
            CopterMode::Brake => 17,
        }
    }

    /// `None` for modes this simulator does not fly (AUTO, ACRO, …).
    pub fn from_custom_mode(m: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.custom_mode() == m)
    }

    pub fn name(self) -> &'static str {
        match self {
            CopterMode::Stabilize => "STABILIZE",
            CopterMode::AltHold => "ALT_HOLD",
            CopterMode::Guided => "GUIDED",
            CopterMode::Loiter => "LOITER",
            CopterMode::Rtl => "RTL",
            CopterMode::Land => "LAND",
            CopterMode::Brake => "BRAKE",
        }
    }

    /// ArduCopter refuses to arm in RTL and LAND.
    pub fn armable(self) -> bool {
        !matches!(self, CopterMode::Rtl | CopterMode::Land)
    }

    /// Needs a position estimate (GPS) to enter.
    pub fn needs_position(self) -> bool {
        matches!(
            self,
            CopterMode::Guided | CopterMode::Loiter | CopterMode::Rtl | CopterMode::Brake
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_mode_numbers_round_trip() {
        assert_eq!(CopterMode::Guided.custom_mode(), 4);
        assert_eq!(CopterMode::Land.custom_mode(), 9);
        assert_eq!(CopterMode::Rtl.custom_mode(), 6);
        for m in CopterMode::ALL {
            assert_eq!(CopterMode::from_custom_mode(m.custom_mode()), Some(m));
        }
        assert_eq!(CopterMode::from_custom_mode(3), None);
    }
}
