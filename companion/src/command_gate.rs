//! The command receive path's shell: subscribes to this MAV's and the broadcast command keys;
//! a pre-check thread verifies and sorts each payload ([`crate::command_intake`]: forgeries
//! dropped unanswered, genuine Land/Abort/RTL lossless and first, ordinary traffic
//! rate-limited per source and shed under a flood); a task checks each command again
//! ([`crate::command_auth`]), persists the replay counter, forwards accepted commands to the
//! daemon and answers refusals with a `Rejected` ack — never a bad signature, and never a
//! Land/Abort/RTL (any answer would stop the ground station's resends). The
//! [`AckPublisher`] signs every ack with this MAV's key when `[command_auth]` is configured.
//!
//! Only accepted commands count as "network alive" for the failsafe: a stranger's forged
//! traffic cannot keep a MAV from its network-loss failsafe.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use aircap_protocol::auth::{SignedAck, SigningKey, sign_ack};
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{AckResult, AnyMessage, CommandAck, MavId, OperatorCommand, Timestamp, decode_any};
use aircap_transport::durable::{read_counter, write_counter};
use aircap_transport::keyfile::{load_public_key, load_signing_key};
use aircap_transport::{TransportError, TypedPublisher};

use crate::command_auth::{CommandAuthConfig, CommandChecker, Rejection, Verdict};
use crate::command_intake::{Channel, Intake, Item, Pushed, SAFETY_CAPACITY, is_safety_kind, precheck};

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn wall_now() -> Timestamp {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    Timestamp::from_nanos(d.as_nanos() as i64)
}

enum AckSink {
    Plain(TypedPublisher<CommandAck>),
    Signed {
        publisher: TypedPublisher<SignedAck>,
        key: SigningKey,
        fleet: String,
    },
}

struct AckInner {
    sink: AckSink,
    /// request id → counter of the accepted command, for the ack signature.
    counters: Mutex<VecDeque<(u64, u64)>>,
}

/// Publishes this MAV's acks on `mav<N>/ack`: signed [`SignedAck`]s with `[command_auth]`,
/// plain [`CommandAck`]s without.
#[derive(Clone)]
pub struct AckPublisher {
    inner: Arc<AckInner>,
}

impl AckPublisher {
    pub async fn new(
        session: &zenoh::Session,
        keys: &FleetKeys,
        mav: MavId,
        auth: Option<&CommandAuthConfig>,
    ) -> anyhow::Result<Self> {
        let key = keys.mav(mav, Topic::Ack);
        let sink = match auth {
            None => AckSink::Plain(TypedPublisher::new(session, key).await?),
            Some(a) => AckSink::Signed {
                publisher: TypedPublisher::new(session, key).await?,
                key: load_signing_key(&a.signing_key)?,
                fleet: keys.fleet().to_string(),
            },
        };
        Ok(AckPublisher {
            inner: Arc::new(AckInner {
                sink,
                counters: Mutex::new(VecDeque::new()),
            }),
        })
    }

    /// Remember the counter of an *accepted* command: the daemon's acks for its request id
    /// are signed over it. (Refusals never enter here: an unsigned or refused payload that
    /// reuses a genuine request id must not change what that request's acks are signed
    /// over.)
    fn remember_accepted(&self, request_id: u64, counter: u64) {
        let mut c = lock(&self.inner.counters);
        c.push_back((request_id, counter));
        while c.len() > 256 {
            c.pop_front();
        }
    }

    /// Publish an ack (signed over the counter of the accepted command it answers, when known).
    pub async fn put(&self, ack: &CommandAck) -> Result<(), TransportError> {
        let counter = lock(&self.inner.counters)
            .iter()
            .rev()
            .find(|(r, _)| *r == ack.request_id)
            .map_or(0, |(_, c)| *c);
        self.put_over(ack, counter).await
    }

    /// Publish an ack signed over `counter` (a refusal answers its own payload's counter).
    async fn put_over(&self, ack: &CommandAck, counter: u64) -> Result<(), TransportError> {
        match &self.inner.sink {
            AckSink::Plain(p) => p.put(ack).await,
            AckSink::Signed { publisher, key, fleet } => {
                publisher.put(&sign_ack(key, fleet, ack.clone(), counter)).await
            }
        }
    }
}

/// What the gate saw (for logs and tests).
#[derive(Debug, Default)]
pub struct GateStats {
    pub accepted: AtomicU64,
    pub rejected: AtomicU64,
    pub undecodable: AtomicU64,
    /// Ordinary traffic shed before the checks (per-source rate limit, full ordinary lane).
    pub shed: AtomicU64,
    /// Not signed by the ground station's key: dropped by the pre-check, never answered.
    pub forged: AtomicU64,
    /// Payloads dropped because the pre-check queue was full (a flood faster than the
    /// pre-check verifies).
    pub shed_unchecked: AtomicU64,
}

/// Payloads waiting for the pre-check at most, per kind (Zenoh's receive thread only decodes
/// and queues them; a full queue drops new arrivals, counted). Land/Abort/RTL have their own,
/// served first, so a flood of ordinary traffic cannot drop one before it is checked; only
/// a flood of forged safety commands faster than the pre-check verifies them can.
pub const PRECHECK_SAFETY_CAPACITY: usize = 4096;
pub const PRECHECK_ORDINARY_CAPACITY: usize = 1024;

type Decoded = (Channel, Result<AnyMessage, aircap_protocol::DecodeError>);

/// The queue between Zenoh's receive thread and the pre-check thread.
#[derive(Default)]
struct Unchecked {
    lanes: Mutex<(VecDeque<Decoded>, VecDeque<Decoded>)>,
    ready: std::sync::Condvar,
}

impl Unchecked {
    /// Queue a decoded payload; false when its lane is full (dropped).
    fn offer(&self, item: Decoded) -> bool {
        let safety = match &item.1 {
            Ok(AnyMessage::SignedCommand(s)) => is_safety_kind(&s.command.kind),
            Ok(AnyMessage::OperatorCommand(c)) => is_safety_kind(&c.kind),
            _ => false,
        };
        let mut l = lock(&self.lanes);
        let (lane, cap) = if safety {
            (&mut l.0, PRECHECK_SAFETY_CAPACITY)
        } else {
            (&mut l.1, PRECHECK_ORDINARY_CAPACITY)
        };
        if lane.len() >= cap {
            return false;
        }
        lane.push_back(item);
        drop(l);
        self.ready.notify_one();
        true
    }

    /// The next payload, safety first; `None` after a second without any (the caller checks
    /// whether the gate still exists).
    fn take(&self) -> Option<Decoded> {
        let mut l = lock(&self.lanes);
        loop {
            if let Some(x) = l.0.pop_front().or_else(|| l.1.pop_front()) {
                return Some(x);
            }
            let (g, timeout) = self
                .ready
                .wait_timeout(l, std::time::Duration::from_secs(1))
                .unwrap_or_else(|p| p.into_inner());
            l = g;
            if timeout.timed_out() && l.0.is_empty() && l.1.is_empty() {
                return None;
            }
        }
    }
}

struct Checked {
    checker: CommandChecker,
    counter_file: std::path::PathBuf,
}

fn load_checker(keys: &FleetKeys, mav: MavId, a: &CommandAuthConfig) -> anyhow::Result<Checked> {
    let gcs = load_public_key(&a.gcs_public_key)?;
    let last = read_counter(&a.counter_file).map_err(anyhow::Error::msg)?.unwrap_or(0);
    tracing::info!(gcs_key = %gcs.fingerprint(), last_counter = last, "signed commands required");
    Ok(Checked {
        checker: CommandChecker::new(keys.fleet(), mav, gcs, last, a.max_age_s, a.max_future_s),
        counter_file: a.counter_file.clone(),
    })
}

fn persist(path: &Path, counter: u64) -> Result<(), Rejection> {
    write_counter(path, counter).map_err(|e| Rejection::PersistFailed(e.to_string()))
}

/// Subscribe to the command keys and forward what passes to `tx`. Returns the gate's stats.
pub async fn spawn(
    session: &zenoh::Session,
    keys: &FleetKeys,
    mav: MavId,
    auth: Option<&CommandAuthConfig>,
    acks: AckPublisher,
    deliver: impl Fn(OperatorCommand) + Send + 'static,
) -> anyhow::Result<Arc<GateStats>> {
    let mut checked = auth.map(|a| load_checker(keys, mav, a)).transpose()?;
    if checked.is_none() {
        tracing::warn!("no [command_auth]: unsigned operator commands are obeyed (never do this in the field)");
    }
    let stats = Arc::new(GateStats::default());
    // Three stages. Zenoh's receive thread only decodes and queues (bounded per kind, tail
    // drop: it carries teammates' state and heartbeats too and must not wait on Ed25519). The
    // pre-check thread decodes, verifies and sorts into the intake's lanes without holding
    // its lock. The task below persists counters and forwards, safety lane first.
    let intake = Arc::new(Mutex::new(Intake::new()));
    let wake = Arc::new(tokio::sync::Notify::new());
    let last_counter = Arc::new(AtomicU64::new(checked.as_ref().map_or(0, |c| c.checker.last_counter())));
    let unchecked = Arc::new(Unchecked::default());
    {
        let (intake, wake, st, last) = (intake.clone(), wake.clone(), stats.clone(), last_counter.clone());
        let queue = unchecked.clone();
        let checker = checked.as_ref().map(|c| c.checker.clone());
        let started = std::time::Instant::now();
        std::thread::Builder::new()
            .name(format!("cmd-precheck-{}", mav.0))
            .spawn(move || {
                loop {
                    let Some((channel, message)) = queue.take() else {
                        // Idle: end once the subscribers (the only other holders) are gone.
                        if Arc::strong_count(&queue) == 1 {
                            return;
                        }
                        continue;
                    };
                    let wall = wall_now();
                    let decision = precheck(checker.as_ref(), last.load(Ordering::Acquire), &message, wall);
                    let now_s = started.elapsed().as_secs_f64();
                    match lock(&intake).push(channel, message, decision, now_s, wall) {
                        Pushed::Safety | Pushed::Ordinary => wake.notify_one(),
                        Pushed::Duplicate | Pushed::NotForUs => {}
                        Pushed::Forged => {
                            let n = st.forged.fetch_add(1, Ordering::Relaxed) + 1;
                            if n <= 5 || n.is_multiple_of(1000) {
                                tracing::warn!(forged = n, "command not signed by the ground station key: dropped unanswered");
                            }
                        }
                        Pushed::ShedRate | Pushed::ShedFull => {
                            let n = st.shed.fetch_add(1, Ordering::Relaxed) + 1;
                            if n == 1 || n.is_multiple_of(1000) {
                                tracing::warn!(shed = n, "command flood: ordinary traffic shed before the checks");
                            }
                        }
                        Pushed::SafetyOverflow => {
                            tracing::error!(
                                "safety-command lane over {SAFETY_CAPACITY} (unsigned commands allowed: a flood?): oldest dropped"
                            );
                            wake.notify_one();
                        }
                    }
                }
            })?;
    }
    let mut subscribers = Vec::new();
    for (key, channel) in [
        (keys.mav(mav, Topic::Cmd), Channel::ThisMav),
        (keys.key(Node::AllMavs, Topic::Cmd), Channel::Broadcast),
    ] {
        let (queue, st) = (unchecked.clone(), stats.clone());
        let s = session
            .declare_subscriber(key.clone())
            .callback(move |sample: zenoh::sample::Sample| {
                let message = decode_any(&sample.payload().to_bytes());
                if !queue.offer((channel, message)) {
                    let n = st.shed_unchecked.fetch_add(1, Ordering::Relaxed) + 1;
                    if n == 1 || n.is_multiple_of(1000) {
                        tracing::warn!(shed = n, "command flood: payloads dropped before the pre-check");
                    }
                }
            })
            .await
            .map_err(|e| TransportError::Declare {
                key,
                reason: e.to_string(),
            })?;
        subscribers.push(s);
    }
    drop(unchecked);
    let st = stats.clone();
    tokio::spawn(async move {
        let _subscribers = subscribers;
        // Request ids accepted recently (distinct): a replay of one is dropped without an
        // ack, so a captured copy cannot turn the operator's "accepted" into "rejected".
        let mut recent: VecDeque<u64> = VecDeque::new();
        loop {
            let next = lock(&intake).pop();
            let Some(item) = next else {
                wake.notified().await;
                continue;
            };
            let (verdict, refusal) = check_item(&item, checked.as_mut(), mav, &mut recent, &st);
            if let Some((counter, _)) = verdict.as_ref().filter(|(c, _)| *c > 0) {
                last_counter.fetch_max(*counter, Ordering::AcqRel);
            }
            lock(&intake).finished(&item);
            if let Some((request_id, counter, reason)) = refusal {
                st.rejected.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(request_id, counter, %reason, "operator command refused");
                let ack = CommandAck {
                    request_id,
                    mav,
                    stamp: wall_now(),
                    result: AckResult::Rejected {
                        reason: reason.to_string(),
                    },
                };
                // Signed over the refused payload's own counter.
                if let Err(e) = acks.put_over(&ack, counter).await {
                    tracing::warn!(%e, "refusal ack not published");
                }
            }
            if let Some((counter, cmd)) = verdict {
                if counter > 0 {
                    acks.remember_accepted(cmd.request_id, counter);
                }
                st.accepted.fetch_add(1, Ordering::Relaxed);
                deliver(cmd);
            }
        }
    });
    Ok(stats)
}

/// A refusal to answer: (request id, counter, reason).
type Refusal = (u64, u64, Rejection);

/// The checker task's judgement of one item: the command to obey (with its accepted counter,
/// 0 when unsigned) and/or a refusal to answer. Persists the counter of what it accepts.
fn check_item(
    item: &Item,
    checked: Option<&mut Checked>,
    mav: MavId,
    recent: &mut VecDeque<u64>,
    st: &GateStats,
) -> (Option<(u64, OperatorCommand)>, Option<Refusal>) {
    match (&item.message, checked) {
        (Ok(AnyMessage::OperatorCommand(c)), None) => (Some((0, c.clone())), None),
        (Ok(AnyMessage::SignedCommand(s)), None) => (Some((0, s.command.clone())), None),
        (Ok(AnyMessage::OperatorCommand(c)), Some(_)) => {
            let for_us = aircap_protocol::auth::addresses(c.target, mav);
            (None, for_us.then_some((c.request_id, 0, Rejection::Unsigned)))
        }
        // Judged at the pre-check's instant, so a command near `max_age_s` is not accepted
        // there and refused here.
        (Ok(AnyMessage::SignedCommand(s)), Some(ch)) => match ch.checker.check(s, item.wall_at_intake) {
            Verdict::NotForUs => (None, None),
            Verdict::Reject { request_id, .. } if recent.contains(&request_id) => {
                tracing::warn!(request_id, counter = s.counter, "replay of an accepted command dropped");
                st.rejected.fetch_add(1, Ordering::Relaxed);
                (None, None)
            }
            // Never answered: a refusal signed by this MAV over a forger's (request,
            // counter) could be believed by the ground station (review s3). The pre-check
            // drops these already; this is the second line.
            Verdict::Reject {
                reason: Rejection::BadSignature { .. },
                ..
            } => {
                st.forged.fetch_add(1, Ordering::Relaxed);
                (None, None)
            }
            // A refused Land/Abort/RTL is not answered: any answer is final for the ground
            // station, which would stop resending (with fresh counters and stamps) the
            // Land it meant.
            Verdict::Reject {
                request_id,
                counter,
                reason,
            } if is_safety_kind(&s.command.kind) => {
                st.rejected.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(request_id, counter, %reason, "safety command refused, not answered (the ground station resends)");
                (None, None)
            }
            Verdict::Reject {
                request_id,
                counter,
                reason,
            } => (None, Some((request_id, counter, reason))),
            Verdict::Accept { command, counter } => {
                let persisted = persist(&ch.counter_file, counter);
                if let Err(reason) = &persisted {
                    if !is_safety_kind(&command.kind) {
                        return (None, Some((command.request_id, counter, reason.clone())));
                    }
                    // Land/Abort/RTL are obeyed even when the disk fails: refusing them is
                    // worse than a replay window after a restart.
                    tracing::error!(request_id = command.request_id, %reason, "safety command obeyed without persisting its counter");
                }
                ch.checker.commit(counter);
                if !recent.contains(&command.request_id) {
                    recent.push_back(command.request_id);
                    if recent.len() > 128 {
                        recent.pop_front();
                    }
                }
                (Some((counter, command)), None)
            }
        },
        (Ok(other), _) => {
            st.undecodable.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(kind = ?other.kind(), "not a command on a command key; dropped");
            (None, None)
        }
        (Err(e), _) => {
            let n = st.undecodable.fetch_add(1, Ordering::Relaxed) + 1;
            if n <= 5 || n.is_multiple_of(100) {
                tracing::warn!(errors = n, "undecodable command payload dropped: {e}");
            }
            (None, None)
        }
    }
}
