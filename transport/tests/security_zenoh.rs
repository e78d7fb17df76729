//! Zenoh mutual TLS and the fleet ACL with real sessions on loopback: a hub router enforcing
//! the policy, fleet members with their certificates, and strangers.
//!
//! "Not received" is decided by order, not by a timeout alone: each publisher sends its
//! forbidden messages first and an allowed marker last on the same link; once the marker has
//! arrived, anything sent before it would have arrived too.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use aircap_protocol::MavId;
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_transport::certs::{
    Member, create_fleet_ca, create_member_certificate, member_files, read_generations, reissue_member_certificate,
};
use aircap_transport::{AccessControl, SessionMode, TlsFiles, ZenohEndpoints, free_loopback_port, open_session};

fn tls_of(dir: &Path, m: Member) -> TlsFiles {
    let f = member_files(dir, m);
    TlsFiles {
        ca_certificate: f.ca_certificate,
        certificate: f.certificate,
        private_key: f.private_key,
        verify_name_on_connect: true,
    }
}

fn fleet_dir(root: &Path, name: &str, fleet: &str, members: &[Member]) -> std::path::PathBuf {
    let dir = root.join(name);
    create_fleet_ca(&dir, fleet).unwrap();
    for m in members {
        create_member_certificate(&dir, *m, &["127.0.0.1".into()]).unwrap();
    }
    dir
}

fn client(port: u16, tls: TlsFiles) -> ZenohEndpoints {
    ZenohEndpoints {
        mode: SessionMode::Client,
        ..ZenohEndpoints::loopback_tls(0, &[port], tls, None)
    }
}

type Seen = Arc<Mutex<BTreeSet<(String, String)>>>;

async fn listen_all(session: &zenoh::Session, keys: &FleetKeys) -> (zenoh::pubsub::Subscriber<()>, Seen) {
    let seen: Seen = Arc::default();
    let s2 = seen.clone();
    let sub = session
        .declare_subscriber(keys.everything())
        .callback(move |s: zenoh::sample::Sample| {
            let body = String::from_utf8_lossy(&s.payload().to_bytes()).into_owned();
            s2.lock().unwrap().insert((s.key_expr().as_str().to_string(), body));
        })
        .await
        .unwrap();
    (sub, seen)
}

async fn wait_for(seen: &Seen, key: &str, body: &str, what: &str) {
    let want = (key.to_string(), body.to_string());
    for _ in 0..200 {
        if seen.lock().unwrap().contains(&want) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("{what}: {key} {body:?} never arrived; seen {:?}", seen.lock().unwrap());
}

/// Publish `puts` then keep publishing the marker until it arrives (routes settle).
async fn put_then_marker(s: &zenoh::Session, seen: &Seen, puts: &[(String, &str)], marker: (String, &str), what: &str) {
    for round in 0..40 {
        for (k, v) in puts {
            s.put(k.as_str(), *v).await.unwrap();
        }
        s.put(marker.0.as_str(), marker.1).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
        if seen.lock().unwrap().contains(&(marker.0.clone(), marker.1.to_string())) {
            tokio::time::sleep(Duration::from_millis(200)).await;
            return;
        }
        let _ = round;
    }
    panic!("{what}: marker {marker:?} never arrived");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_certified_members_join_and_each_publishes_only_its_own_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let keys = FleetKeys::new("f").unwrap();
    let (m1, m2) = (Member::Mav(MavId(1)), Member::Mav(MavId(2)));
    let ours = fleet_dir(
        tmp.path(),
        "ours",
        "f",
        &[Member::Router, Member::GroundStation, m1, m2],
    );
    let theirs = fleet_dir(tmp.path(), "theirs", "f", &[Member::GroundStation]);

    let port = free_loopback_port();
    let hub_ep = ZenohEndpoints::loopback_tls(
        port,
        &[],
        tls_of(&ours, Member::Router),
        Some(AccessControl {
            fleet: "f".into(),
            mav_ids: vec![1, 2],
            generations: Default::default(),
        }),
    );
    let hub = open_session(&hub_ep).await.expect("hub with TLS and ACL opens");

    let mav1 = open_session(&client(port, tls_of(&ours, m1)))
        .await
        .expect("mav1 joins");
    let (_sub, seen) = listen_all(&mav1, &keys).await;

    // The ground station commands mav1: allowed.
    let gcs = open_session(&client(port, tls_of(&ours, Member::GroundStation)))
        .await
        .expect("gcs joins");
    put_then_marker(
        &gcs,
        &seen,
        &[(keys.mav(MavId(2), Topic::State), "gcs-spoofs-mav2")],
        (keys.mav(MavId(1), Topic::Cmd), "gcs-cmd"),
        "gcs command",
    )
    .await;

    // MAV 2: its own state passes; commands and mav1's state do not.
    let mav2 = open_session(&client(port, tls_of(&ours, m2)))
        .await
        .expect("mav2 joins");
    let forbidden = [
        (keys.mav(MavId(1), Topic::State), "mav2-spoofs-mav1"),
        (keys.mav(MavId(1), Topic::Plan), "mav2-spoofs-mav1-plan"),
        (keys.mav(MavId(1), Topic::Cmd), "mav2-commands-mav1"),
        (keys.key(Node::AllMavs, Topic::Cmd), "mav2-commands-all"),
        (keys.mav(MavId(2), Topic::VehicleTruth), "mav2-fakes-truth"),
    ];
    put_then_marker(
        &mav2,
        &seen,
        &forbidden,
        (keys.mav(MavId(2), Topic::State), "mav2-state"),
        "mav2 state",
    )
    .await;

    let got = seen.lock().unwrap().clone();
    for (k, v) in forbidden
        .iter()
        .chain(&[(keys.mav(MavId(2), Topic::State), "gcs-spoofs-mav2")])
    {
        assert!(
            !got.contains(&(k.clone(), v.to_string())),
            "{k} {v:?} passed the ACL: {got:?}"
        );
    }

    // Strangers: no client certificate, plain TCP, another fleet's CA.
    let no_cert = {
        let mut c = zenoh::Config::default();
        for (k, v) in [
            ("mode", "\"client\"".to_string()),
            ("connect/endpoints", format!("[\"tls/127.0.0.1:{port}\"]")),
            ("scouting/multicast/enabled", "false".into()),
            ("scouting/gossip/enabled", "false".into()),
            (
                "transport/link/tls/root_ca_certificate",
                format!("{:?}", ours.join("ca.pem").display().to_string()),
            ),
        ] {
            c.insert_json5(k, &v).unwrap();
        }
        c
    };
    let plain = ZenohEndpoints {
        mode: SessionMode::Client,
        ..ZenohEndpoints::loopback(0, &[port])
    }
    .to_config()
    .unwrap();
    let foreign = client(port, tls_of(&theirs, Member::GroundStation))
        .to_config()
        .unwrap();
    for (what, cfg) in [
        ("no certificate", no_cert),
        ("plain tcp", plain),
        ("other fleet's CA", foreign),
    ] {
        match tokio::time::timeout(Duration::from_secs(20), zenoh::open(cfg)).await {
            Err(_) => {} // never connected
            Ok(Err(_)) => {}
            Ok(Ok(s)) => {
                // Opened without a router link: whatever it puts must not arrive.
                let k = keys.key(Node::AllMavs, Topic::Cmd);
                for _ in 0..5 {
                    s.put(k.as_str(), what).await.unwrap();
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                assert!(
                    !seen.lock().unwrap().iter().any(|(_, v)| v == what),
                    "{what}: a stranger's command arrived"
                );
                s.close().await.unwrap();
            }
        }
    }
    // And the fleet still works afterwards.
    put_then_marker(
        &gcs,
        &seen,
        &[],
        (keys.key(Node::AllMavs, Topic::Cmd), "gcs-all-cmd"),
        "gcs broadcast",
    )
    .await;
    wait_for(&seen, &keys.mav(MavId(2), Topic::State), "mav2-state", "mav2 state").await;
    for s in [mav2, gcs, mav1, hub] {
        s.close().await.unwrap();
    }
}

/// Revocation by generation: MAV 2's certificate is re-issued (a stolen vehicle). With the
/// hub's ACL naming generation 2, the old certificate still joins (same CA) but can publish
/// nothing, not even under `mav2/`, and receives nothing; the new one publishes as before.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reissued_members_old_certificate_can_neither_publish_nor_receive() {
    let tmp = tempfile::tempdir().unwrap();
    let keys = FleetKeys::new("f").unwrap();
    let m2 = Member::Mav(MavId(2));
    let dir = fleet_dir(
        tmp.path(),
        "ours",
        "f",
        &[Member::Router, Member::GroundStation, Member::Mav(MavId(1)), m2],
    );
    // Keep the stolen pair, then re-issue.
    let stolen_dir = tmp.path().join("stolen");
    std::fs::create_dir_all(&stolen_dir).unwrap();
    for f in ["ca.pem", "mav2.pem", "mav2.key"] {
        std::fs::copy(dir.join(f), stolen_dir.join(f)).unwrap();
    }
    let (_, generation) = reissue_member_certificate(&dir, m2, &["127.0.0.1".into()]).unwrap();
    assert_eq!(generation, 2);
    let generations = read_generations(&dir).unwrap();

    let port = free_loopback_port();
    let hub = open_session(&ZenohEndpoints::loopback_tls(
        port,
        &[],
        tls_of(&dir, Member::Router),
        Some(AccessControl {
            fleet: "f".into(),
            mav_ids: vec![1, 2],
            generations,
        }),
    ))
    .await
    .expect("hub opens");
    let mav1 = open_session(&client(port, tls_of(&dir, Member::Mav(MavId(1)))))
        .await
        .expect("mav1 joins");
    let (_sub1, seen_by_mav1) = listen_all(&mav1, &keys).await;

    // The stolen certificate: the TLS handshake may succeed (same CA), the ACL admits nothing.
    let stolen = open_session(&client(port, tls_of(&stolen_dir, m2))).await;
    let stolen_seen = match &stolen {
        Ok(s) => {
            let (sub, seen) = listen_all(s, &keys).await;
            for _ in 0..5 {
                s.put(keys.mav(MavId(2), Topic::State).as_str(), "stolen-state")
                    .await
                    .unwrap();
                s.put(keys.key(Node::AllMavs, Topic::Cmd).as_str(), "stolen-cmd")
                    .await
                    .unwrap();
            }
            Some((sub, seen))
        }
        Err(_) => None,
    };
    // The re-issued certificate publishes MAV 2's state; the ground station commands. Order
    // on each link shows what would have arrived: the markers come after the stolen puts.
    let mav2 = open_session(&client(port, tls_of(&dir, m2)))
        .await
        .expect("re-issued mav2 joins");
    put_then_marker(
        &mav2,
        &seen_by_mav1,
        &[],
        (keys.mav(MavId(2), Topic::State), "mav2-g2-state"),
        "re-issued mav2 state",
    )
    .await;
    let gcs = open_session(&client(port, tls_of(&dir, Member::GroundStation)))
        .await
        .expect("gcs joins");
    put_then_marker(
        &gcs,
        &seen_by_mav1,
        &[],
        (keys.mav(MavId(1), Topic::Cmd), "gcs-cmd"),
        "gcs command",
    )
    .await;
    let got = seen_by_mav1.lock().unwrap().clone();
    for v in ["stolen-state", "stolen-cmd"] {
        assert!(
            !got.iter().any(|(_, b)| b == v),
            "{v} from the revoked certificate arrived: {got:?}"
        );
    }
    if let Some((_sub, seen)) = &stolen_seen {
        // (Its own puts reach its own subscriber locally.)
        let seen = seen.lock().unwrap();
        let fleet: Vec<_> = seen.iter().filter(|(_, b)| !b.starts_with("stolen-")).collect();
        assert!(
            fleet.is_empty(),
            "the revoked certificate received fleet traffic: {fleet:?}"
        );
    }
    for s in [mav2, gcs, mav1, hub] {
        s.close().await.unwrap();
    }
    if let Ok(s) = stolen {
        s.close().await.unwrap();
    }
}
