//! Zenoh mutual TLS and the fleet ACL with real processes, over loopback: `aircap-hil` (the
//! autopilot) + `aircap-companion` for MAV 1 joined to a TLS hub that enforces the ACL. The
//! ground station's certificate commands MAV 1; a valid member's certificate of the same
//! fleet (MAV 2) cannot, and neither can a certificate of another fleet's CA: the companion
//! never acts on their commands. The companion obeys unsigned commands here (no
//! `[command_auth]`), so only TLS + ACL stand between a stranger and MAV 1.

mod companion_support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use aircap_protocol::keys::{FleetKeys, Topic};
use aircap_protocol::{AckResult, CommandAck, CommandKind, CommandTarget, Heartbeat, MavId, OperatorCommand};
use aircap_tests::{ChildGuard, bin_path, workspace_root};
use aircap_transport::certs::{Member, create_fleet_ca, create_member_certificate, member_files};
use aircap_transport::{
    AccessControl, SessionMode, TlsFiles, TypedPublisher, TypedSubscriber, ZenohEndpoints, free_loopback_port,
    open_session,
};
use companion_support::{free_mavlink_base, hil_companion_config, spawn_companions, wall_now, without_perception};

fn tls_of(dir: &std::path::Path, m: Member) -> TlsFiles {
    let f = member_files(dir, m);
    TlsFiles {
        ca_certificate: f.ca_certificate,
        certificate: f.certificate,
        private_key: f.private_key,
        verify_name_on_connect: true,
    }
}

fn record_start(request_id: u64, session: &str) -> OperatorCommand {
    OperatorCommand {
        request_id,
        target: CommandTarget::Mav(MavId(1)),
        issued: wall_now(),
        kind: CommandKind::RecordStart {
            session: session.into(),
        },
    }
}

fn recorded(dir: &std::path::Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_the_ground_stations_certificate_can_command_a_companion_over_tls() {
    let tmp = tempfile::tempdir().unwrap();
    let keys = FleetKeys::new("aircap").unwrap();
    let ours = tmp.path().join("tls");
    create_fleet_ca(&ours, "aircap").unwrap();
    let (m1, m2) = (Member::Mav(MavId(1)), Member::Mav(MavId(2)));
    for m in [Member::Router, Member::GroundStation, m1, m2] {
        create_member_certificate(&ours, m, &["127.0.0.1".into()]).unwrap();
    }
    let theirs = tmp.path().join("other-fleet");
    create_fleet_ca(&theirs, "aircap").unwrap();
    create_member_certificate(&theirs, Member::GroundStation, &["127.0.0.1".into()]).unwrap();

    // The hub: a TLS router enforcing the fleet ACL.
    let hub_port = free_loopback_port();
    let acl = AccessControl {
        fleet: "aircap".into(),
        mav_ids: vec![1, 2],
        generations: Default::default(),
    };
    let hub = open_session(&ZenohEndpoints::loopback_tls(
        hub_port,
        &[],
        tls_of(&ours, Member::Router),
        Some(acl),
    ))
    .await
    .expect("the TLS hub opens");

    // The hil: the autopilot over MAVLink (its own plain Zenoh port is not joined to the hub).
    let base = free_mavlink_base();
    let mut hil_cmd = Command::new(bin_path("aircap-hil").unwrap());
    hil_cmd
        .current_dir(workspace_root())
        .args(["--mavlink-base-port", &base.to_string()])
        .args(["--zenoh-listen", &free_loopback_port().to_string()])
        .args(["--gps-fix-after-s", "1"])
        .arg("--no-render")
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let _hil = ChildGuard::spawn("aircap-hil", &mut hil_cmd).unwrap();

    // The companion: its [zenoh] over mutual TLS with MAV 1's certificate and the same ACL.
    let comp_port = free_loopback_port();
    let rec = tmp.path().join("rec");
    let files = member_files(&ours, m1);
    let tls_line = format!(
        "gossip = false\ntls = {{ ca_certificate = {:?}, certificate = {:?}, private_key = {:?}, verify_name_on_connect = true }}\naccess_control = {{ fleet = \"aircap\", mav_ids = [1, 2] }}",
        files.ca_certificate.display().to_string(),
        files.certificate.display().to_string(),
        files.private_key.display().to_string(),
    );
    let extra = [
        (
            format!("listen = [\"tcp/127.0.0.1:{comp_port}\"]"),
            format!("listen = [\"tls/127.0.0.1:{comp_port}\"]"),
        ),
        (
            format!("connect = [\"tcp/127.0.0.1:{hub_port}\"]"),
            format!("connect = [\"tls/127.0.0.1:{hub_port}\"]"),
        ),
        ("gossip = false".to_string(), tls_line),
    ];
    let cfg = hil_companion_config(tmp.path(), 1, base, comp_port, hub_port, &rec, &extra);
    let text = without_perception(&std::fs::read_to_string(&cfg).unwrap());
    std::fs::write(&cfg, text).unwrap();
    let check = Command::new(bin_path("aircap-companion").unwrap())
        .arg("--config")
        .arg(&cfg)
        .arg("--check-config")
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "the TLS companion config is refused: {}{}",
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
    let _companion = spawn_companions(std::slice::from_ref(&cfg));

    let client = |dir: &std::path::Path, m: Member| ZenohEndpoints {
        mode: SessionMode::Client,
        ..ZenohEndpoints::loopback_tls(0, &[hub_port], tls_of(dir, m), None)
    };
    let gcs = open_session(&client(&ours, Member::GroundStation))
        .await
        .expect("the ground station joins");
    let mut heartbeats = TypedSubscriber::<Heartbeat>::new(&gcs, keys.mav(MavId(1), Topic::Heartbeat))
        .await
        .unwrap();
    let mut acks = TypedSubscriber::<CommandAck>::new(&gcs, keys.mav(MavId(1), Topic::Ack))
        .await
        .unwrap();
    tokio::time::timeout(Duration::from_secs(60), heartbeats.recv())
        .await
        .expect("MAV 1's heartbeat reaches the ground station over TLS within 60 s")
        .expect("heartbeat stream open");

    // MAV 2's certificate (a valid fleet member) tries to command MAV 1.
    let mav2 = open_session(&client(&ours, m2)).await.expect("mav2 joins");
    let mav2_cmd = TypedPublisher::<OperatorCommand>::new(&mav2, keys.mav(MavId(1), Topic::Cmd))
        .await
        .unwrap();
    // Another fleet's certificate: the handshake fails (or, opened without a link, its puts
    // go nowhere).
    let foreign = tokio::time::timeout(
        Duration::from_secs(20),
        open_session(&client(&theirs, Member::GroundStation)),
    )
    .await;
    let foreign_cmd = match &foreign {
        Ok(Ok(s)) => Some(
            TypedPublisher::<OperatorCommand>::new(s, keys.mav(MavId(1), Topic::Cmd))
                .await
                .unwrap(),
        ),
        _ => None,
    };
    for _ in 0..10 {
        mav2_cmd.put(&record_start(101, "sess-mav2")).await.unwrap();
        if let Some(p) = &foreign_cmd {
            p.put(&record_start(102, "sess-foreign")).await.unwrap();
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }

    // The ground station's certificate: the command is obeyed and acked.
    let gcs_cmd = TypedPublisher::<OperatorCommand>::new(&gcs, keys.mav(MavId(1), Topic::Cmd))
        .await
        .unwrap();
    let t0 = Instant::now();
    let mut answered = None;
    let mut others = Vec::new();
    while answered.is_none() && t0.elapsed() < Duration::from_secs(30) {
        gcs_cmd.put(&record_start(103, "sess-gcs")).await.unwrap();
        let deadline = tokio::time::Instant::now() + Duration::from_millis(700);
        while let Ok(Some(a)) = tokio::time::timeout_at(deadline, acks.recv()).await {
            if a.msg.request_id == 103 {
                answered = Some(a.msg.result.clone());
            } else {
                others.push(a.msg);
            }
        }
    }
    assert!(
        matches!(answered, Some(AckResult::Accepted | AckResult::Completed)),
        "the ground station's command over TLS: {answered:?}"
    );
    // Let anything MAV 2 or the foreigner got through arrive, then look.
    tokio::time::sleep(Duration::from_secs(2)).await;
    while let Some(a) = acks.try_recv() {
        others.push(a.msg);
    }
    assert!(
        !others.iter().any(|a| a.request_id == 101 || a.request_id == 102),
        "a command from a non-gcs certificate was answered: {others:?}"
    );
    let files = recorded(&rec);
    assert!(
        files.iter().any(|f| f.contains("sess-gcs")),
        "the ground station's recording started: {files:?}"
    );
    assert!(
        !files
            .iter()
            .any(|f| f.contains("sess-mav2") || f.contains("sess-foreign")),
        "a forbidden command was acted on: {files:?}"
    );
    eprintln!(
        "foreign session: {}",
        match &foreign {
            Err(_) => "timed out".to_string(),
            Ok(Err(e)) => format!("refused ({e})"),
            Ok(Ok(_)) => "opened without a link".to_string(),
        }
    );
    if let Ok(Ok(s)) = foreign {
        s.close().await.unwrap();
    }
    for s in [mav2, gcs, hub] {
        s.close().await.unwrap();
    }
}
