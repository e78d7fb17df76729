//! The companion's command gate with real Zenoh sessions on loopback and real key files:
//! valid signed commands pass and are acked with a signature; forged ones are dropped
//! unanswered; replayed, stale and unsigned ones are refused with the reason in a signed ack; the replay counter survives a
//! restart of the gate (a fresh session reading the same counter file).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use aircap_companion::command_auth::CommandAuthConfig;
use aircap_companion::command_gate::{self, AckPublisher, GateStats};
use aircap_protocol::auth::{SignedAck, SignedCommand, SigningKey, ack_signature_ok, sign_command};
use aircap_protocol::keys::{FleetKeys, Topic};
use aircap_protocol::{AckResult, CommandAck, CommandKind, CommandTarget, MavId, OperatorCommand, Timestamp};
use aircap_transport::keyfile::{generate_key_pair, key_paths, load_public_key, load_signing_key};
use aircap_transport::{TypedPublisher, TypedSubscriber, ZenohEndpoints, free_loopback_port, open_session};
use tokio::sync::mpsc;

const MAV: MavId = MavId(1);

fn now() -> Timestamp {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap();
    Timestamp::from_nanos(d.as_nanos() as i64)
}

fn cmd(request_id: u64, issued: Timestamp) -> OperatorCommand {
    OperatorCommand {
        request_id,
        target: CommandTarget::Mav(MAV),
        issued,
        kind: CommandKind::Hold,
    }
}

struct Companion {
    session: zenoh::Session,
    rx: mpsc::Receiver<OperatorCommand>,
    acks: AckPublisher,
    stats: Arc<GateStats>,
    port: u16,
}

async fn start_companion(keys: &FleetKeys, auth: &CommandAuthConfig) -> Companion {
    let port = free_loopback_port();
    let session = open_session(&ZenohEndpoints::loopback(port, &[])).await.unwrap();
    let acks = AckPublisher::new(&session, keys, MAV, Some(auth)).await.unwrap();
    let (tx, rx) = mpsc::channel(16);
    // The daemon pushes into its control loop's inbox; here accepted commands go to a channel.
    let stats = command_gate::spawn(&session, keys, MAV, Some(auth), acks.clone(), move |cmd| {
        let _ = tx.try_send(cmd);
    })
    .await
    .unwrap();
    Companion {
        session,
        rx,
        acks,
        stats,
        port,
    }
}

struct Operator {
    session: zenoh::Session,
    signed: TypedPublisher<SignedCommand>,
    plain: TypedPublisher<OperatorCommand>,
    acks: TypedSubscriber<SignedAck>,
}

async fn start_operator(keys: &FleetKeys, port: u16) -> Operator {
    let session = open_session(&ZenohEndpoints::loopback(0, &[port])).await.unwrap();
    let key = keys.mav(MAV, Topic::Cmd);
    Operator {
        signed: TypedPublisher::new(&session, key.clone()).await.unwrap(),
        plain: TypedPublisher::new(&session, key).await.unwrap(),
        acks: TypedSubscriber::new(&session, keys.mav(MAV, Topic::Ack)).await.unwrap(),
        session,
    }
}

/// Send fresh valid commands until one passes (the route to the gate takes a moment).
async fn first_accepted(
    op: &Operator,
    c: &mut Companion,
    gcs: &SigningKey,
    counter: &mut u64,
) -> (OperatorCommand, u64) {
    for _ in 0..100 {
        *counter += 1;
        op.signed
            .put(&sign_command(gcs, "f", cmd(*counter, now()), *counter))
            .await
            .unwrap();
        if let Ok(Some(got)) = tokio::time::timeout(Duration::from_millis(200), c.rx.recv()).await {
            return (got.clone(), got.request_id);
        }
    }
    panic!("no signed command passed the gate");
}

async fn next_ack(op: &mut Operator) -> SignedAck {
    tokio::time::timeout(Duration::from_secs(10), op.acks.recv())
        .await
        .expect("an ack within 10 s")
        .expect("ack stream open")
        .msg
}

async fn expect_refusal(
    op: &mut Operator,
    c: &mut Companion,
    request_id: u64,
    mav_pub: &aircap_protocol::auth::PublicKey,
    reason_part: &str,
) {
    let a = next_ack(op).await;
    assert!(ack_signature_ok(mav_pub, "f", &a), "refusal acks are signed by the MAV");
    assert_eq!(a.ack.request_id, request_id);
    match &a.ack.result {
        AckResult::Rejected { reason } => assert!(reason.contains(reason_part), "{reason:?} lacks {reason_part:?}"),
        other => panic!("expected a refusal ({reason_part}), got {other:?}"),
    }
    assert!(c.rx.try_recv().is_err(), "a refused command reached the mission");
}

/// A forgery is counted and dropped in the callback, unanswered (review s3) and never obeyed.
async fn expect_forgery_dropped(c: &mut Companion, forged_total: u64) {
    for _ in 0..200 {
        if c.stats.forged.load(Ordering::Relaxed) >= forged_total {
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    assert_eq!(
        c.stats.forged.load(Ordering::Relaxed),
        forged_total,
        "the forgery was not counted"
    );
    assert!(c.rx.try_recv().is_err(), "a forged command reached the mission");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_replayed_stale_and_unsigned_commands_are_refused_and_the_counter_survives_a_restart() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    generate_key_pair(dir, "gcs").unwrap();
    generate_key_pair(dir, "mav1").unwrap();
    generate_key_pair(dir, "rogue").unwrap();
    let gcs = load_signing_key(&key_paths(dir, "gcs").0).unwrap();
    let rogue = load_signing_key(&key_paths(dir, "rogue").0).unwrap();
    let mav_pub = load_public_key(&key_paths(dir, "mav1").1).unwrap();
    let auth = CommandAuthConfig {
        gcs_public_key: key_paths(dir, "gcs").1,
        signing_key: key_paths(dir, "mav1").0,
        counter_file: dir.join("command-counter"),
        max_age_s: 30.0,
        max_future_s: 5.0,
    };
    let keys = FleetKeys::new("f").unwrap();
    let mut c = start_companion(&keys, &auth).await;
    let mut op = start_operator(&keys, c.port).await;
    let mut counter = 1000u64;

    // Valid: passes, and the daemon's ack comes back signed over the accepted counter.
    let (accepted, request_id) = first_accepted(&op, &mut c, &gcs, &mut counter).await;
    // Each probe used its counter as its request id.
    let accepted_counter = request_id;
    c.acks
        .put(&CommandAck {
            request_id,
            mav: MAV,
            stamp: now(),
            result: AckResult::Accepted,
        })
        .await
        .unwrap();
    let a = next_ack(&mut op).await;
    assert_eq!((a.ack.request_id, a.command_counter), (request_id, accepted_counter));
    assert!(ack_signature_ok(&mav_pub, "f", &a));
    assert!(
        !ack_signature_ok(&gcs.public_key(), "f", &a),
        "the MAV's key, not the gcs's"
    );

    // Forged: a key the companion does not trust.
    counter += 1;
    op.signed
        .put(&sign_command(&rogue, "f", cmd(7001, now()), counter))
        .await
        .unwrap();
    expect_forgery_dropped(&mut c, 1).await;

    // Tampered: a valid signature over other content.
    counter += 1;
    let mut t = sign_command(&gcs, "f", cmd(7002, now()), counter);
    t.command.kind = CommandKind::Abort;
    op.signed.put(&t).await.unwrap();
    expect_forgery_dropped(&mut c, 2).await;
    // (No ack answers either: the next ack below must be the stale command's refusal.)

    // Stale: issued two minutes ago, fresh counter.
    counter += 1;
    op.signed
        .put(&sign_command(&gcs, "f", cmd(7003, now().plus_secs(-120.0)), counter))
        .await
        .unwrap();
    expect_refusal(&mut op, &mut c, 7003, &mav_pub, "stale").await;

    // Unsigned.
    op.plain.put(&cmd(7004, now())).await.unwrap();
    expect_refusal(&mut op, &mut c, 7004, &mav_pub, "unsigned").await;

    // Replayed with an old counter under a new request id.
    op.signed
        .put(&sign_command(&gcs, "f", cmd(7005, now()), accepted_counter - 1))
        .await
        .unwrap();
    expect_refusal(&mut op, &mut c, 7005, &mav_pub, "replayed").await;

    // An exact replay of the accepted command: dropped (counted), no ack, never obeyed.
    let rejected_before = c.stats.rejected.load(Ordering::Relaxed);
    op.signed
        .put(&sign_command(&gcs, "f", accepted.clone(), accepted_counter))
        .await
        .unwrap();
    for _ in 0..100 {
        if c.stats.rejected.load(Ordering::Relaxed) > rejected_before {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(c.stats.rejected.load(Ordering::Relaxed), rejected_before + 1);
    assert!(c.rx.try_recv().is_err());
    assert_eq!(
        std::fs::read_to_string(&auth.counter_file).unwrap().trim(),
        accepted_counter.to_string(),
        "only accepted counters are persisted"
    );

    // Restart: a new gate reads the counter file; the old command replayed is refused, a new
    // valid one is accepted.
    op.session.close().await.unwrap();
    c.session.close().await.unwrap();
    let mut c = start_companion(&keys, &auth).await;
    let mut op = start_operator(&keys, c.port).await;
    let replay = sign_command(&gcs, "f", accepted, accepted_counter);
    // The route may take a moment: resend the replay until its refusal arrives.
    let refusal = loop {
        op.signed.put(&replay).await.unwrap();
        if let Ok(Some(r)) = tokio::time::timeout(Duration::from_millis(300), op.acks.recv()).await {
            break r.msg;
        }
    };
    match &refusal.ack.result {
        AckResult::Rejected { reason } => assert!(reason.contains("replayed"), "{reason}"),
        other => panic!("a replay after restart was not refused: {other:?}"),
    }
    assert!(c.rx.try_recv().is_err(), "the replay after restart reached the mission");
    let (_, _) = first_accepted(&op, &mut c, &gcs, &mut counter).await;
    assert_eq!(c.stats.accepted.load(Ordering::Relaxed), 1);
    op.session.close().await.unwrap();
    c.session.close().await.unwrap();
}

/// B1 (flight review): a flood of ordinary commands — unsigned ones (each refused with a
/// signed ack) and validly signed ones (each persisting its counter) — arrives faster than
/// the gate can check them; a signed Land sent right after must still reach the mission.
/// Before: a 64-slot `try_send` channel in front of the checks dropped whatever came while
/// it was full, the Land included.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_land_after_a_command_flood_is_delivered() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    generate_key_pair(dir, "gcs").unwrap();
    generate_key_pair(dir, "mav1").unwrap();
    let gcs = load_signing_key(&key_paths(dir, "gcs").0).unwrap();
    let auth = CommandAuthConfig {
        gcs_public_key: key_paths(dir, "gcs").1,
        signing_key: key_paths(dir, "mav1").0,
        counter_file: dir.join("command-counter"),
        max_age_s: 30.0,
        max_future_s: 5.0,
    };
    let keys = FleetKeys::new("f").unwrap();
    let port = free_loopback_port();
    let session = open_session(&ZenohEndpoints::loopback(port, &[])).await.unwrap();
    let acks = AckPublisher::new(&session, &keys, MAV, Some(&auth)).await.unwrap();
    // Unbounded here: the daemon's inbox never drops a Land either.
    let (tx, mut rx) = mpsc::unbounded_channel();
    let stats = command_gate::spawn(&session, &keys, MAV, Some(&auth), acks, move |cmd| {
        let _ = tx.send(cmd);
    })
    .await
    .unwrap();
    let op = start_operator(&keys, port).await;
    // Wait for the route: a valid Hold gets through.
    let mut counter = 1u64;
    let mut routed = false;
    for _ in 0..100 {
        counter += 1;
        op.signed
            .put(&sign_command(&gcs, "f", cmd(counter, now()), counter))
            .await
            .unwrap();
        if tokio::time::timeout(Duration::from_millis(200), rx.recv())
            .await
            .is_ok()
        {
            routed = true;
            break;
        }
    }
    assert!(routed, "no signed command passed the gate");
    while rx.try_recv().is_ok() {}

    const FLOOD: u64 = 3000;
    for k in 0..FLOOD {
        op.plain.put(&cmd(100_000 + k, now())).await.unwrap();
        counter += 1;
        op.signed
            .put(&sign_command(&gcs, "f", cmd(counter, now()), counter))
            .await
            .unwrap();
    }
    counter += 1;
    let land = OperatorCommand {
        request_id: 999_999,
        target: CommandTarget::Mav(MAV),
        issued: now(),
        kind: CommandKind::Land,
    };
    op.signed
        .put(&sign_command(&gcs, "f", land.clone(), counter))
        .await
        .unwrap();
    let got_land = tokio::time::timeout(Duration::from_secs(20), async {
        while let Some(c) = rx.recv().await {
            if c.kind == CommandKind::Land {
                return Some(c);
            }
        }
        None
    })
    .await;
    let shed = stats.shed.load(Ordering::Relaxed);
    assert_eq!(
        got_land.ok().flatten().map(|c| c.request_id),
        Some(999_999),
        "the Land after a flood of {} ordinary commands was dropped (shed {shed})",
        2 * FLOOD
    );
    assert!(
        shed > 0,
        "the flood was shed (rate limit / ordinary lane), not queued without bound"
    );
    op.session.close().await.unwrap();
    session.close().await.unwrap();
}

/// A checker for the pure intake tests: the ground-station key `gcs`, MAV 1, counter 0.
fn intake_with_auth(gcs: &SigningKey) -> aircap_companion::command_intake::Intake {
    use aircap_companion::command_auth::CommandChecker;
    let checker = CommandChecker::new("f", MAV, gcs.public_key(), 0, 30.0, 5.0);
    aircap_companion::command_intake::Intake::new(Some(checker))
}

fn signed_msg(
    key: &SigningKey,
    id: u64,
    counter: u64,
    kind: CommandKind,
) -> Result<aircap_protocol::AnyMessage, aircap_protocol::DecodeError> {
    let c = OperatorCommand {
        request_id: id,
        target: CommandTarget::Mav(MAV),
        issued: now(),
        kind,
    };
    Ok(aircap_protocol::AnyMessage::SignedCommand(sign_command(
        key, "f", c, counter,
    )))
}

/// B1, the intake alone (pure, time as data): 10 000 ordinary payloads per source in one
/// second then a Land — the Land comes out first, the ordinary flood is rate-limited and
/// bounded, and another source keeps its own budget.
#[test]
fn the_intake_serves_a_land_first_and_sheds_only_ordinary_traffic() {
    use aircap_companion::command_intake::{Channel, ORDINARY_CAPACITY, Pushed};
    use aircap_protocol::AnyMessage;
    let gcs = SigningKey::from_seed(&[1; 32]).unwrap();
    let mut intake = intake_with_auth(&gcs);
    let mut shed = 0;
    for k in 0..10_000u64 {
        let t = k as f64 * 1e-4;
        let unsigned = Ok(AnyMessage::OperatorCommand(cmd(k, now())));
        for (ch, m) in [
            (Channel::ThisMav, unsigned),
            (Channel::ThisMav, signed_msg(&gcs, k, k + 1, CommandKind::Hold)),
        ] {
            if matches!(intake.push(ch, m, t, now()), Pushed::ShedRate | Pushed::ShedFull) {
                shed += 1;
            }
        }
    }
    assert!(shed > 19_000, "the flood is shed, {shed}");
    assert!(intake.len() <= ORDINARY_CAPACITY);
    // An unsigned Land is refused anyway when commands must be signed: ordinary traffic.
    let unsigned_land = Ok(AnyMessage::OperatorCommand(OperatorCommand {
        kind: CommandKind::Land,
        ..cmd(1, now())
    }));
    assert!(matches!(
        intake.push(Channel::ThisMav, unsigned_land, 1.0, now()),
        Pushed::ShedRate | Pushed::ShedFull
    ));
    assert_eq!(
        intake.push(
            Channel::ThisMav,
            signed_msg(&gcs, 77_777, 20_001, CommandKind::Land),
            1.0,
            now()
        ),
        Pushed::Safety
    );
    assert_eq!(
        intake.push(
            Channel::Broadcast,
            signed_msg(&gcs, 77_778, 20_002, CommandKind::Abort),
            1.0,
            now()
        ),
        Pushed::Safety
    );
    let first = intake.pop().unwrap();
    match first.message {
        Ok(AnyMessage::SignedCommand(s)) => assert_eq!(s.command.kind, CommandKind::Land),
        other => panic!("a Land first, got {other:?}"),
    }
    match intake.pop().unwrap().message {
        Ok(AnyMessage::SignedCommand(s)) => assert_eq!(s.command.kind, CommandKind::Abort),
        other => panic!("the Abort second, got {other:?}"),
    }
    // After a quiet second the rate budget is back (the lane drained).
    while intake.pop().is_some() {}
    assert_eq!(
        intake.push(
            Channel::ThisMav,
            signed_msg(&gcs, 5, 20_003, CommandKind::Hold),
            3.0,
            now()
        ),
        Pushed::Ordinary
    );
}

/// Review S1: forged Land/Abort/RTL (signed-looking, wrong key) never take the safety lane,
/// and a forged signed flood does not use up the ground station's rate budget: 50 000
/// forged Lands and 50 000 forged Holds in one second, then a genuine Land and a genuine
/// Hold — both are waiting, the Land first, and nothing forged is. Before: the kind was
/// peeked before any signature check, so every forgery entered the 4096-slot safety lane
/// (the genuine Land evicted or behind thousands of forgeries) and the forged Holds shed the
/// genuine one.
#[test]
fn forged_safety_commands_never_enter_the_safety_lane_nor_use_the_signed_budget() {
    use aircap_companion::command_intake::{Channel, Pushed};
    use aircap_protocol::AnyMessage;
    let gcs = SigningKey::from_seed(&[1; 32]).unwrap();
    let rogue = SigningKey::from_seed(&[9; 32]).unwrap();
    let mut intake = intake_with_auth(&gcs);
    let kinds = [
        CommandKind::Land,
        CommandKind::Abort,
        CommandKind::ReturnToLaunch,
        CommandKind::Hold,
    ];
    for k in 0..100_000u64 {
        let t = k as f64 * 1e-5;
        let pushed = intake.push(
            Channel::ThisMav,
            signed_msg(&rogue, k, 1_000 + k, kinds[(k % 4) as usize].clone()),
            t,
            now(),
        );
        assert_eq!(pushed, Pushed::Forged, "forgery {k}");
    }
    assert!(intake.is_empty(), "{} forgeries are waiting", intake.len());
    assert_eq!(
        intake.push(Channel::ThisMav, signed_msg(&gcs, 1, 10, CommandKind::Hold), 1.0, now()),
        Pushed::Ordinary,
        "the genuine Hold keeps its budget"
    );
    assert_eq!(
        intake.push(Channel::ThisMav, signed_msg(&gcs, 2, 11, CommandKind::Land), 1.0, now()),
        Pushed::Safety
    );
    let kinds: Vec<_> = std::iter::from_fn(|| intake.pop())
        .map(|i| match i.message {
            Ok(AnyMessage::SignedCommand(s)) => s.command.kind,
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(kinds, [CommandKind::Land, CommandKind::Hold]);
}

/// Review S1: replays of a genuine Land (a captured copy sent 10 000 times) wait once; after
/// the Land is accepted its copies are replays and go to the rate-limited ordinary lane,
/// where the checker refuses them.
#[test]
fn replayed_genuine_lands_wait_once_and_are_ordinary_after_acceptance() {
    use aircap_companion::command_intake::{Channel, ORDINARY_CAPACITY, Pushed};
    let gcs = SigningKey::from_seed(&[1; 32]).unwrap();
    let mut intake = intake_with_auth(&gcs);
    let land = signed_msg(&gcs, 7, 70, CommandKind::Land);
    let copy = || match &land {
        Ok(m) => Ok(m.clone()),
        Err(_) => unreachable!(),
    };
    assert_eq!(intake.push(Channel::ThisMav, copy(), 0.0, now()), Pushed::Safety);
    for k in 0..10_000 {
        assert_eq!(
            intake.push(Channel::Broadcast, copy(), k as f64 * 1e-4, now()),
            Pushed::Duplicate
        );
    }
    assert_eq!(intake.len(), 1);
    assert!(intake.pop().is_some());
    intake.commit(70);
    let mut ordinary = 0;
    for k in 0..10_000 {
        match intake.push(Channel::ThisMav, copy(), 1.0 + k as f64 * 1e-4, now()) {
            Pushed::Ordinary => ordinary += 1,
            Pushed::ShedRate | Pushed::ShedFull => {}
            other => panic!("a replay after acceptance went {other:?}"),
        }
    }
    assert!(ordinary <= ORDINARY_CAPACITY, "{ordinary} replays queued");
}

/// Review S1, with real Zenoh sessions: 50 000 forged-signature Lands, then a genuine Land
/// and a genuine Hold. The genuine Land reaches the mission from the copies the operator
/// sends at the ground station's resend cadence, the Hold too (the ordinary lane is not
/// starved), and no forgery is answered (review s3: a signed refusal over the forger's
/// counter could be believed).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_genuine_land_after_fifty_thousand_forged_lands_is_delivered_and_no_forgery_is_answered() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    generate_key_pair(dir, "gcs").unwrap();
    generate_key_pair(dir, "mav1").unwrap();
    let gcs = load_signing_key(&key_paths(dir, "gcs").0).unwrap();
    let rogue = SigningKey::from_seed(&[9; 32]).unwrap();
    let auth = CommandAuthConfig {
        gcs_public_key: key_paths(dir, "gcs").1,
        signing_key: key_paths(dir, "mav1").0,
        counter_file: dir.join("command-counter"),
        max_age_s: 30.0,
        max_future_s: 5.0,
    };
    let keys = FleetKeys::new("f").unwrap();
    let mut c = start_companion(&keys, &auth).await;
    let mut op = start_operator(&keys, c.port).await;
    let mut counter = 1u64;
    let _ = first_accepted(&op, &mut c, &gcs, &mut counter).await;
    while op.acks.try_recv().is_some() {}

    const FORGED: u64 = 50_000;
    for k in 0..FORGED {
        let land = OperatorCommand {
            request_id: 500_000 + k,
            target: CommandTarget::Mav(MAV),
            issued: now(),
            kind: CommandKind::Land,
        };
        // Counters above anything genuine, fresh stamps: only the signature gives them away.
        op.signed
            .put(&sign_command(&rogue, "f", land, u64::MAX / 2 + k))
            .await
            .unwrap();
    }
    let land = |counter| {
        let c = OperatorCommand {
            request_id: 999_999,
            target: CommandTarget::Mav(MAV),
            issued: now(),
            kind: CommandKind::Land,
        };
        sign_command(&gcs, "f", c, counter)
    };
    let started = std::time::Instant::now();
    let mut sends = 0;
    let mut got = None;
    // The ground station's cadence (operator/client.rs): a fresh counter every 0.7 s.
    while got.is_none() && started.elapsed() < Duration::from_secs(60) {
        counter += 1;
        sends += 1;
        op.signed.put(&land(counter)).await.unwrap();
        let deadline = tokio::time::Instant::now() + Duration::from_millis(700);
        while let Ok(Some(cmd)) = tokio::time::timeout_at(deadline, c.rx.recv()).await {
            if cmd.kind == CommandKind::Land {
                got = Some(cmd);
                break;
            }
        }
    }
    let forged = c.stats.forged.load(Ordering::Relaxed);
    eprintln!(
        "genuine Land after {FORGED} forged: delivered after {:.2} s, {sends} send(s); forged counted {forged}",
        started.elapsed().as_secs_f64()
    );
    assert_eq!(
        got.map(|c| c.request_id),
        Some(999_999),
        "the genuine Land was not delivered"
    );
    counter += 1;
    op.signed
        .put(&sign_command(&gcs, "f", cmd(1_000_001, now()), counter))
        .await
        .unwrap();
    // (Later copies of the Land, each with its own counter, are delivered too: the daemon
    // dedupes by request id.)
    let hold = tokio::time::timeout(Duration::from_secs(20), async {
        while let Some(cmd) = c.rx.recv().await {
            if cmd.kind == CommandKind::Hold {
                return Some(cmd.request_id);
            }
        }
        None
    })
    .await;
    assert_eq!(hold.ok().flatten(), Some(1_000_001), "the Hold after the flood");
    // Every forgery that Zenoh delivered was counted and dropped (the publisher may drop
    // some under congestion; most arrive on loopback).
    assert!(forged > FORGED / 2, "forged counted {forged}");
    assert_eq!(
        c.stats.rejected.load(Ordering::Relaxed),
        0,
        "a forgery was refused with an ack"
    );
    while let Some(a) = op.acks.try_recv() {
        assert!(
            !matches!(a.msg.ack.result, AckResult::Rejected { .. }),
            "an ack answered a forgery: {:?}",
            a.msg.ack
        );
    }
    op.session.close().await.unwrap();
    c.session.close().await.unwrap();
}
