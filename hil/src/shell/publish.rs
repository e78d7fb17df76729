//! Zenoh output of the simulator: camera frames (RGB8 + truth) per MAV, camera calibration,
//! vehicle truth per MAV and person truth, all through aircap-transport's typed publishers.

use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::messages::{CameraCalibration, CameraFrame, PersonTruth, VehicleTruth};
use aircap_transport::TypedPublisher;
use anyhow::Context;
use tokio::sync::mpsc;

/// Everything the loop hands to the publisher task.
pub enum Outgoing {
    Frame(usize, Box<CameraFrame>),
    Vehicle(usize, VehicleTruth),
    Calibration(usize, CameraCalibration),
    Person(PersonTruth),
}

pub struct Publishers {
    frames: Vec<TypedPublisher<CameraFrame>>,
    vehicles: Vec<TypedPublisher<VehicleTruth>>,
    calibrations: Vec<TypedPublisher<CameraCalibration>>,
    person: TypedPublisher<PersonTruth>,
}

impl Publishers {
    pub async fn declare(
        session: &zenoh::Session,
        keys: &FleetKeys,
        mavs: &[aircap_protocol::messages::MavId],
        lockstep: bool,
    ) -> anyhow::Result<Self> {
        let mut p = Publishers {
            frames: vec![],
            vehicles: vec![],
            calibrations: vec![],
            person: TypedPublisher::new(session, keys.key(Node::Simulator, Topic::PersonTruth))
                .await
                .context("person truth publisher")?,
        };
        for m in mavs {
            // Lockstep: a frame is never dropped on the way either; a slow subscriber holds the
            // publisher, then the render workers, then the world.
            let key = keys.mav(*m, Topic::Camera);
            let frames = if lockstep {
                TypedPublisher::new_blocking(session, key).await
            } else {
                TypedPublisher::new(session, key).await
            };
            p.frames.push(frames.context("camera publisher")?);
            p.vehicles.push(
                TypedPublisher::new(session, keys.mav(*m, Topic::VehicleTruth))
                    .await
                    .context("truth publisher")?,
            );
            p.calibrations.push(
                TypedPublisher::new(session, keys.mav(*m, Topic::Calibration))
                    .await
                    .context("calibration publisher")?,
            );
        }
        Ok(p)
    }

    /// Publishes until the channel closes; errors are logged, never fatal.
    pub async fn run(self, mut rx: mpsc::Receiver<Outgoing>) {
        while let Some(o) = rx.recv().await {
            let r = match &o {
                Outgoing::Frame(i, f) => self.frames[*i].put(f).await,
                Outgoing::Vehicle(i, v) => self.vehicles[*i].put(v).await,
                Outgoing::Calibration(i, c) => self.calibrations[*i].put(c).await,
                Outgoing::Person(p) => self.person.put(p).await,
            };
            if let Err(e) = r {
                tracing::warn!("zenoh publish failed: {e}");
            }
        }
    }
}
