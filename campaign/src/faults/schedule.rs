//! Fault kinds and the seeded draw: seed `s` gets kind `ALL[s % n]` (so any 100 consecutive
//! seeds cover every kind about equally) and its MAV, start, duration and size from a ChaCha
//! stream of `s` (the same seed, the same run, on any machine).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FaultKind {
    /// No fault: the baseline every other row compares with.
    None,
    /// GPS position jump of a few metres on one MAV (hil `GpsGlitch`).
    GpsGlitch,
    /// Slow GPS drift: the error grows in 0.5 s steps to its size (hil glitches summed).
    GpsDrift,
    /// No GPS on one MAV (hil `GpsLoss`).
    GpsLoss,
    /// 30 % of the team's Zenoh messages (states, detections) lost for a while.
    PacketLoss,
    /// One MAV drops out of the team network (nothing sent or received, ground station
    /// included) and rejoins; its companion keeps flying.
    MavDropout,
    /// One MAV's autopilot link carries nothing (hil `LinkDrop`).
    LinkLoss,
    /// The person hidden from every camera for 5 s.
    Occlusion,
    /// A wind gust on everyone (hil `WindGust`).
    WindGust,
    /// One MAV's battery reads below the landing threshold from the fault's start.
    LowBattery,
    /// One MAV's recording disk fills: its recorder fails; the MAV flies on.
    DiskFull,
}

impl FaultKind {
    pub const ALL: [FaultKind; 11] = [
        FaultKind::None,
        FaultKind::GpsGlitch,
        FaultKind::GpsDrift,
        FaultKind::GpsLoss,
        FaultKind::PacketLoss,
        FaultKind::MavDropout,
        FaultKind::LinkLoss,
        FaultKind::Occlusion,
        FaultKind::WindGust,
        FaultKind::LowBattery,
        FaultKind::DiskFull,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FaultKind::None => "none",
            FaultKind::GpsGlitch => "gps_glitch",
            FaultKind::GpsDrift => "gps_drift",
            FaultKind::GpsLoss => "gps_loss",
            FaultKind::PacketLoss => "packet_loss",
            FaultKind::MavDropout => "mav_dropout",
            FaultKind::LinkLoss => "link_loss",
            FaultKind::Occlusion => "occlusion",
            FaultKind::WindGust => "wind_gust",
            FaultKind::LowBattery => "low_battery",
            FaultKind::DiskFull => "disk_full",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// One drawn fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    pub kind: FaultKind,
    /// Index of the affected MAV (0-based; ignored by occlusion and gusts).
    pub mav_index: usize,
    pub start_s: f64,
    pub duration_s: f64,
    /// Metres (GPS), m/s (gust), probability (packet loss); unused otherwise.
    pub size: f64,
    /// Horizontal direction of a GPS error or a gust, radians from east.
    pub direction_rad: f64,
}

/// Faults start once the fleet is following (takeoff at 2 s, follow at 14 s).
pub const FAULT_WINDOW_S: (f64, f64) = (22.0, 34.0);

pub fn draw(seed: u64) -> Fault {
    let kind = FaultKind::ALL[(seed % FaultKind::ALL.len() as u64) as usize];
    draw_kind(seed, kind)
}

pub fn draw_kind(seed: u64, kind: FaultKind) -> Fault {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1616_1616);
    let mav_index = rng.random_range(0..3);
    let start_s = rng.random_range(FAULT_WINDOW_S.0..FAULT_WINDOW_S.1);
    let direction_rad = rng.random_range(0.0..std::f64::consts::TAU);
    let (duration_s, size) = match kind {
        FaultKind::None => (0.0, 0.0),
        FaultKind::GpsGlitch => (rng.random_range(2.0..8.0), rng.random_range(2.0..5.0)),
        FaultKind::GpsDrift => (rng.random_range(8.0..15.0), rng.random_range(2.0..5.0)),
        FaultKind::GpsLoss => (rng.random_range(3.0..10.0), 0.0),
        FaultKind::PacketLoss => (rng.random_range(5.0..15.0), 0.3),
        FaultKind::MavDropout => (rng.random_range(2.0..8.0), 0.0),
        FaultKind::LinkLoss => (rng.random_range(4.0..10.0), 0.0),
        FaultKind::Occlusion => (5.0, 0.0),
        FaultKind::WindGust => (rng.random_range(2.0..6.0), rng.random_range(3.0..7.0)),
        FaultKind::LowBattery => (f64::INFINITY, 0.15),
        // An instant: the disk is full from its start; recovery is judged from there.
        FaultKind::DiskFull => (0.0, 0.0),
    };
    Fault {
        kind,
        mav_index,
        start_s,
        duration_s,
        size,
        direction_rad,
    }
}

impl Fault {
    pub fn active(&self, t_s: f64) -> bool {
        self.kind != FaultKind::None && t_s >= self.start_s && t_s < self.start_s + self.duration_s
    }

    pub fn end_s(&self) -> f64 {
        self.start_s + self.duration_s
    }

    /// The hil's own fault configs for this fault (GPS, link, gust); the rest the shell injects.
    pub fn hil_faults(&self) -> Vec<aircap_hil::scenario::FaultConfig> {
        use aircap_hil::scenario::{FaultConfig, FaultKind as H};
        let mav = Some(self.mav_index as u16 + 1);
        let dir = [self.direction_rad.cos(), self.direction_rad.sin(), 0.0];
        let f = |kind, start_s, duration_s, scale: f64| FaultConfig {
            kind,
            mav,
            start_s,
            duration_s,
            vector: dir.map(|d| d * scale),
            probability: 0.0,
        };
        match self.kind {
            FaultKind::GpsGlitch => vec![f(H::GpsGlitch, self.start_s, self.duration_s, self.size)],
            // Steps of size/n every 0.5 s, all ending together: a staircase ramp then a drop.
            FaultKind::GpsDrift => {
                let steps = (self.duration_s / 0.5).floor().max(1.0) as usize;
                (0..steps)
                    .map(|k| {
                        let start = self.start_s + k as f64 * 0.5;
                        f(H::GpsGlitch, start, self.end_s() - start, self.size / steps as f64)
                    })
                    .collect()
            }
            FaultKind::GpsLoss => vec![f(H::GpsLoss, self.start_s, self.duration_s, 0.0)],
            FaultKind::LinkLoss => vec![f(H::LinkDrop, self.start_s, self.duration_s, 0.0)],
            FaultKind::WindGust => vec![f(H::WindGust, self.start_s, self.duration_s, self.size)],
            _ => Vec::new(),
        }
    }
}
