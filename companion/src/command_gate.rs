//! The command receive path's shell: subscribes to this MAV's and the broadcast command keys,
//! verifies and sorts each payload in the callback ([`crate::command_intake`]: forgeries
//! dropped unanswered, genuine Land/Abort/RTL lossless and first, ordinary traffic
//! rate-limited per source and shed under a flood), checks each command again
//! ([`crate::command_auth`]), persists the replay counter, forwards accepted commands to the
//! daemon and answers refusals (never a bad signature) with a `Rejected` ack. The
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
use crate::command_intake::{Channel, Intake, Item, Pushed, SAFETY_CAPACITY};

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

    fn remember(&self, request_id: u64, counter: u64) {
        let mut c = lock(&self.inner.counters);
        c.push_back((request_id, counter));
        while c.len() > 256 {
            c.pop_front();
        }
    }

    /// Publish an ack (signed over the counter of the command it answers, when known).
    pub async fn put(&self, ack: &CommandAck) -> Result<(), TransportError> {
        match &self.inner.sink {
            AckSink::Plain(p) => p.put(ack).await,
            AckSink::Signed { publisher, key, fleet } => {
                let counter = lock(&self.inner.counters)
                    .iter()
                    .rev()
                    .find(|(r, _)| *r == ack.request_id)
                    .map_or(0, |(_, c)| *c);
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
    /// Not signed by the ground station's key: dropped in the callback, never answered.
    pub forged: AtomicU64,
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
    // The callback decodes and sorts (safety lane / ordinary lane, per-source rate limit);
    // the task below checks signatures in that order. No bounded channel in between.
    let intake = Arc::new(Mutex::new(Intake::new(checked.as_ref().map(|c| c.checker.clone()))));
    let wake = Arc::new(tokio::sync::Notify::new());
    let started = std::time::Instant::now();
    let mut subscribers = Vec::new();
    for (key, channel) in [
        (keys.mav(mav, Topic::Cmd), Channel::ThisMav),
        (keys.key(Node::AllMavs, Topic::Cmd), Channel::Broadcast),
    ] {
        let (intake, wake, st) = (intake.clone(), wake.clone(), stats.clone());
        let s = session
            .declare_subscriber(key.clone())
            .callback(move |sample: zenoh::sample::Sample| {
                let message = decode_any(&sample.payload().to_bytes());
                let now_s = started.elapsed().as_secs_f64();
                match lock(&intake).push(channel, message, now_s, wall_now()) {
                    Pushed::Safety | Pushed::Ordinary => {}
                    Pushed::Duplicate | Pushed::NotForUs => return,
                    Pushed::Forged => {
                        let n = st.forged.fetch_add(1, Ordering::Relaxed) + 1;
                        if n <= 5 || n.is_multiple_of(1000) {
                            tracing::warn!(forged = n, "command not signed by the ground station key: dropped unanswered");
                        }
                        return;
                    }
                    Pushed::ShedRate | Pushed::ShedFull => {
                        let n = st.shed.fetch_add(1, Ordering::Relaxed) + 1;
                        if n == 1 || n.is_multiple_of(1000) {
                            tracing::warn!(shed = n, "command flood: ordinary traffic shed before the checks");
                        }
                    }
                    Pushed::SafetyOverflow => {
                        tracing::error!("safety-command lane over {SAFETY_CAPACITY} (unsigned commands allowed: a flood?): oldest dropped")
                    }
                }
                wake.notify_one();
            })
            .await
            .map_err(|e| TransportError::Declare {
                key,
                reason: e.to_string(),
            })?;
        subscribers.push(s);
    }
    let st = stats.clone();
    tokio::spawn(async move {
        let _subscribers = subscribers;
        // Request ids accepted recently: a replay of one is dropped without an ack, so a
        // captured copy cannot turn the operator's "accepted" into "rejected".
        let mut recent: VecDeque<u64> = VecDeque::new();
        loop {
            let next = lock(&intake).pop();
            let Some(Item { message, .. }) = next else {
                wake.notified().await;
                continue;
            };
            let reject = |request_id: u64, counter: u64, reason: Rejection| {
                st.rejected.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(request_id, counter, %reason, "operator command refused");
                // The refusal is signed over the counter it answers, like any ack.
                acks.remember(request_id, counter);
                CommandAck {
                    request_id,
                    mav,
                    stamp: wall_now(),
                    result: AckResult::Rejected {
                        reason: reason.to_string(),
                    },
                }
            };
            let (verdict, ack) = match (message, checked.as_mut()) {
                (Ok(AnyMessage::OperatorCommand(c)), None) => (Some(c), None),
                (Ok(AnyMessage::SignedCommand(s)), None) => (Some(s.command), None),
                (Ok(AnyMessage::OperatorCommand(c)), Some(_)) => {
                    let for_us = aircap_protocol::auth::addresses(c.target, mav);
                    (None, for_us.then(|| reject(c.request_id, 0, Rejection::Unsigned)))
                }
                (Ok(AnyMessage::SignedCommand(s)), Some(ch)) => match ch.checker.check(&s, wall_now()) {
                    Verdict::NotForUs => (None, None),
                    Verdict::Reject { request_id, .. } if recent.contains(&request_id) => {
                        tracing::warn!(request_id, counter = s.counter, "replay of an accepted command dropped");
                        st.rejected.fetch_add(1, Ordering::Relaxed);
                        (None, None)
                    }
                    // Never answered: a refusal signed by this MAV over a forger's (request,
                    // counter) could be believed by the ground station (review s3). The
                    // intake drops these already; this is the second line.
                    Verdict::Reject {
                        reason: Rejection::BadSignature { .. },
                        ..
                    } => {
                        st.forged.fetch_add(1, Ordering::Relaxed);
                        (None, None)
                    }
                    Verdict::Reject {
                        request_id,
                        counter,
                        reason,
                    } => (None, Some(reject(request_id, counter, reason))),
                    Verdict::Accept { command, counter } => match persist(&ch.counter_file, counter) {
                        Ok(()) => {
                            ch.checker.commit(counter);
                            lock(&intake).commit(counter);
                            acks.remember(command.request_id, counter);
                            recent.push_back(command.request_id);
                            if recent.len() > 128 {
                                recent.pop_front();
                            }
                            (Some(command), None)
                        }
                        Err(reason) => (None, Some(reject(command.request_id, counter, reason))),
                    },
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
            };
            if let Some(ack) = ack
                && let Err(e) = acks.put(&ack).await
            {
                tracing::warn!(%e, "refusal ack not published");
            }
            if let Some(cmd) = verdict {
                st.accepted.fetch_add(1, Ordering::Relaxed);
                deliver(cmd);
            }
        }
    });
    Ok(stats)
}
