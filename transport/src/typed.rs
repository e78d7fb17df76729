//! Typed publishers and subscribers: protocol messages in, protocol messages out.

use std::marker::PhantomData;
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use aircap_protocol::codec::{WireMessage, decode, encode};
use tokio::sync::mpsc;

use crate::endpoints::TransportError;

/// Publishes one message type on one key.
pub struct TypedPublisher<M> {
    key: String,
    publisher: zenoh::pubsub::Publisher<'static>,
    _m: PhantomData<fn(M)>,
}

impl<M: WireMessage> TypedPublisher<M> {
    pub async fn new(session: &zenoh::Session, key: String) -> Result<Self, TransportError> {
        let publisher = session
            .declare_publisher(key.clone())
            .await
            .map_err(|e| TransportError::Declare {
                key: key.clone(),
                reason: e.to_string(),
            })?;
        Ok(TypedPublisher {
            key,
            publisher,
            _m: PhantomData,
        })
    }

    /// A publisher whose puts wait when a link's queue is full instead of dropping
    /// (`CongestionControl::Block`, also on the routers it passes): for data that must not
    /// be lost, such as the lockstep hil's camera frames (the world then waits).
    pub async fn new_blocking(session: &zenoh::Session, key: String) -> Result<Self, TransportError> {
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .await
            .map_err(|e| TransportError::Declare {
                key: key.clone(),
                reason: e.to_string(),
            })?;
        Ok(TypedPublisher {
            key,
            publisher,
            _m: PhantomData,
        })
    }

    pub fn key(&self) -> &str {
        &self.key
    }

    /// Encode (refusing invalid content) and publish.
    pub async fn put(&self, msg: &M) -> Result<(), TransportError> {
        let bytes = encode(msg)?;
        self.publisher.put(bytes).await.map_err(|e| TransportError::Publish {
            key: self.key.clone(),
            reason: e.to_string(),
        })
    }
}

/// A decoded message and the concrete key it arrived on.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<M> {
    pub key: String,
    pub msg: M,
}

/// Counters of a subscriber (shared with its Zenoh callback).
#[derive(Debug, Default)]
pub struct SubscriberStats {
    pub received: AtomicU64,
    pub decode_errors: AtomicU64,
    pub dropped_queue_full: AtomicU64,
    pub last_error: Mutex<Option<String>>,
}

/// Subscribes to a key expression and yields decoded messages. Payloads that do not decode
/// as `M` (foreign, corrupt, other version) are counted and logged, never returned.
pub struct TypedSubscriber<M> {
    rx: mpsc::Receiver<Received<M>>,
    stats: Arc<SubscriberStats>,
    key_expr: String,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl<M: WireMessage + Send + 'static> TypedSubscriber<M> {
    /// Queue of 1024; when the consumer falls behind, new messages are dropped and counted.
    pub async fn new(session: &zenoh::Session, key_expr: String) -> Result<Self, TransportError> {
        Self::with_capacity(session, key_expr, 1024).await
    }

    pub async fn with_capacity(
        session: &zenoh::Session,
        key_expr: String,
        capacity: usize,
    ) -> Result<Self, TransportError> {
        let (tx, rx) = mpsc::channel(capacity.max(1));
        let stats = Arc::new(SubscriberStats::default());
        let cb_stats = stats.clone();
        let subscriber = session
            .declare_subscriber(key_expr.clone())
            .callback(move |sample: zenoh::sample::Sample| {
                let key = sample.key_expr().as_str().to_string();
                let bytes = sample.payload().to_bytes();
                match decode::<M>(&bytes) {
                    Ok(msg) => {
                        cb_stats.received.fetch_add(1, Ordering::Relaxed);
                        if tx.try_send(Received { key, msg }).is_err() {
                            cb_stats.dropped_queue_full.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    Err(e) => {
                        let n = cb_stats.decode_errors.fetch_add(1, Ordering::Relaxed) + 1;
                        // Log the first few and then every 100th, so a flood cannot drown the log.
                        if n <= 5 || n % 100 == 0 {
                            tracing::warn!(key = %key, errors = n, "dropping undecodable payload: {e}");
                        }
                        if let Ok(mut last) = cb_stats.last_error.lock() {
                            *last = Some(format!("{key}: {e}"));
                        }
                    }
                }
            })
            .await
            .map_err(|e| TransportError::Declare {
                key: key_expr.clone(),
                reason: e.to_string(),
            })?;
        Ok(TypedSubscriber {
            rx,
            stats,
            key_expr,
            _subscriber: subscriber,
        })
    }

    pub fn key_expr(&self) -> &str {
        &self.key_expr
    }

    /// Next decoded message; `None` once the session is closed.
    pub async fn recv(&mut self) -> Option<Received<M>> {
        self.rx.recv().await
    }

    /// A decoded message if one is waiting.
    pub fn try_recv(&mut self) -> Option<Received<M>> {
        self.rx.try_recv().ok()
    }

    /// Drain the queue and return only the newest message (e.g. camera frames: never lag).
    /// Returns the message and how many older ones were skipped.
    pub fn try_recv_latest(&mut self) -> Option<(Received<M>, usize)> {
        let mut latest = self.rx.try_recv().ok()?;
        let mut skipped = 0;
        while let Ok(m) = self.rx.try_recv() {
            latest = m;
            skipped += 1;
        }
        Some((latest, skipped))
    }

    pub fn stats(&self) -> &SubscriberStats {
        &self.stats
    }

    pub fn decode_errors(&self) -> u64 {
        self.stats.decode_errors.load(Ordering::Relaxed)
    }

    pub fn received(&self) -> u64 {
        self.stats.received.load(Ordering::Relaxed)
    }
}
