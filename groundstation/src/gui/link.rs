//! The thin Zenoh shell: one background thread with a small tokio runtime that subscribes to
//! the fleet's topics (the same keys and messages the `aircap-gcs` CLI and the companions
//! use), hands decoded messages to the GUI thread, publishes the operator's commands and the
//! ground station's heartbeat. The GUI thread never blocks on the network.

use std::collections::HashMap;
use std::sync::mpsc as std_mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aircap_protocol::codec::WireMessage;
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{
    CameraCalibration, CommandAck, CommandTarget, Heartbeat, NodeRole, OperatorCommand, PersonDetections,
    PersonEstimate, PlannedTrajectory, Thumbnail, VehicleState,
};
use aircap_transport::{TypedPublisher, TypedSubscriber, ZenohEndpoints, open_session};
use tokio::sync::mpsc;

use super::model::Incoming;
use crate::operator::client::wall_now;

/// What the link thread reports about itself.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkStatus {
    Connecting,
    Up,
    Failed(String),
}

/// Handle held by the GUI thread; dropping it closes the session.
pub struct Link {
    incoming: std_mpsc::Receiver<Incoming>,
    commands: mpsc::UnboundedSender<OperatorCommand>,
    status: Arc<Mutex<LinkStatus>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Called after each message so that the window repaints (egui's `request_repaint`).
pub type Wake = Arc<dyn Fn() + Send + Sync>;

impl Link {
    /// Start the link thread. `wake` is called whenever a message arrives.
    pub fn start(endpoints: ZenohEndpoints, keys: FleetKeys, wake: Wake) -> anyhow::Result<Link> {
        endpoints.validate()?;
        let (in_tx, in_rx) = std_mpsc::channel();
        let (cmd_tx, cmd_rx) = mpsc::unbounded_channel();
        let status = Arc::new(Mutex::new(LinkStatus::Connecting));
        let st = status.clone();
        let thread = std::thread::Builder::new().name("gui-zenoh".into()).spawn(move || {
            let rt = match tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
            {
                Ok(rt) => rt,
                Err(e) => {
                    set(&st, LinkStatus::Failed(format!("starting the runtime: {e}")));
                    return;
                }
            };
            if let Err(e) = rt.block_on(run(endpoints, keys, in_tx, cmd_rx, wake, st.clone())) {
                set(&st, LinkStatus::Failed(format!("{e:#}")));
            }
        })?;
        Ok(Link {
            incoming: in_rx,
            commands: cmd_tx,
            status,
            thread: Some(thread),
        })
    }

    /// Messages received since the last call.
    pub fn drain(&self) -> Vec<Incoming> {
        self.incoming.try_iter().collect()
    }

    /// Publish a command (on the MAV's or the broadcast key, by its target).
    pub fn send(&self, cmd: OperatorCommand) {
        if self.commands.send(cmd).is_err() {
            tracing::warn!("link thread gone: command not sent");
        }
    }

    pub fn status(&self) -> LinkStatus {
        self.status
            .lock()
            .map(|s| s.clone())
            .unwrap_or(LinkStatus::Failed("status poisoned".into()))
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        // Closing the command channel ends the link loop, which closes the session.
        let (tx, _) = mpsc::unbounded_channel();
        drop(std::mem::replace(&mut self.commands, tx));
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn set(s: &Mutex<LinkStatus>, v: LinkStatus) {
    if let Ok(mut g) = s.lock() {
        *g = v;
    }
}

/// Forward one topic from every MAV node into the GUI channel.
async fn forward<M: WireMessage + Send + 'static>(
    session: &zenoh::Session,
    keys: &FleetKeys,
    topic: Topic,
    capacity: usize,
    wrap: fn(M) -> Incoming,
    tx: std_mpsc::Sender<Incoming>,
    wake: Wake,
) -> anyhow::Result<()> {
    let mut sub = TypedSubscriber::<M>::with_capacity(session, keys.every_node(topic), capacity).await?;
    let keys = keys.clone();
    tokio::spawn(async move {
        while let Some(r) = sub.recv().await {
            // Only MAV nodes: `gcs` and `hil` publish on some of the same topics.
            if !matches!(keys.parse(&r.key), Some((Node::Mav(_), _))) {
                continue;
            }
            if tx.send(wrap(r.msg)).is_err() {
                break;
            }
            wake();
        }
    });
    Ok(())
}

async fn run(
    endpoints: ZenohEndpoints,
    keys: FleetKeys,
    tx: std_mpsc::Sender<Incoming>,
    mut commands: mpsc::UnboundedReceiver<OperatorCommand>,
    wake: Wake,
    status: Arc<Mutex<LinkStatus>>,
) -> anyhow::Result<()> {
    let session = open_session(&endpoints).await?;
    let s = &session;
    forward::<VehicleState>(s, &keys, Topic::State, 1024, Incoming::State, tx.clone(), wake.clone()).await?;
    forward::<Heartbeat>(
        s,
        &keys,
        Topic::Heartbeat,
        256,
        Incoming::Heartbeat,
        tx.clone(),
        wake.clone(),
    )
    .await?;
    forward::<PersonEstimate>(
        s,
        &keys,
        Topic::Estimate,
        1024,
        Incoming::Estimate,
        tx.clone(),
        wake.clone(),
    )
    .await?;
    forward::<PlannedTrajectory>(s, &keys, Topic::Plan, 256, Incoming::Plan, tx.clone(), wake.clone()).await?;
    forward::<PersonDetections>(
        s,
        &keys,
        Topic::Detections,
        1024,
        Incoming::Detections,
        tx.clone(),
        wake.clone(),
    )
    .await?;
    forward::<CommandAck>(s, &keys, Topic::Ack, 1024, Incoming::Ack, tx.clone(), wake.clone()).await?;
    forward::<CameraCalibration>(
        s,
        &keys,
        Topic::Calibration,
        64,
        Incoming::Calibration,
        tx.clone(),
        wake.clone(),
    )
    .await?;
    // Thumbnails are the only large messages: a short queue, never a backlog.
    forward::<Thumbnail>(
        s,
        &keys,
        Topic::Thumbnail,
        8,
        Incoming::Thumbnail,
        tx.clone(),
        wake.clone(),
    )
    .await?;

    let hb = TypedPublisher::<Heartbeat>::new(s, keys.key(Node::GroundStation, Topic::Heartbeat)).await?;
    let mut cmd_pubs: HashMap<String, TypedPublisher<OperatorCommand>> = HashMap::new();
    set(&status, LinkStatus::Up);
    let started = Instant::now();
    let mut beat = tokio::time::interval(Duration::from_secs(1));
    loop {
        tokio::select! {
            c = commands.recv() => {
                let Some(cmd) = c else { break };
                let key = match cmd.target {
                    CommandTarget::AllMavs => keys.key(Node::AllMavs, Topic::Cmd),
                    CommandTarget::Mav(m) => keys.mav(m, Topic::Cmd),
                };
                if !cmd_pubs.contains_key(&key) {
                    cmd_pubs.insert(key.clone(), TypedPublisher::new(s, key.clone()).await?);
                }
                if let Some(p) = cmd_pubs.get(&key)
                    && let Err(e) = p.put(&cmd).await
                {
                    tracing::warn!(%e, "command not published");
                }
            }
            _ = beat.tick() => {
                // Companions count the ground station as present while its heartbeats arrive.
                let msg = Heartbeat {
                    node: "gcs".into(),
                    role: NodeRole::GroundStation,
                    mav: None,
                    stamp: wall_now(),
                    uptime_s: started.elapsed().as_secs_f64(),
                    mission: None,
                    recording: false,
                    alerts: vec![],
                    recorder: None,
                    health: None,
                };
                if let Err(e) = hb.put(&msg).await {
                    tracing::debug!(%e, "gcs heartbeat not sent");
                }
            }
        }
    }
    drop(cmd_pubs);
    drop(hb);
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    Ok(())
}
