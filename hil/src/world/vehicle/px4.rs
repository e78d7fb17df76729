//! The PX4 personality of the simulated autopilot: PX4's mode set and custom-mode encoding
//! (main mode in bits 16..24, sub mode in bits 24..32 of HEARTBEAT.custom_mode), and the
//! OFFBOARD rules of PX4's commander:
//! - the switch to OFFBOARD is refused unless the companion has streamed setpoints at ≥ 2 Hz
//!   for ≥ 1 s (the "offboard control signal"), also while not in OFFBOARD;
//! - in OFFBOARD, when the stream stops for COM_OF_LOSS_T (1 s), the offboard-loss failsafe
//!   switches to Hold (AUTO_LOITER; AUTO_LAND without a position estimate), COM_OBL_RC_ACT's
//!   behaviour without an RC transmitter.
//!
//! How each PX4 mode flies maps onto the shared flight behaviours ([`CopterMode`]); the PX4
//! mode itself is what is reported and what the commands act on. See docs/hil.md.

use super::modes::CopterMode;

/// COM_OF_LOSS_T: OFFBOARD is lost after this long without a setpoint.
pub const OFFBOARD_LOSS_S: f64 = 1.0;
/// The stream must have lasted this long before OFFBOARD is accepted…
pub const OFFBOARD_PRESTREAM_S: f64 = 1.0;
/// …with no gap longer than this (2 Hz).
pub const OFFBOARD_MAX_GAP_S: f64 = 0.5;
/// MIS_TAKEOFF_ALT: the takeoff altitude above home when NAV_TAKEOFF gives none (NaN) or one
/// below it.
pub const DEFAULT_TAKEOFF_ALT_M: f64 = 2.5;
/// COM_DISARM_LAND: auto-disarm this long after landing.
pub const DISARM_AFTER_LAND_S: f64 = 2.0;

pub const MAIN_MANUAL: u32 = 1;
pub const MAIN_ALTCTL: u32 = 2;
pub const MAIN_POSCTL: u32 = 3;
pub const MAIN_AUTO: u32 = 4;
pub const MAIN_OFFBOARD: u32 = 6;
pub const MAIN_STABILIZED: u32 = 7;
pub const SUB_AUTO_TAKEOFF: u32 = 2;
pub const SUB_AUTO_LOITER: u32 = 3;
pub const SUB_AUTO_RTL: u32 = 5;
pub const SUB_AUTO_LAND: u32 = 6;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Px4Mode {
    Manual,
    Stabilized,
    Altctl,
    Posctl,
    Offboard,
    AutoTakeoff,
    /// "Hold".
    AutoLoiter,
    AutoRtl,
    AutoLand,
}

impl Px4Mode {
    pub const ALL: [Px4Mode; 9] = [
        Px4Mode::Manual,
        Px4Mode::Stabilized,
        Px4Mode::Altctl,
        Px4Mode::Posctl,
        Px4Mode::Offboard,
        Px4Mode::AutoTakeoff,
        Px4Mode::AutoLoiter,
        Px4Mode::AutoRtl,
        Px4Mode::AutoLand,
    ];

    /// (main mode, sub mode).
    pub fn main_sub(self) -> (u32, u32) {
        match self {
            Px4Mode::Manual => (MAIN_MANUAL, 0),
            Px4Mode::Stabilized => (MAIN_STABILIZED, 0),
            Px4Mode::Altctl => (MAIN_ALTCTL, 0),
            Px4Mode::Posctl => (MAIN_POSCTL, 0),
            Px4Mode::Offboard => (MAIN_OFFBOARD, 0),
            Px4Mode::AutoTakeoff => (MAIN_AUTO, SUB_AUTO_TAKEOFF),
            Px4Mode::AutoLoiter => (MAIN_AUTO, SUB_AUTO_LOITER),
            Px4Mode::AutoRtl => (MAIN_AUTO, SUB_AUTO_RTL),
            Px4Mode::AutoLand => (MAIN_AUTO, SUB_AUTO_LAND),
        }
    }

    /// HEARTBEAT.custom_mode.
    pub fn custom_mode(self) -> u32 {
        let (main, sub) = self.main_sub();
        (main << 16) | (sub << 24)
    }

    /// From DO_SET_MODE's param2/param3 (main, sub). Non-AUTO main modes ignore the sub mode,
    /// as PX4 does; AUTO needs a sub mode we fly (MISSION, FOLLOW_TARGET, … are not simulated).
    pub fn from_main_sub(main: u32, sub: u32) -> Option<Self> {
        Some(match main {
            MAIN_MANUAL => Px4Mode::Manual,
            MAIN_STABILIZED => Px4Mode::Stabilized,
            MAIN_ALTCTL => Px4Mode::Altctl,
            MAIN_POSCTL => Px4Mode::Posctl,
            MAIN_OFFBOARD => Px4Mode::Offboard,
            MAIN_AUTO => match sub {
                SUB_AUTO_TAKEOFF => Px4Mode::AutoTakeoff,
                SUB_AUTO_LOITER => Px4Mode::AutoLoiter,
                SUB_AUTO_RTL => Px4Mode::AutoRtl,
                SUB_AUTO_LAND => Px4Mode::AutoLand,
                _ => return None,
            },
            _ => return None,
        })
    }

    /// From SET_MODE's / HEARTBEAT's custom_mode.
    pub fn from_custom_mode(custom_mode: u32) -> Option<Self> {
        Self::from_main_sub((custom_mode >> 16) & 0xff, (custom_mode >> 24) & 0xff)
    }

    pub fn name(self) -> &'static str {
        match self {
            Px4Mode::Manual => "MANUAL",
            Px4Mode::Stabilized => "STABILIZED",
            Px4Mode::Altctl => "ALTCTL",
            Px4Mode::Posctl => "POSCTL",
            Px4Mode::Offboard => "OFFBOARD",
            Px4Mode::AutoTakeoff => "AUTO_TAKEOFF",
            Px4Mode::AutoLoiter => "AUTO_LOITER",
            Px4Mode::AutoRtl => "AUTO_RTL",
            Px4Mode::AutoLand => "AUTO_LAND",
        }
    }

    /// The flight behaviour the mode flies (with no RC transmitter the manual modes hold
    /// position, like the ArduPilot personality's STABILIZE/ALT_HOLD).
    pub fn behaviour(self) -> CopterMode {
        match self {
            Px4Mode::Manual | Px4Mode::Stabilized => CopterMode::Stabilize,
            Px4Mode::Altctl => CopterMode::AltHold,
            Px4Mode::Posctl | Px4Mode::AutoLoiter => CopterMode::Loiter,
            // AUTO_TAKEOFF climbs with the guided takeoff behaviour, then switches to Hold.
            Px4Mode::Offboard | Px4Mode::AutoTakeoff => CopterMode::Guided,
            Px4Mode::AutoRtl => CopterMode::Rtl,
            Px4Mode::AutoLand => CopterMode::Land,
        }
    }

    /// The PX4 mode an internal switch to a behaviour means (failsafes switch behaviours).
    pub fn of_behaviour(b: CopterMode) -> Self {
        match b {
            CopterMode::Stabilize => Px4Mode::Stabilized,
            CopterMode::AltHold => Px4Mode::Altctl,
            CopterMode::Guided => Px4Mode::Offboard,
            CopterMode::Loiter | CopterMode::Brake => Px4Mode::AutoLoiter,
            CopterMode::Rtl => Px4Mode::AutoRtl,
            CopterMode::Land => Px4Mode::AutoLand,
        }
    }

    /// PX4 refuses to arm in these (and in OFFBOARD without the signal).
    pub fn armable(self) -> bool {
        !matches!(self, Px4Mode::AutoRtl | Px4Mode::AutoLand | Px4Mode::AutoTakeoff)
    }

    pub fn needs_position(self) -> bool {
        matches!(
            self,
            Px4Mode::Posctl | Px4Mode::Offboard | Px4Mode::AutoTakeoff | Px4Mode::AutoLoiter | Px4Mode::AutoRtl
        )
    }
}

/// The offboard control signal: the setpoint stream as PX4's commander judges it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OffboardSignal {
    /// Start of the current unbroken stream (no gap over [`OFFBOARD_MAX_GAP_S`]).
    run_start_s: Option<f64>,
    last_s: Option<f64>,
}

impl OffboardSignal {
    /// A setpoint arrived at `now_s` (in any mode).
    pub fn record(&mut self, now_s: f64) {
        let broken = self.last_s.is_none_or(|t| now_s - t > OFFBOARD_MAX_GAP_S);
        if broken {
            self.run_start_s = Some(now_s);
        }
        self.last_s = Some(now_s);
    }

    /// Whether OFFBOARD may be entered now: the stream is alive (last setpoint within the gap)
    /// and has been for at least [`OFFBOARD_PRESTREAM_S`].
    pub fn ready(&self, now_s: f64) -> bool {
        match (self.run_start_s, self.last_s) {
            (Some(start), Some(last)) => now_s - last <= OFFBOARD_MAX_GAP_S && last - start >= OFFBOARD_PRESTREAM_S,
            _ => false,
        }
    }

    /// Whether an active OFFBOARD has lost its signal.
    pub fn lost(&self, now_s: f64) -> bool {
        self.last_s.is_none_or(|t| now_s - t > OFFBOARD_LOSS_S)
    }
}

/// The PX4-specific state of an autopilot with the PX4 personality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Px4State {
    pub mode: Px4Mode,
    pub offboard: OffboardSignal,
}

impl Default for Px4State {
    fn default() -> Self {
        // PX4 boots in Hold... on the ground it reports AUTO_LOITER once it has a position;
        // before that, MANUAL. We start in MANUAL like a fresh boot without RC.
        Px4State {
            mode: Px4Mode::Manual,
            offboard: OffboardSignal::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_mode_encoding_is_px4s() {
        // Values as PX4 reports them (px4_custom_mode.h): OFFBOARD = 6 << 16, AUTO_LOITER =
        // 4 << 16 | 3 << 24, AUTO_LAND = 4 << 16 | 6 << 24.
        assert_eq!(Px4Mode::Offboard.custom_mode(), 393_216);
        assert_eq!(Px4Mode::AutoLoiter.custom_mode(), 50_593_792);
        assert_eq!(Px4Mode::AutoLand.custom_mode(), 100_925_440);
        assert_eq!(Px4Mode::AutoRtl.custom_mode(), 84_148_224);
        assert_eq!(Px4Mode::AutoTakeoff.custom_mode(), 33_816_576);
        assert_eq!(Px4Mode::Posctl.custom_mode(), 196_608);
        for m in Px4Mode::ALL {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), Some(m));
            let (main, sub) = m.main_sub();
            assert_eq!(Px4Mode::from_main_sub(main, sub), Some(m));
        }
        // AUTO_MISSION (4/4) is not simulated; main mode 0 does not exist.
        assert_eq!(Px4Mode::from_main_sub(MAIN_AUTO, 4), None);
        assert_eq!(Px4Mode::from_main_sub(0, 0), None);
        // Non-AUTO modes ignore the sub mode.
        assert_eq!(Px4Mode::from_main_sub(MAIN_OFFBOARD, 7), Some(Px4Mode::Offboard));
    }

    #[test]
    fn offboard_signal_needs_one_second_at_two_hertz() {
        let mut s = OffboardSignal::default();
        assert!(!s.ready(0.0));
        // 10 Hz for 0.9 s: not yet.
        for k in 0..10 {
            s.record(k as f64 * 0.1);
        }
        assert!(!s.ready(0.9));
        s.record(1.0);
        assert!(s.ready(1.0));
        // The stream stops: ready only while the last setpoint is within the 0.5 s gap.
        assert!(s.ready(1.5));
        assert!(!s.ready(1.51));
        // 1 Hz is too slow: each gap restarts the run.
        let mut slow = OffboardSignal::default();
        for k in 0..5 {
            slow.record(k as f64);
        }
        assert!(!slow.ready(4.0));
        // Exactly 2 Hz counts.
        let mut two = OffboardSignal::default();
        for k in 0..3 {
            two.record(k as f64 * 0.5);
        }
        assert!(two.ready(1.0));
        // Loss after COM_OF_LOSS_T.
        assert!(!two.lost(2.0));
        assert!(two.lost(2.01));
        assert!(OffboardSignal::default().lost(0.0));
    }
}
