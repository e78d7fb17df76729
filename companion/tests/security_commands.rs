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

/// Fresh `gcs` and `mav1` key pairs in `dir`: the ground station's signing key and MAV 1's
/// `[command_auth]` (counter file in `dir`, 30 s age limit, 5 s future limit).
fn gcs_and_mav1_keys(dir: &std::path::Path) -> (SigningKey, CommandAuthConfig) {
    generate_key_pair(dir, "gcs").unwrap();
    generate_key_pair(dir, "mav1").unwrap();
    let auth = CommandAuthConfig {
        gcs_public_key: key_paths(dir, "gcs").1,
        signing_key: key_paths(dir, "mav1").0,
        counter_file: dir.join("command-counter"),
        max_age_s: 30.0,
        max_future_s: 5.0,
    };
    (load_signing_key(&key_paths(dir, "gcs").0).unwrap(), auth)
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
    let (gcs, auth) = gcs_and_mav1_keys(dir);
    generate_key_pair(dir, "rogue").unwrap();
    let rogue = load_signing_key(&key_paths(dir, "rogue").0).unwrap();
    let mav_pub = load_public_key(&key_paths(dir, "mav1").1).unwrap();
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
    // Review (S1 second reading): an unsigned payload reusing the accepted request id is
    // refused, and the daemon's later acks for that request are still signed over the
    // accepted counter (before, the refusal re-mapped the request id to counter 0, and the
    // ground station then disbelieved every ack of the obeyed command).
    op.plain.put(&cmd(request_id, now())).await.unwrap();
    let refusal = next_ack(&mut op).await;
    assert_eq!((refusal.ack.request_id, refusal.command_counter), (request_id, 0));
    c.acks
        .put(&CommandAck {
            request_id,
            mav: MAV,
            stamp: now(),
            result: AckResult::Completed,
        })
        .await
        .unwrap();
    let later = next_ack(&mut op).await;
    assert_eq!(
        (later.ack.request_id, later.command_counter),
        (request_id, accepted_counter),
        "the obeyed command's ack is signed over its own counter"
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
    let (gcs, auth) = gcs_and_mav1_keys(dir);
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

/// The pure intake with a pre-check as the gate runs it (ground-station key `gcs`, MAV 1).
struct TestIntake {
    checker: aircap_companion::command_auth::CommandChecker,
    last: u64,
    intake: aircap_companion::command_intake::Intake,
}

impl TestIntake {
    fn new(gcs: &SigningKey) -> Self {
        use aircap_companion::command_auth::CommandChecker;
        TestIntake {
            checker: CommandChecker::new("f", MAV, gcs.public_key(), 0, 30.0, 5.0),
            last: 0,
            intake: aircap_companion::command_intake::Intake::new(),
        }
    }

    fn push(
        &mut self,
        ch: aircap_companion::command_intake::Channel,
        m: Result<aircap_protocol::AnyMessage, aircap_protocol::DecodeError>,
        t_s: f64,
    ) -> aircap_companion::command_intake::Pushed {
        let wall = now();
        let d = aircap_companion::command_intake::precheck(Some(&self.checker), self.last, &m, wall);
        self.intake.push(ch, m, d, t_s, wall)
    }

    /// What the checker task does with the next item when it accepts it.
    fn accept_next(&mut self) -> aircap_companion::command_intake::Item {
        let item = self.intake.pop().expect("an item");
        if let Ok(aircap_protocol::AnyMessage::SignedCommand(s)) = &item.message {
            self.last = self.last.max(s.counter);
        }
        self.intake.finished(&item);
        item
    }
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

fn kind_of(item: &aircap_companion::command_intake::Item) -> CommandKind {
    match &item.message {
        Ok(aircap_protocol::AnyMessage::SignedCommand(s)) => s.command.kind.clone(),
        Ok(aircap_protocol::AnyMessage::OperatorCommand(c)) => c.kind.clone(),
        other => panic!("{other:?}"),
    }
}

/// B1, the intake alone (pure, time as data): 10 000 ordinary payloads per source in one
/// second then a Land — the Land comes out first, the ordinary flood is rate-limited and
/// bounded, and another source keeps its own budget.
#[test]
fn the_intake_serves_a_land_first_and_sheds_only_ordinary_traffic() {
    use aircap_companion::command_intake::{Channel, ORDINARY_CAPACITY, Pushed};
    use aircap_protocol::AnyMessage;
    let gcs = SigningKey::from_seed(&[1; 32]).unwrap();
    let mut t = TestIntake::new(&gcs);
    let mut shed = 0;
    for k in 0..10_000u64 {
        let at = k as f64 * 1e-4;
        let unsigned = Ok(AnyMessage::OperatorCommand(cmd(k, now())));
        for (ch, m) in [
            (Channel::ThisMav, unsigned),
            (Channel::ThisMav, signed_msg(&gcs, k, k + 1, CommandKind::Hold)),
        ] {
            if matches!(t.push(ch, m, at), Pushed::ShedRate | Pushed::ShedFull) {
                shed += 1;
            }
        }
    }
    assert!(shed > 19_000, "the flood is shed, {shed}");
    assert!(t.intake.len() <= ORDINARY_CAPACITY);
    // An unsigned Land is refused anyway when commands must be signed: ordinary traffic.
    let unsigned_land = Ok(AnyMessage::OperatorCommand(OperatorCommand {
        kind: CommandKind::Land,
        ..cmd(1, now())
    }));
    assert!(matches!(
        t.push(Channel::ThisMav, unsigned_land, 1.0),
        Pushed::ShedRate | Pushed::ShedFull
    ));
    assert_eq!(
        t.push(
            Channel::ThisMav,
            signed_msg(&gcs, 77_777, 20_001, CommandKind::Land),
            1.0
        ),
        Pushed::Safety
    );
    assert_eq!(
        t.push(
            Channel::Broadcast,
            signed_msg(&gcs, 77_778, 20_002, CommandKind::Abort),
            1.0
        ),
        Pushed::Safety
    );
    assert_eq!(kind_of(&t.accept_next()), CommandKind::Land);
    assert_eq!(kind_of(&t.accept_next()), CommandKind::Abort);
    // After a quiet second the rate budget is back (the lane drained).
    while t.intake.pop().is_some() {}
    assert_eq!(
        t.push(Channel::ThisMav, signed_msg(&gcs, 5, 20_003, CommandKind::Hold), 3.0),
        Pushed::Ordinary
    );
}

/// Review S1: forged Land/Abort/RTL (signed-looking, wrong key) never take the safety lane,
/// and a forged signed flood does not use up the ground station's rate budget: 100 000
/// forgeries in one second, then a genuine Land and a genuine Hold — both are waiting, the
/// Land first, and nothing forged is. Before: the kind was peeked before any signature
/// check, so every forgery entered the 4096-slot safety lane (the genuine Land evicted or
/// behind thousands of forgeries) and the forged Holds shed the genuine one.
#[test]
fn forged_safety_commands_never_enter_the_safety_lane_nor_use_the_signed_budget() {
    use aircap_companion::command_intake::{Channel, Pushed};
    let gcs = SigningKey::from_seed(&[1; 32]).unwrap();
    let rogue = SigningKey::from_seed(&[9; 32]).unwrap();
    let mut t = TestIntake::new(&gcs);
    let kinds = [
        CommandKind::Land,
        CommandKind::Abort,
        CommandKind::ReturnToLaunch,
        CommandKind::Hold,
    ];
    for k in 0..100_000u64 {
        let at = k as f64 * 1e-5;
        let pushed = t.push(
            Channel::ThisMav,
            signed_msg(&rogue, k, 1_000 + k, kinds[(k % 4) as usize].clone()),
            at,
        );
        assert_eq!(pushed, Pushed::Forged, "forgery {k}");
    }
    assert!(t.intake.is_empty(), "{} forgeries are waiting", t.intake.len());
    assert_eq!(
        t.push(Channel::ThisMav, signed_msg(&gcs, 1, 10, CommandKind::Hold), 1.0),
        Pushed::Ordinary,
        "the genuine Hold keeps its budget"
    );
    assert_eq!(
        t.push(Channel::ThisMav, signed_msg(&gcs, 2, 11, CommandKind::Land), 1.0),
        Pushed::Safety
    );
    let kinds: Vec<_> = std::iter::from_fn(|| t.intake.pop()).map(|i| kind_of(&i)).collect();
    assert_eq!(kinds, [CommandKind::Land, CommandKind::Hold]);
}

/// Review S1 (second reading): copies of one genuine command — a Land captured off the wire
/// and replayed 10 000 times — wait once, also while the checker persists it (between pop
/// and finish); after its acceptance they are replays, which take their own small bucket: a
/// genuine fresh Hold after them still gets in.
#[test]
fn replayed_genuine_commands_wait_once_and_do_not_use_the_ground_stations_budget() {
    use aircap_companion::command_intake::{Channel, ORDINARY_CAPACITY, Pushed, REFUSED_BURST};
    let gcs = SigningKey::from_seed(&[1; 32]).unwrap();
    let mut t = TestIntake::new(&gcs);
    let land = signed_msg(&gcs, 7, 70, CommandKind::Land);
    let copy = || match &land {
        Ok(m) => Ok(m.clone()),
        Err(_) => unreachable!(),
    };
    assert_eq!(t.push(Channel::ThisMav, copy(), 0.0), Pushed::Safety);
    for k in 0..10_000 {
        assert_eq!(t.push(Channel::Broadcast, copy(), k as f64 * 1e-5), Pushed::Duplicate);
    }
    assert_eq!(t.intake.len(), 1);
    // Popped and being persisted: copies are still duplicates until it is finished.
    let item = t.intake.pop().unwrap();
    assert_eq!(t.push(Channel::ThisMav, copy(), 0.2), Pushed::Duplicate);
    t.last = 70;
    t.intake.finished(&item);
    let mut queued = 0;
    for k in 0..10_000 {
        match t.push(Channel::ThisMav, copy(), 0.3 + k as f64 * 1e-5) {
            Pushed::Ordinary => queued += 1,
            Pushed::ShedRate | Pushed::ShedFull => {}
            other => panic!("a replay after acceptance went {other:?}"),
        }
    }
    assert!(queued <= REFUSED_BURST as usize, "{queued} replays queued");
    assert!(t.intake.len() <= ORDINARY_CAPACITY);
    assert_eq!(
        t.push(Channel::ThisMav, signed_msg(&gcs, 8, 80, CommandKind::Hold), 0.5),
        Pushed::Ordinary,
        "a genuine Hold after 10 000 replays"
    );
}

/// Without `[command_auth]` (bench setups) the safety lane is bounded: 10 000 distinct
/// unsigned Lands keep at most `SAFETY_CAPACITY`, the newest.
#[test]
fn without_auth_the_safety_lane_is_bounded_and_keeps_the_newest() {
    use aircap_companion::command_intake::{Channel, Intake, Pushed, SAFETY_CAPACITY, precheck};
    use aircap_protocol::AnyMessage;
    let mut intake = Intake::new();
    let mut overflow = 0;
    for k in 0..10_000u64 {
        let m = Ok(AnyMessage::OperatorCommand(OperatorCommand {
            kind: CommandKind::Land,
            ..cmd(k, now())
        }));
        let d = precheck(None, 0, &m, now());
        if intake.push(Channel::ThisMav, m, d, k as f64 * 1e-4, now()) == Pushed::SafetyOverflow {
            overflow += 1;
        }
    }
    assert_eq!(intake.len(), SAFETY_CAPACITY);
    assert_eq!(overflow, 10_000 - SAFETY_CAPACITY);
    match intake.pop().map(|i| i.message) {
        Some(Ok(AnyMessage::OperatorCommand(c))) => assert_eq!(c.request_id, (10_000 - SAFETY_CAPACITY) as u64),
        other => panic!("{other:?}"),
    }
}

/// Review S1, with real Zenoh sessions: while a forger floods MAV 1's command key with
/// signed-looking Lands at 2000/s (fresh stamps, counters far above anything genuine: only
/// the signature gives them away), the operator's genuine Land — resent at the ground
/// station's 0.7 s cadence with a fresh counter each time — reaches the mission within one
/// resend, a genuine Hold too (the ordinary lane is not starved), and no forgery is answered
/// (review s3). Before: every forgery took the lossless safety lane ahead of the Land and was
/// answered with a signed refusal, so the checker drained fewer than arrived.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_genuine_land_during_a_forged_land_flood_is_delivered_within_one_resend_and_no_forgery_is_answered() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (gcs, auth) = gcs_and_mav1_keys(dir);
    let rogue = SigningKey::from_seed(&[9; 32]).unwrap();
    let keys = FleetKeys::new("f").unwrap();
    let mut c = start_companion(&keys, &auth).await;
    let mut op = start_operator(&keys, c.port).await;
    let mut counter = 1u64;
    let _ = first_accepted(&op, &mut c, &gcs, &mut counter).await;
    while op.acks.try_recv().is_some() {}

    // The forger: its own session, 20 forged Lands every 10 ms until stopped.
    let forger = open_session(&ZenohEndpoints::loopback(0, &[c.port])).await.unwrap();
    let forger_pub = TypedPublisher::<SignedCommand>::new(&forger, keys.mav(MAV, Topic::Cmd))
        .await
        .unwrap();
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flood = {
        let stop = stop.clone();
        tokio::spawn(async move {
            let mut sent = 0u64;
            let mut tick = tokio::time::interval(Duration::from_millis(10));
            while !stop.load(Ordering::Relaxed) {
                tick.tick().await;
                for _ in 0..20 {
                    let land = OperatorCommand {
                        request_id: 500_000 + sent,
                        target: CommandTarget::Mav(MAV),
                        issued: now(),
                        kind: CommandKind::Land,
                    };
                    forger_pub
                        .put(&sign_command(&rogue, "f", land, u64::MAX / 2 + sent))
                        .await
                        .unwrap();
                    sent += 1;
                }
            }
            sent
        })
    };
    // Let the flood reach the companion first.
    for _ in 0..100 {
        if c.stats.forged.load(Ordering::Relaxed) > 500 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(c.stats.forged.load(Ordering::Relaxed) > 500, "the flood did not arrive");

    // The ground station's cadence (operator/client.rs): a fresh counter every 0.7 s.
    async fn resend_until(
        op: &Operator,
        c: &mut Companion,
        gcs: &SigningKey,
        counter: &mut u64,
        command: OperatorCommand,
        max_sends: usize,
    ) -> usize {
        for sends in 1..=max_sends {
            *counter += 1;
            op.signed
                .put(&sign_command(gcs, "f", command.clone(), *counter))
                .await
                .unwrap();
            let deadline = tokio::time::Instant::now() + Duration::from_millis(700);
            while let Ok(Some(got)) = tokio::time::timeout_at(deadline, c.rx.recv()).await {
                if got.request_id == command.request_id {
                    return sends;
                }
            }
        }
        panic!(
            "{:?} not delivered after {max_sends} sends during the flood (forged counted {}, shed before the pre-check {})",
            command.kind,
            c.stats.forged.load(Ordering::Relaxed),
            c.stats.shed_unchecked.load(Ordering::Relaxed)
        );
    }
    let land = OperatorCommand {
        request_id: 999_999,
        target: CommandTarget::Mav(MAV),
        issued: now(),
        kind: CommandKind::Land,
    };
    let t0 = std::time::Instant::now();
    let land_sends = resend_until(&op, &mut c, &gcs, &mut counter, land, 2).await;
    let land_s = t0.elapsed().as_secs_f64();
    let hold_sends = resend_until(&op, &mut c, &gcs, &mut counter, cmd(1_000_001, now()), 2).await;
    stop.store(true, Ordering::Relaxed);
    let sent = flood.await.unwrap();
    let forged = c.stats.forged.load(Ordering::Relaxed);
    eprintln!(
        "during a flood of {sent} forged Lands (2000/s): Land delivered after {land_s:.2} s ({land_sends} send(s)), Hold after {hold_sends} send(s); forged counted {forged}, shed before the pre-check {}",
        c.stats.shed_unchecked.load(Ordering::Relaxed)
    );
    assert!(forged > sent / 2, "forged counted {forged} of {sent}");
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
    forger.close().await.unwrap();
    op.session.close().await.unwrap();
    c.session.close().await.unwrap();
}
