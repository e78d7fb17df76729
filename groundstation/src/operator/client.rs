//! The async operator client: publish a command, resend until acknowledged, collect acks;
//! and a status listener. Publishes its own heartbeat while running so companions count
//! the ground station as present.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{
    CommandAck, CommandKind, CommandTarget, Heartbeat, MavId, NodeRole, OperatorCommand, Timestamp, VehicleState,
};
use aircap_transport::{TypedPublisher, TypedSubscriber};

use super::acks::{AckCollector, WaitFor};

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
}

impl Operator {
    pub async fn new(session: zenoh::Session, keys: FleetKeys) -> anyhow::Result<Self> {
        let hb = TypedPublisher::<Heartbeat>::new(&session, keys.key(Node::GroundStation, Topic::Heartbeat)).await?;
        Ok(Operator {
            session,
            keys,
            hb,
            started: Instant::now(),
        })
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
        };
        if let Err(e) = self.hb.put(&hb).await {
            tracing::debug!(%e, "gcs heartbeat not sent");
        }
    }

    /// Companions heard within `window`.
    pub async fn discover(&self, window: Duration) -> anyhow::Result<BTreeSet<MavId>> {
        let mut sub = TypedSubscriber::<Heartbeat>::new(&self.session, self.keys.every_node(Topic::Heartbeat)).await?;
        let deadline = tokio::time::Instant::now() + window;
        let mut found = BTreeSet::new();
        while let Ok(Some(r)) = tokio::time::timeout_at(deadline, sub.recv()).await {
            if let Some((Node::Mav(m), _)) = self.keys.parse(&r.key)
                && r.msg.role == NodeRole::Companion
            {
                found.insert(m);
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
        let mut acks = TypedSubscriber::<CommandAck>::new(&self.session, self.keys.every_node(Topic::Ack)).await?;
        let (targets, sends): (Vec<MavId>, Vec<(String, CommandTarget)>) = if targets.is_empty() {
            let found = self.discover(Duration::from_millis(1500)).await?;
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
            publishers.push((
                TypedPublisher::<OperatorCommand>::new(&self.session, key).await?,
                target,
            ));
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
                            p.put(&cmd).await?;
                        }
                    }
                }
                r = acks.recv() => {
                    let Some(r) = r else { break };
                    if collector.offer(&r.msg) {
                        tracing::info!(mav = %r.msg.mav, result = ?r.msg.result, "ack");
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
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(deadline) => break,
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
