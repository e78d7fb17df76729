//! Frames from `aircap-hil`: protocol `CameraFrame`s on `FleetKeys::mav(id, Topic::Camera)`.

use std::sync::Arc;
use std::sync::atomic::AtomicU64;

use aircap_protocol::keys::{FleetKeys, Topic};
use aircap_protocol::{CameraFrame, MavId};
use aircap_transport::TypedSubscriber;

use super::{CameraError, CameraSource, CameraTask, CapturedFrame, offer};

pub struct HilCamera {
    pub session: zenoh::Session,
    pub keys: FleetKeys,
    pub mav: MavId,
}

impl CameraSource for HilCamera {
    fn name(&self) -> String {
        format!("hil:{}", self.keys.mav(self.mav, Topic::Camera))
    }

    fn run(self: Box<Self>, tx: tokio::sync::mpsc::Sender<CapturedFrame>, dropped: Arc<AtomicU64>) -> CameraTask {
        Box::pin(async move {
            let key = self.keys.mav(self.mav, Topic::Camera);
            let mut sub = TypedSubscriber::<CameraFrame>::new(&self.session, key.clone())
                .await
                .map_err(|e| CameraError::Source {
                    source_name: key.clone(),
                    reason: e.to_string(),
                })?;
            while let Some(r) = sub.recv().await {
                let f = r.msg;
                if f.mav != self.mav {
                    continue;
                }
                tracing::trace!(
                    seq = f.seq,
                    age_s = crate::autopilot::link::wall_now().seconds_since(f.stamp),
                    "hil frame"
                );
                let frame = CapturedFrame {
                    stamp: f.stamp,
                    seq: f.seq,
                    width_px: f.width_px,
                    height_px: f.height_px,
                    encoding: f.encoding,
                    data: f.data,
                    truth: f.truth,
                };
                if !offer(&tx, frame, &dropped) {
                    break;
                }
            }
            Ok(())
        })
    }
}
