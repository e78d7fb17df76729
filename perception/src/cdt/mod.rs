//! Cooperative detection and tracking (CDT): the per-MAV Kalman filter over the person's
//! position and velocity and this MAV's self-localisation offset. Pure: no I/O, no clock.
//!
//! Wiring: feed own detections (projected with [`crate::projection`]) to
//! [`CdtFilter::add_own`], teammates' to [`CdtFilter::add_teammate`], call
//! [`CdtFilter::predict_to`] at every self-pose message and publish [`CdtFilter::estimate`].

pub mod filter;
pub mod kalman;
pub mod params;

pub use filter::{CdtCounters, CdtFilter, MeasurementOutcome};
pub use kalman::{KfState, Observer, PersonMeasurement};
pub use params::{CdtParams, InvalidCdtParams};
