//! The GUI's model: plain data built from protocol messages, no egui, no I/O, no clock.
//!
//! Time comes in as an argument (`now`, the ground station's wall clock when a message
//! arrived or a frame is drawn), so staleness, rates, alerts and ack timeouts are
//! deterministic and unit-tested without a window.

pub mod alerts;
pub mod commands;
pub mod fit_progress;
pub mod fit_result;
pub mod fleet;
pub mod geometry;
pub mod orbit;
pub mod plot_axes;
pub mod rates;
pub mod staleness;

pub use alerts::{AlertLog, LoggedAlert};
pub use commands::{AckView, CommandTracker, TrackedCommand};
pub use fleet::{FleetModel, Geofence, MavTrack, Stamped};
pub use staleness::{Freshness, StaleLimits};

use aircap_protocol::{
    CameraCalibration, CommandAck, Heartbeat, PersonDetections, PersonEstimate, PlannedTrajectory, Thumbnail,
    VehicleState,
};

/// Everything the GUI hears from the fleet (the link shell turns Zenoh samples into these).
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming {
    State(VehicleState),
    Heartbeat(Heartbeat),
    Estimate(PersonEstimate),
    Plan(PlannedTrajectory),
    Detections(PersonDetections),
    Ack(CommandAck),
    Calibration(CameraCalibration),
    Thumbnail(Thumbnail),
}
