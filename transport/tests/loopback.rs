//! Real Zenoh sessions on loopback: typed messages cross, garbage is counted, never fatal.

use std::time::Duration;

use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::*;
use aircap_transport::*;

fn estimate(stamp_ns: i64) -> PersonEstimate {
    PersonEstimate {
        producer: MavId(2),
        stamp: Timestamp(stamp_ns),
        status: TrackStatus::Tracking,
        position_enu_m: [1.0, 2.0, 0.0],
        velocity_enu_mps: [0.5, 0.0, 0.0],
        covariance: [[0.0; 6]; 6],
        self_offset_enu_m: [0.0; 3],
        last_update: Timestamp(stamp_ns),
    }
}

async fn wait_for<M: WireMessage + Send + 'static>(sub: &mut TypedSubscriber<M>) -> Option<Received<M>> {
    tokio::time::timeout(Duration::from_secs(10), sub.recv())
        .await
        .ok()
        .flatten()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn typed_messages_cross_between_two_peers_and_garbage_is_counted() {
    let port = free_loopback_port();
    let a = open_session(&ZenohEndpoints::loopback(port, &[])).await.unwrap();
    let b = open_session(&ZenohEndpoints::loopback(0, &[port])).await.unwrap();
    let keys = FleetKeys::new("test").unwrap();

    let mut sub = TypedSubscriber::<PersonEstimate>::new(&b, keys.every_node(Topic::Estimate))
        .await
        .unwrap();
    let publisher = TypedPublisher::<PersonEstimate>::new(&a, keys.mav(MavId(2), Topic::Estimate))
        .await
        .unwrap();
    let raw = a.declare_publisher(keys.mav(MavId(3), Topic::Estimate)).await.unwrap();

    // Peers need a moment to connect and propagate the subscription; resend until it arrives.
    let mut got = None;
    for i in 0..50 {
        publisher.put(&estimate(i)).await.unwrap();
        if let Ok(Some(r)) = tokio::time::timeout(Duration::from_millis(200), sub.recv()).await {
            got = Some(r);
            break;
        }
    }
    let got = got.expect("a message crossed within 10 s");
    assert_eq!(got.key, "aircap/test/mav2/estimate");
    assert_eq!(keys.parse(&got.key), Some((Node::Mav(MavId(2)), Topic::Estimate)));
    assert_eq!(got.msg.producer, MavId(2));

    // Garbage, a foreign message kind and a truncated message: counted, not delivered.
    raw.put(b"not an aircap message".to_vec()).await.unwrap();
    raw.put(
        encode(&VehicleTruth {
            mav: MavId(3),
            stamp: Timestamp(0),
            position_enu_m: [0.0; 3],
            velocity_enu_mps: [0.0; 3],
            attitude: frames::Quat::IDENTITY,
        })
        .unwrap(),
    )
    .await
    .unwrap();
    let good = encode(&estimate(99)).unwrap();
    raw.put(good[..good.len() - 2].to_vec()).await.unwrap();
    // And a valid one after them still arrives.
    publisher.put(&estimate(1000)).await.unwrap();
    loop {
        let r = wait_for(&mut sub)
            .await
            .expect("the valid message after the garbage arrives");
        if r.msg.stamp == Timestamp(1000) {
            break;
        }
    }
    assert_eq!(sub.decode_errors(), 3);
    let last = sub.stats().last_error.lock().unwrap().clone().unwrap();
    assert!(last.contains("mav3/estimate"), "{last}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_peer_that_starts_late_is_reached() {
    let port = free_loopback_port();
    // The connecting side starts first: the session must open and retry in the background.
    let b = open_session(&ZenohEndpoints::loopback(0, &[port])).await.unwrap();
    let keys = FleetKeys::new("late").unwrap();
    let mut sub = TypedSubscriber::<PersonEstimate>::new(&b, keys.every_node(Topic::Estimate))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let a = open_session(&ZenohEndpoints::loopback(port, &[])).await.unwrap();
    let publisher = TypedPublisher::<PersonEstimate>::new(&a, keys.mav(MavId(2), Topic::Estimate))
        .await
        .unwrap();
    let mut ok = false;
    for i in 0..100 {
        publisher.put(&estimate(i)).await.unwrap();
        if let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(200), sub.recv()).await {
            ok = true;
            break;
        }
    }
    assert!(ok, "the late listener was reached within 20 s");
}

async fn relay_through_hub(hub_mode: SessionMode, spoke_mode: SessionMode) -> bool {
    let hub_port = free_loopback_port();
    let hub_endpoints = ZenohEndpoints {
        mode: hub_mode,
        ..ZenohEndpoints::loopback(hub_port, &[])
    };
    let _hub = open_session(&hub_endpoints).await.unwrap();
    let spoke = || ZenohEndpoints {
        mode: spoke_mode,
        ..ZenohEndpoints::loopback(0, &[hub_port])
    };
    let a = open_session(&spoke()).await.unwrap();
    let b = open_session(&spoke()).await.unwrap();
    let keys = FleetKeys::new("star").unwrap();
    let mut sub = TypedSubscriber::<PersonEstimate>::new(&b, keys.every_node(Topic::Estimate))
        .await
        .unwrap();
    let publisher = TypedPublisher::<PersonEstimate>::new(&a, keys.mav(MavId(2), Topic::Estimate))
        .await
        .unwrap();
    for i in 0..25 {
        publisher.put(&estimate(i)).await.unwrap();
        if let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(200), sub.recv()).await {
            return true;
        }
    }
    false
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nodes_that_only_share_a_hub_reach_each_other() {
    // The hil and field set-ups connect nodes through a neighbour rather than a full mesh.
    // Zenoh peers do not forward for each other (peer-to-peer routing assumes a full mesh),
    // which is why every AirCap node is a router by default: routers relay for routers and
    // clients, over any connected graph.
    assert_eq!(SessionMode::default(), SessionMode::Router);
    assert!(
        relay_through_hub(SessionMode::Router, SessionMode::Router).await,
        "router → router → router"
    );
    assert!(
        relay_through_hub(SessionMode::Router, SessionMode::Client).await,
        "client → router → client"
    );
}
