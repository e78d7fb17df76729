//! The async operator client: publish a command, resend until acknowledged, collect acks;
//! and a status listener. Publishes its own heartbeat while running so companions count
//! the ground station as present.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use aircap_protocol::auth::SignedCommand;
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{AnyMessage, decode_any};
use aircap_protocol::{
    CommandAck, CommandKind, CommandTarget, Heartbeat, MavId, NodeRole, OperatorCommand, Timestamp, VehicleState,
};
use aircap_transport::{TransportError, TypedPublisher, TypedSubscriber};

use super::acks::{AckCollector, WaitFor};
use super::signer::CommandSigner;

pub fn wall_now() -> Timestamp {
    let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
    Timestamp::from_nanos(d.as_nanos() as i64)
}

/// A request id unlikely to repeat across operator invocations.
pub fn fresh_request_id() -> u64 {
    (wall_now().as_nanos() as u64) ^ ((std::process::id() as u64) << 48)
}

pub struct Operator {
    session: zenoh::Session,
    keys: FleetKeys,
    hb: TypedPublisher<Heartbeat>,
    started: Instant,
    /// Signs commands and verifies acks; `None` = unsigned (test fleets without keys).
    signer: Option<std::sync::Mutex<CommandSigner>>,
}

/// A command publisher: signed envelopes when the operator has a key.
enum CmdPublisher {
    Plain(TypedPublisher<OperatorCommand>),
    Signed(TypedPublisher<SignedCommand>),
}

impl Operator {
    pub async fn new(session: zenoh::Session, keys: FleetKeys) -> anyhow::Result<Self> {
        let hb = TypedPublisher::<Heartbeat>::new(&session, keys.key(Node::GroundStation, Topic::Heartbeat)).await?;
        Ok(Operator {
            session,
            keys,
            hb,
            started: Instant::now(),
            signer: None,
        })
    }

    /// Sign every command with this signer and believe only acks it verifies.
    pub fn with_signer(mut self, signer: CommandSigner) -> Self {
        self.signer = Some(std::sync::Mutex::new(signer));
        self
    }

    fn signer(&self) -> Option<std::sync::MutexGuard<'_, CommandSigner>> {
        self.signer
            .as_ref()
            .map(|m| m.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// Acks of this fleet, decoded (plain or signed) into a channel.
    async fn ack_feed(
        &self,
    ) -> Result<(zenoh::pubsub::Subscriber<()>, tokio::sync::mpsc::Receiver<AnyMessage>), TransportError> {
        let (tx, rx) = tokio::sync::mpsc::channel(256);
        let key = self.keys.every_node(Topic::Ack);
        let sub = self
            .session
            .declare_subscriber(key.clone())
            .callback(
                move |s: zenoh::sample::Sample| match decode_any(&s.payload().to_bytes()) {
                    Ok(m @ (AnyMessage::CommandAck(_) | AnyMessage::SignedAck(_))) => {
                        let _ = tx.try_send(m);
                    }
                    Ok(other) => tracing::debug!(kind = ?other.kind(), "non-ack on an ack key"),
                    Err(e) => tracing::debug!(%e, "undecodable ack"),
                },
            )
            .await
            .map_err(|e| TransportError::Declare {
                key,
                reason: e.to_string(),
            })?;
        Ok((sub, rx))
    }

    /// The ack inside `m` if it is believable: verified when signing, plain otherwise.
    fn believe(&self, m: AnyMessage, sent: &[u64]) -> Option<CommandAck> {
        match (m, self.signer()) {
            (AnyMessage::SignedAck(a), Some(s)) => match s.verify_ack(&a, sent) {
                Ok(ack) => Some(ack),
                Err(e) => {
                    tracing::warn!(%e, "ack not believed");
                    None
                }
            },
            (AnyMessage::CommandAck(a), Some(_)) => {
                tracing::warn!(mav = %a.mav, "unsigned ack not believed");
                None
            }
            (AnyMessage::SignedAck(a), None) => Some(a.ack),
            (AnyMessage::CommandAck(a), None) => Some(a),
            _ => None,
        }
    }

    async fn beat(&self) {
        let hb = Heartbeat {
            node: "gcs".into(),
            role: NodeRole::GroundStation,
            mav: None,
            stamp: wall_now(),
            uptime_s: self.started.elapsed().as_secs_f64(),
            mission: None,
            recording: false,
            alerts: vec![],
            recorder: None,
            health: None,
        };
        if let Err(e) = self.hb.put(&hb).await {
            tracing::debug!(%e, "gcs heartbeat not sent");
        }
    }

    /// Companions heard within `window`.
    pub async fn discover(&self, window: Duration) -> anyhow::Result<BTreeSet<MavId>> {
        self.heartbeats(window, None).await
    }

    /// Companions heard, waiting up to `first_within` for the first heartbeat and then until
    /// `settle` passes without a new MAV. A fixed short window misses the whole fleet when the
    /// ground station's session is slow to get its subscription routed (a loaded laptop, a
    /// busy hub); a long fixed window makes every command slow.
    pub async fn discover_settled(&self, first_within: Duration, settle: Duration) -> anyhow::Result<BTreeSet<MavId>> {
        self.heartbeats(first_within, Some(settle)).await
    }

    /// Companions heard until `first_within`, or, with `settle`, until `settle` after the last
    /// new one (at most `first_within + settle` in all).
    async fn heartbeats(&self, first_within: Duration, settle: Option<Duration>) -> anyhow::Result<BTreeSet<MavId>> {
        let mut sub = TypedSubscriber::<Heartbeat>::new(&self.session, self.keys.every_node(Topic::Heartbeat)).await?;
        let start = tokio::time::Instant::now();
        let hard_deadline = start + first_within + settle.unwrap_or_default();
        let mut deadline = start + first_within;
        let mut found = BTreeSet::new();
        while let Ok(Some(r)) = tokio::time::timeout_at(deadline, sub.recv()).await {
            if let Some((Node::Mav(m), _)) = self.keys.parse(&r.key)
                && r.msg.role == NodeRole::Companion
                && found.insert(m)
                && let Some(settle) = settle
            {
                deadline = (tokio::time::Instant::now() + settle).min(hard_deadline);
            }
        }
        Ok(found)
    }

    /// Send `kind` to `targets` (all discovered MAVs when empty) and wait for their acks.
    pub async fn command(
        &self,
        kind: CommandKind,
        targets: &[MavId],
        wait: WaitFor,
        timeout: Duration,
    ) -> anyhow::Result<AckCollector> {
        let request_id = fresh_request_id();
        let (_ack_sub, mut acks) = self.ack_feed().await?;
        let mut sent_counters: Vec<u64> = Vec::new();
        let (targets, sends): (Vec<MavId>, Vec<(String, CommandTarget)>) = if targets.is_empty() {
            let found = self
                .discover_settled(Duration::from_secs(8), Duration::from_millis(1500))
                .await?;
            if found.is_empty() {
                anyhow::bail!(
                    "no companion heartbeats heard on fleet {:?}: nobody to command",
                    self.keys.fleet()
                );
            }
            (
                found.into_iter().collect(),
                vec![(self.keys.key(Node::AllMavs, Topic::Cmd), CommandTarget::AllMavs)],
            )
        } else {
            (
                targets.to_vec(),
                targets
                    .iter()
                    .map(|m| (self.keys.mav(*m, Topic::Cmd), CommandTarget::Mav(*m)))
                    .collect(),
            )
        };
        let mut publishers = Vec::new();
        for (key, target) in sends {
            let p = if self.signer.is_some() {
                CmdPublisher::Signed(TypedPublisher::new(&self.session, key).await?)
            } else {
                CmdPublisher::Plain(TypedPublisher::new(&self.session, key).await?)
            };
            publishers.push((p, target));
        }
        let mut collector = AckCollector::new(request_id, targets, wait);
        let deadline = tokio::time::Instant::now() + timeout;
        // Resend until every MAV has answered at least once (receivers dedupe by request id):
        // a put right after connecting can precede the route to the subscriber.
        let mut resend = tokio::time::interval(Duration::from_millis(700));
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(deadline) => break,
                _ = resend.tick() => {
                    self.beat().await;
                    if !collector.silent().is_empty() {
                        for (p, target) in &publishers {
                            let cmd = OperatorCommand { request_id, target: *target, issued: wall_now(), kind: kind.clone() };
                            match p {
                                CmdPublisher::Plain(p) => p.put(&cmd).await?,
                                CmdPublisher::Signed(p) => {
                                    // A fresh counter per resend: receivers dedupe by request id.
                                    let now_us = (wall_now().as_nanos() / 1000).max(0) as u64;
                                    let signed = self.signer().map(|mut s| s.sign(cmd, now_us)).transpose()?;
                                    if let Some(signed) = signed {
                                        sent_counters.push(signed.counter);
                                        p.put(&signed).await?;
                                    }
                                }
                            }
                        }
                    }
                }
                r = acks.recv() => {
                    let Some(m) = r else { break };
                    let Some(ack) = self.believe(m, &sent_counters) else { continue };
                    if collector.offer(&ack) {
                        tracing::info!(mav = %ack.mav, result = ?ack.result, "ack");
                        if collector.done() { break; }
                    }
                }
            }
        }
        Ok(collector)
    }

    /// Listen for heartbeats and states for `window`; one summary line per node.
    pub async fn status(&self, window: Duration) -> anyhow::Result<Vec<String>> {
        let mut hbs = TypedSubscriber::<Heartbeat>::new(&self.session, self.keys.every_node(Topic::Heartbeat)).await?;
        let mut states =
            TypedSubscriber::<VehicleState>::new(&self.session, self.keys.every_node(Topic::State)).await?;
        let deadline = tokio::time::Instant::now() + window;
        let mut last_hb: BTreeMap<String, Heartbeat> = BTreeMap::new();
        let mut last_state: BTreeMap<MavId, VehicleState> = BTreeMap::new();
        // A ground station watching the fleet is a ground station: it keeps the companions'
        // ground link alive (their network failsafe) like one sending commands.
        let mut beat = tokio::time::interval(Duration::from_millis(500));
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(deadline) => break,
                _ = beat.tick() => self.beat().await,
                r = hbs.recv() => match r { Some(r) => { last_hb.insert(r.msg.node.clone(), r.msg); } None => break },
                r = states.recv() => match r { Some(r) => { last_state.insert(r.msg.mav, r.msg); } None => break },
            }
        }
        let mut lines = Vec::new();
        for (node, hb) in &last_hb {
            if hb.role == NodeRole::GroundStation {
                continue;
            }
            let mut line = format!(
                "{node}: mission {:?}, recording {}, up {:.0} s",
                hb.mission, hb.recording, hb.uptime_s
            );
            if let Some(s) = hb.mav.and_then(|m| last_state.get(&m)) {
                let p = s.position_enu_m;
                line += &format!(
                    ", pos ENU [{:.1}, {:.1}, {:.1}] m, {:?} {}, battery {:.1} V",
                    p[0],
                    p[1],
                    p[2],
                    s.autopilot.mode,
                    if s.autopilot.armed { "armed" } else { "disarmed" },
                    s.battery.voltage_v
                );
            }
            for a in &hb.alerts {
                line += &format!("\n    {:?} {}: {}", a.severity, a.code, a.text);
            }
            lines.push(line);
        }
        if lines.is_empty() {
            lines.push(format!("no companion heartbeats on fleet {:?}", self.keys.fleet()));
        }
        Ok(lines)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_transport::{ZenohEndpoints, free_loopback_port, open_session};

    fn companion_beat(id: u16) -> Heartbeat {
        Heartbeat {
            node: format!("mav{id}"),
            role: NodeRole::Companion,
            mav: Some(MavId(id)),
            stamp: wall_now(),
            uptime_s: 1.0,
            mission: None,
            recording: false,
            alerts: vec![],
            recorder: None,
            health: None,
        }
    }

    /// The CI failure this guards against: a loaded machine delayed every heartbeat past the
    /// old fixed 1.5 s window and `cmd record-stop` found nobody. A companion that is first
    /// heard 3 s into discovery, and a second one 1 s after it, are both found; and discovery
    /// ends by itself once the fleet is quiet rather than waiting out the whole window.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn late_heartbeats_are_still_discovered_and_discovery_settles() {
        let port = free_loopback_port();
        let hub = open_session(&ZenohEndpoints::loopback(port, &[])).await.unwrap();
        let gcs_session = open_session(&ZenohEndpoints::loopback(free_loopback_port(), &[port]))
            .await
            .unwrap();
        let keys = FleetKeys::new("discovery").unwrap();
        let op = Operator::new(gcs_session, keys.clone()).await.unwrap();
        let beats = |id: u16, after_ms: u64| {
            let (s, key) = (hub.clone(), keys.mav(MavId(id), Topic::Heartbeat));
            tokio::spawn(async move {
                tokio::time::sleep(Duration::from_millis(after_ms)).await;
                let p = TypedPublisher::<Heartbeat>::new(&s, key).await.unwrap();
                loop {
                    p.put(&companion_beat(id)).await.unwrap();
                    tokio::time::sleep(Duration::from_millis(500)).await;
                }
            })
        };
        let t0 = tokio::time::Instant::now();
        let a = beats(1, 3000);
        let b = beats(2, 4000);
        let found = op
            .discover_settled(Duration::from_secs(8), Duration::from_millis(1500))
            .await
            .unwrap();
        let took = t0.elapsed();
        a.abort();
        b.abort();
        assert_eq!(found, BTreeSet::from([MavId(1), MavId(2)]), "found {found:?}");
        assert!(
            took < Duration::from_millis(9000),
            "discovery should settle 1.5 s after the last new MAV, took {took:?}"
        );
    }
}
