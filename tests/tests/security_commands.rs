//! Signed operator commands with real processes (`aircap-hil` + `aircap-companion` with
//! `[command_auth]` + `aircap-gcs`), over loopback: the ground station's signed command is
//! accepted and its ack verified; an unsigned command is refused with the reason in the ack,
//! one signed by another key is dropped unanswered, and the companion acts on neither.

mod companion_support;

use aircap_transport::keyfile::generate_key_pair;
use companion_support::{CompanionEdits, Rig};

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn only_commands_signed_by_the_ground_station_key_are_obeyed() {
    let dir = tempfile::tempdir().unwrap();
    let keys = dir.path().join("keys");
    let rogue = dir.path().join("rogue");
    generate_key_pair(&keys, "gcs").unwrap();
    generate_key_pair(&keys, "mav1").unwrap();
    // The rogue has its own "gcs" key but knows MAV 1's public key (so it can read acks).
    generate_key_pair(&rogue, "gcs").unwrap();
    std::fs::copy(keys.join("mav1.pub"), rogue.join("mav1.pub")).unwrap();
    let section = format!(
        "[command_auth]\ngcs_public_key = {:?}\nsigning_key = {:?}\ncounter_file = {:?}\n\n[recording]",
        keys.join("gcs.pub").display().to_string(),
        keys.join("mav1.key").display().to_string(),
        dir.path().join("command-counter").display().to_string(),
    );
    let replace = [("[recording]", section.as_str())];
    let rig = Rig::start(None, dir, CompanionEdits { replace: &replace });
    let key_dir = keys.display().to_string();
    let rogue_dir = rogue.display().to_string();

    // Unsigned: refused, with the reason.
    let out = rig.gcs(&["cmd", "record-start", "sess-plain", "--mav", "1", "--timeout-s", "10"]);
    assert!(
        !out.status.success(),
        "an unsigned command was accepted: {}",
        stdout(&out)
    );
    assert!(stdout(&out).contains("unsigned"), "{}", stdout(&out));

    // Signed by a key the companion does not trust: dropped unanswered (a refusal signed by
    // the MAV over a forger's counter could be believed; review s3), never acted on.
    let out = rig.gcs(&[
        "--key-dir",
        &rogue_dir,
        "cmd",
        "record-start",
        "sess-forged",
        "--mav",
        "1",
        "--timeout-s",
        "5",
    ]);
    assert!(!out.status.success(), "a forged command was accepted: {}", stdout(&out));
    assert!(stdout(&out).contains("mav1: no ack (timeout)"), "{}", stdout(&out));
    assert!(
        !rig.seen
            .lock()
            .unwrap()
            .state
            .as_ref()
            .is_some_and(|v| v.autopilot.armed),
        "nothing was acted on"
    );

    // The ground station's own key: accepted, and the ack's signature checked by the CLI.
    let out = rig.gcs(&[
        "--key-dir",
        &key_dir,
        "cmd",
        "record-start",
        "sess-ok",
        "--mav",
        "1",
        "--timeout-s",
        "15",
    ]);
    assert!(out.status.success(), "the signed command failed: {}", stdout(&out));
    // RecordStart answers Completed once the file is open (Accepted while it is not yet).
    let answer = stdout(&out);
    assert!(
        answer.contains("mav1: Accepted") || answer.contains("mav1: Completed"),
        "{answer}"
    );
    let counter: u64 = std::fs::read_to_string(rig.dir.path().join("command-counter"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(counter > 0, "the companion persisted the accepted counter");
    let recorded = std::fs::read_dir(rig.dir.path().join("rec"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect::<Vec<_>>()
        })
        .unwrap_or_default();
    assert!(
        recorded.iter().any(|n| n.contains("sess-ok"))
            && !recorded
                .iter()
                .any(|n| n.contains("sess-forged") || n.contains("sess-plain")),
        "only the signed session started recording: {recorded:?}"
    );
}
