//! Zenoh detection-hop latency with and without mutual TLS (+ ACL), loopback, one process:
//! a hub router and two client sessions (a MAV publishing `PersonDetections`, a teammate
//! subscribing), the hop measured from `put` to the subscriber's callback.
//!
//! `cargo run -p aircap-transport --example tls_latency [-- N]` (N messages per variant,
//! default 2000, 200 Hz). Numbers in docs/security.md.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aircap_protocol::frames::{Quat, WirePose};
use aircap_protocol::keys::{FleetKeys, Topic};
use aircap_protocol::{BoxDetection, MavId, PersonDetections, PixelRect, Timestamp, encode};
use aircap_transport::certs::{Member, create_fleet_ca, create_member_certificate, member_files};
use aircap_transport::{AccessControl, SessionMode, TlsFiles, ZenohEndpoints, free_loopback_port, open_session};

fn detections(seq: u64) -> PersonDetections {
    let b = BoxDetection {
        rect: PixelRect {
            x_min_px: 100.0,
            y_min_px: 120.0,
            x_max_px: 180.0,
            y_max_px: 320.0,
        },
        score: 0.9,
        corner_var_px2: [4.0; 4],
    };
    PersonDetections {
        mav: MavId(2),
        image_stamp: Timestamp::from_secs_f64(seq as f64 * 0.033),
        image_seq: seq,
        image_width_px: 1920,
        image_height_px: 1080,
        roi: b.rect,
        detections: vec![b; 2],
        camera_pose: WirePose {
            position_enu_m: [1.0, 2.0, 8.0],
            orientation: Quat::IDENTITY,
        },
        detector: "ssd-mobilenet-v2".into(),
    }
}

fn tls(dir: &std::path::Path, m: Member) -> TlsFiles {
    let f = member_files(dir, m);
    TlsFiles {
        ca_certificate: f.ca_certificate,
        certificate: f.certificate,
        private_key: f.private_key,
        verify_name_on_connect: false,
    }
}

async fn run(label: &str, secure: Option<&std::path::Path>, n: usize) {
    let keys = FleetKeys::new("bench").unwrap();
    let port = free_loopback_port();
    let (hub, a, b) = match secure {
        None => (
            ZenohEndpoints::loopback(port, &[]),
            ZenohEndpoints {
                mode: SessionMode::Client,
                ..ZenohEndpoints::loopback(0, &[port])
            },
            ZenohEndpoints {
                mode: SessionMode::Client,
                ..ZenohEndpoints::loopback(0, &[port])
            },
        ),
        Some(d) => (
            ZenohEndpoints::loopback_tls(
                port,
                &[],
                tls(d, Member::Router),
                Some(AccessControl {
                    fleet: "bench".into(),
                    mav_ids: vec![1, 2],
                    generations: Default::default(),
                }),
            ),
            ZenohEndpoints {
                mode: SessionMode::Client,
                ..ZenohEndpoints::loopback_tls(0, &[port], tls(d, Member::Mav(MavId(2))), None)
            },
            ZenohEndpoints {
                mode: SessionMode::Client,
                ..ZenohEndpoints::loopback_tls(0, &[port], tls(d, Member::Mav(MavId(1))), None)
            },
        ),
    };
    let hub = open_session(&hub).await.unwrap();
    let publisher_session = open_session(&a).await.unwrap();
    let subscriber_session = open_session(&b).await.unwrap();
    let key = keys.mav(MavId(2), Topic::Detections);
    let sent: Arc<Mutex<Vec<Option<Instant>>>> = Arc::new(Mutex::new(vec![None; n + 1000]));
    let hops: Arc<Mutex<Vec<f64>>> = Arc::default();
    let (s2, h2) = (sent.clone(), hops.clone());
    let _sub = subscriber_session
        .declare_subscriber(key.clone())
        .callback(move |s: zenoh::sample::Sample| {
            let now = Instant::now();
            let bytes = s.payload().to_bytes();
            if let Ok(d) = aircap_protocol::decode::<PersonDetections>(&bytes)
                && let Some(Some(t)) = s2.lock().unwrap().get(d.image_seq as usize)
            {
                h2.lock().unwrap().push(now.duration_since(*t).as_secs_f64() * 1e6);
            }
        })
        .await
        .unwrap();
    let publisher = publisher_session.declare_publisher(key).await.unwrap();
    // Warm up until the route exists.
    let mut seq = 0u64;
    while hops.lock().unwrap().is_empty() {
        sent.lock().unwrap()[seq as usize] = Some(Instant::now());
        publisher.put(encode(&detections(seq)).unwrap()).await.unwrap();
        seq += 1;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    hops.lock().unwrap().clear();
    let bytes_len = encode(&detections(0)).unwrap().len();
    let mut tick = tokio::time::interval(Duration::from_millis(5));
    for _ in 0..n {
        tick.tick().await;
        let payload = encode(&detections(seq)).unwrap();
        sent.lock().unwrap()[seq as usize] = Some(Instant::now());
        publisher.put(payload).await.unwrap();
        seq += 1;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut h = hops.lock().unwrap().clone();
    h.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| h[((h.len() - 1) as f64 * p).round() as usize];
    println!(
        "{label:<22} {} msgs of {bytes_len} B: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        h.len(),
        q(0.5),
        q(0.99),
        h[h.len() - 1]
    );
    for s in [subscriber_session, publisher_session, hub] {
        s.close().await.unwrap();
    }
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(2000);
    let dir = std::env::temp_dir().join(format!("aircap-tls-bench-{}", std::process::id()));
    create_fleet_ca(&dir, "bench").unwrap();
    for m in [Member::Router, Member::Mav(MavId(1)), Member::Mav(MavId(2))] {
        create_member_certificate(&dir, m, &["127.0.0.1".into()]).unwrap();
    }
    for round in 0..2 {
        run(&format!("tcp (round {round})"), None, n).await;
        run(&format!("mTLS+ACL (round {round})"), Some(&dir), n).await;
    }
    let _ = std::fs::remove_dir_all(&dir);
}
