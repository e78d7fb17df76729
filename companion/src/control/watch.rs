//! Who was heard when (pure; times come in, on the daemon's monotonic receipt clock). The ground station's silence drives the
//! network failsafe; teammates' traffic is tracked apart and never hides a lost ground
//! station.

use aircap_protocol::Timestamp;

#[derive(Debug, Clone, Copy, Default)]
pub struct LinkWatch {
    ground: Option<Timestamp>,
    teammates: Option<Timestamp>,
}

impl LinkWatch {
    pub fn new() -> Self {
        Self::default()
    }

    /// A heartbeat or a command from the ground station.
    pub fn on_ground(&mut self, at: Timestamp) {
        self.ground = Some(self.ground.map_or(at, |g| g.max(at)));
    }

    /// A heartbeat or state from another MAV.
    pub fn on_teammate(&mut self, at: Timestamp) {
        self.teammates = Some(self.teammates.map_or(at, |g| g.max(at)));
    }

    pub fn ground_silence_s(&self, now: Timestamp) -> Option<f64> {
        self.ground.map(|t| now.seconds_since(t).max(0.0))
    }

    pub fn teammates_silence_s(&self, now: Timestamp) -> Option<f64> {
        self.teammates.map(|t| now.seconds_since(t).max(0.0))
    }
}
