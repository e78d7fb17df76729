//! Zenoh loopback latency of a PersonDetections message between two peer sessions (scouting
//! off, tcp/127.0.0.1): `cargo bench -p aircap-companion --bench sharing_latency`.

use std::time::{Duration, Instant};

use aircap_companion::sharing::{TeamLink, TeamMessage, TeamUpdate};
use aircap_protocol::frames::CameraPose;
use aircap_protocol::keys::FleetKeys;
use aircap_protocol::{BoxDetection, MavId, PersonDetections, PixelRect, Timestamp};
use aircap_transport::{ZenohEndpoints, free_loopback_port, open_session};

fn detections(seq: u64) -> PersonDetections {
    let pose = CameraPose {
        position_enu_m: nalgebra::Vector3::new(0.0, -8.0, 8.0),
        enu_from_optical: aircap_protocol::frames::Rot::identity(),
    };
    PersonDetections {
        mav: MavId(1),
        image_stamp: Timestamp::from_millis(seq as i64),
        image_seq: seq,
        image_width_px: 1280,
        image_height_px: 720,
        roi: PixelRect {
            x_min_px: -0.5,
            y_min_px: -0.5,
            x_max_px: 1279.5,
            y_max_px: 719.5,
        },
        detections: vec![BoxDetection {
            rect: PixelRect {
                x_min_px: 600.0,
                y_min_px: 200.0,
                x_max_px: 650.0,
                y_max_px: 330.0,
            },
            score: 0.9,
            corner_var_px2: [25.0; 4],
        }],
        camera_pose: pose.to_wire(),
        detector: "ssd_mobilenetv2_oidv4".into(),
    }
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let keys = FleetKeys::new("bench").expect("fleet");
    let (pa, pb) = (free_loopback_port(), free_loopback_port());
    let a = open_session(&ZenohEndpoints::loopback(pa, &[]))
        .await
        .expect("session a");
    let b = open_session(&ZenohEndpoints::loopback(pb, &[pa]))
        .await
        .expect("session b");
    let mut rx = TeamLink::open(&a, keys.clone(), MavId(0), 10.0).await.expect("link a");
    let tx = TeamLink::open(&b, keys, MavId(1), 10.0).await.expect("link b");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let bytes = aircap_protocol::encode(&detections(0)).expect("encode").len();
    let mut us = Vec::new();
    for seq in 0..1200u64 {
        let msg = detections(seq);
        let t = Instant::now();
        tx.publish_detections(&msg).await.expect("publish");
        loop {
            match tokio::time::timeout(Duration::from_secs(5), rx.recv()).await {
                Ok(Some(TeamUpdate::Message {
                    msg: TeamMessage::Detections(d),
                    ..
                })) if d.image_seq == seq => break,
                Ok(Some(_)) => continue,
                _ => panic!("lost message {seq}"),
            }
        }
        if seq >= 200 {
            us.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    us.sort_by(|x, y| x.total_cmp(y));
    let p = |q: f64| us[((us.len() - 1) as f64 * q).round() as usize];
    println!(
        "PersonDetections ({bytes} bytes) loopback publish → TeamLink::recv: median {:.0} µs, p99 {:.0} µs, max {:.0} µs ({} samples)",
        p(0.5),
        p(0.99),
        us[us.len() - 1],
        us.len()
    );
}
