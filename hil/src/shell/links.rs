//! MAVLink UDP links, one per MAV, with the `mavlink` crate's async connection: a receive task
//! forwards decoded messages to the simulation loop, a send task writes what the loop produces.

use std::sync::Arc;

use ::mavlink::dialects::ardupilotmega::MavMessage;
use ::mavlink::{AsyncMavConnection, MavHeader, MavlinkVersion};
use aircap_hil::mavlink::AUTOPILOT_COMPONENT;
use aircap_hil::mavlink::signing::LinkSigning;
use anyhow::Context;
use tokio::sync::mpsc;

/// A message received on link `index`.
pub struct Inbound {
    pub index: usize,
    pub msg: MavMessage,
}

pub struct LinkHandle {
    pub endpoint: String,
    pub tx: mpsc::Sender<MavMessage>,
}

/// Opens `endpoint` and spawns its receive and send tasks.
pub async fn open_link(
    index: usize,
    system_id: u8,
    endpoint: &str,
    inbound: mpsc::Sender<Inbound>,
    signing_key: Option<[u8; 32]>,
) -> anyhow::Result<LinkHandle> {
    let mut conn = ::mavlink::connect_async::<MavMessage>(endpoint)
        .await
        .with_context(|| format!("opening MAVLink endpoint {endpoint}"))?;
    conn.set_protocol_version(MavlinkVersion::V2);
    // Accept MAVLink 1 from old clients too, like ArduPilot.
    conn.set_allow_recv_any_version(true);
    let conn = Arc::new(conn);
    // Signing (docs/security.md): verified on raw frames so refusals can be counted.
    let signing = signing_key.map(|k| Arc::new(std::sync::Mutex::new(LinkSigning::new(k, 0))));
    let rx_conn = conn.clone();
    let ep = endpoint.to_string();
    let rx_signing = signing.clone();
    tokio::spawn(async move {
        loop {
            if let Some(s) = &rx_signing {
                let Ok(raw) = rx_conn.recv_raw().await else { continue };
                let (msg, counters) = {
                    let mut s = s.lock().unwrap_or_else(|p| p.into_inner());
                    (s.accept(&raw), s.counters)
                };
                match msg {
                    Some((_, msg)) => {
                        if inbound.send(Inbound { index, msg }).await.is_err() {
                            break;
                        }
                    }
                    None => {
                        // The first few and then every 100th, so a flood cannot drown the log.
                        let n = counters.unsigned + counters.bad_signature + counters.undecodable;
                        if n <= 5 || n.is_multiple_of(100) {
                            tracing::warn!(link = %ep, ?counters, "MAVLink frame ignored: unsigned or bad signature");
                        }
                    }
                }
                continue;
            }
            match rx_conn.recv().await {
                Ok((_hdr, msg)) => {
                    if inbound.send(Inbound { index, msg }).await.is_err() {
                        break;
                    }
                }
                Err(e) => {
                    tracing::debug!("MAVLink receive on {ep}: {e}");
                    tokio::time::sleep(std::time::Duration::from_millis(5)).await;
                }
            }
        }
    });
    let (tx, mut rx) = mpsc::channel::<MavMessage>(4096);
    let ep = endpoint.to_string();
    tokio::spawn(async move {
        let header = MavHeader {
            system_id: system_id as _,
            component_id: AUTOPILOT_COMPONENT,
            sequence: 0,
        };
        while let Some(msg) = rx.recv().await {
            // Before anyone has talked to a udpin endpoint there is nobody to send to: skipped.
            let sent = match &signing {
                Some(s) => {
                    let raw = s.lock().unwrap_or_else(|p| p.into_inner()).sign(header, &msg);
                    conn.send_raw(&raw).await.map(|_| ())
                }
                None => conn.send(&header, &msg).await.map(|_| ()),
            };
            if let Err(e) = sent {
                tracing::debug!("MAVLink send on {ep}: {e}");
            }
        }
    });
    Ok(LinkHandle {
        endpoint: endpoint.to_string(),
        tx,
    })
}
