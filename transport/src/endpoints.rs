//! Zenoh session configuration.
//!
//! Zenoh's default config scouts by multicast and listens on every interface. We never use
//! it: every session is built from [`ZenohEndpoints`], which names its listen and connect
//! endpoints and keeps scouting off unless explicitly enabled (field deployments only).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("invalid Zenoh endpoint {endpoint:?}: {reason}")]
    BadEndpoint { endpoint: String, reason: String },
    #[error("building the Zenoh config ({key}): {reason}")]
    Config { key: String, reason: String },
    #[error("opening the Zenoh session: {0}")]
    Open(String),
    #[error("declaring on key {key:?}: {reason}")]
    Declare { key: String, reason: String },
    #[error("publishing on {key:?}: {reason}")]
    Publish { key: String, reason: String },
    #[error(transparent)]
    Encode(#[from] aircap_protocol::EncodeError),
}

/// Zenoh's node role. AirCap nodes are routers by default: Zenoh peers do not forward for
/// each other, so a fleet whose nodes are not fully meshed (MAVs out of each other's radio
/// range, a hub on the ground) would silently lose messages; routers relay over any
/// connected graph. Clients (e.g. a laptop tool) attach to one router.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SessionMode {
    Peer,
    Client,
    #[default]
    Router,
}

/// Where a node listens and whom it connects to.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohEndpoints {
    #[serde(default)]
    pub mode: SessionMode,
    /// e.g. `tcp/127.0.0.1:7447`
    #[serde(default)]
    pub listen: Vec<String>,
    #[serde(default)]
    pub connect: Vec<String>,
    /// Multicast scouting (UDP 224.0.0.224). Off unless a field config turns it on.
    #[serde(default)]
    pub multicast_scouting: bool,
    /// Gossip scouting (peers tell each other about peers). Off unless turned on.
    #[serde(default)]
    pub gossip: bool,
    /// The interface multicast scouting runs on (e.g. `mesh0`); required when it is on, so
    /// that scouting never spills onto every interface of the machine.
    #[serde(default)]
    pub multicast_interface: Option<String>,
    /// Mutual TLS with the fleet CA (`tls/` endpoints); docs/security.md.
    #[serde(default)]
    pub tls: Option<TlsFiles>,
    /// Zenoh access control bound to certificate names (needs `tls`); see [`crate::acl`].
    #[serde(default)]
    pub access_control: Option<AccessControl>,
    /// Allow plain (non-TLS) endpoints on non-loopback addresses. Off: such a config is
    /// refused, so the field network never carries unauthenticated fleet traffic by mistake.
    #[serde(default)]
    pub insecure_allow_plain: bool,
}

/// This member's TLS files (what `aircap-gcs certs` writes).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsFiles {
    /// The fleet CA's certificate (`ca.pem`): only members it signed are accepted.
    pub ca_certificate: PathBuf,
    /// This member's certificate (`<cn>.pem`) and private key (`<cn>.key`, mode 0600), used
    /// both when listening and when connecting.
    pub certificate: PathBuf,
    pub private_key: PathBuf,
    /// Check that a listener's certificate names the host connected to. Off by default: fleet
    /// addresses change in the field and identity is the CA-signed common name, which the
    /// access control checks.
    #[serde(default)]
    pub verify_name_on_connect: bool,
}

/// The fleet ACL ([`crate::acl::access_control`]) for these MAV ids.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccessControl {
    pub fleet: String,
    pub mav_ids: Vec<u16>,
    /// Current certificate generation per re-issued member (`{ mav2 = 2 }`): older
    /// certificates of that member are refused everything (revocation, [`crate::certs`]).
    #[serde(default)]
    pub generations: crate::certs::Generations,
}

impl ZenohEndpoints {
    /// A router on loopback: listens on `127.0.0.1:listen_port` (0 = do not listen) and
    /// connects to the given loopback ports. Scouting and gossip off.
    pub fn loopback(listen_port: u16, connect_ports: &[u16]) -> Self {
        ZenohEndpoints {
            mode: SessionMode::Router,
            listen: if listen_port == 0 {
                vec![]
            } else {
                vec![format!("tcp/127.0.0.1:{listen_port}")]
            },
            connect: connect_ports.iter().map(|p| format!("tcp/127.0.0.1:{p}")).collect(),
            multicast_scouting: false,
            gossip: false,
            multicast_interface: None,
            tls: None,
            access_control: None,
            insecure_allow_plain: false,
        }
    }

    /// Like [`ZenohEndpoints::loopback`] over mutual TLS (`tls/127.0.0.1:PORT`), optionally
    /// enforcing the fleet ACL.
    pub fn loopback_tls(listen_port: u16, connect_ports: &[u16], tls: TlsFiles, acl: Option<AccessControl>) -> Self {
        let mut e = Self::loopback(listen_port, connect_ports);
        for ep in e.listen.iter_mut().chain(e.connect.iter_mut()) {
            *ep = ep.replacen("tcp/", "tls/", 1);
        }
        e.tls = Some(tls);
        e.access_control = acl;
        e
    }

    /// What makes this config unsafe on a field network (for `--check-config`); empty when
    /// it is loopback-only or TLS with access control.
    pub fn security_warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if self.is_loopback_only() {
            return w;
        }
        if self.tls.is_none() {
            w.push("zenoh: no TLS: anyone on the network can join, read every feed and publish as any member".into());
        }
        if self.access_control.is_none() {
            w.push("zenoh: no access_control: any member can publish commands and other members' state".into());
        }
        for e in self.listen.iter().chain(&self.connect) {
            if !e.starts_with("tls/") && !is_loopback_endpoint(e) {
                w.push(format!("zenoh: endpoint {e} is not TLS"));
            }
        }
        if self.multicast_scouting {
            w.push(format!(
                "zenoh: multicast scouting is on (interface {}): the node announces itself on that network",
                self.multicast_interface.as_deref().unwrap_or("?")
            ));
        }
        if self.gossip {
            w.push("zenoh: gossip scouting is on".into());
        }
        w
    }

    /// Checks each endpoint's shape (`proto/host:port`, proto one of tcp, udp, tls, quic).
    pub fn validate(&self) -> Result<(), TransportError> {
        for e in self.listen.iter().chain(&self.connect) {
            let bad = |reason: &str| TransportError::BadEndpoint {
                endpoint: e.clone(),
                reason: reason.into(),
            };
            let (proto, addr) = e.split_once('/').ok_or_else(|| bad("expected proto/host:port"))?;
            if !["tcp", "udp", "tls", "quic"].contains(&proto) {
                return Err(bad("protocol must be tcp, udp, tls or quic"));
            }
            let addr = addr.split(['?', '#']).next().unwrap_or(addr);
            let (host, port) = addr.rsplit_once(':').ok_or_else(|| bad("missing :port"))?;
            if host.is_empty() {
                return Err(bad("missing host"));
            }
            port.parse::<u16>().map_err(|_| bad("port is not a number 0–65535"))?;
        }
        if self.multicast_scouting
            && self
                .multicast_interface
                .as_deref()
                .is_none_or(|i| i.is_empty() || i == "auto")
        {
            return Err(TransportError::Config {
                key: "multicast_interface".into(),
                reason: "multicast scouting needs a named interface (e.g. \"mesh0\"), never all of them".into(),
            });
        }
        if !self.insecure_allow_plain {
            for e in self.listen.iter().chain(&self.connect) {
                if !e.starts_with("tls/") && !is_loopback_endpoint(e) {
                    return Err(TransportError::BadEndpoint {
                        endpoint: e.clone(),
                        reason: "plain (non-TLS) endpoint off loopback: configure [zenoh.tls] and use tls/, or set insecure_allow_plain = true".into(),
                    });
                }
            }
        }
        if self.listen.iter().chain(&self.connect).any(|e| e.starts_with("tls/")) && self.tls.is_none() {
            return Err(TransportError::Config {
                key: "tls".into(),
                reason: "tls/ endpoints need [zenoh.tls] (ca_certificate, certificate, private_key)".into(),
            });
        }
        if self.access_control.is_some() && self.tls.is_none() {
            return Err(TransportError::Config {
                key: "access_control".into(),
                reason: "access control binds to certificate names: it needs [zenoh.tls]".into(),
            });
        }
        if let Some(a) = &self.access_control
            && let Some(bad) = a.generations.keys().find(|k| crate::certs::Member::parse(k).is_none())
        {
            return Err(TransportError::Config {
                key: "access_control.generations".into(),
                reason: format!("{bad:?} is not a member (mav<N>, gcs, hil, router)"),
            });
        }
        if self.listen.is_empty() && self.connect.is_empty() && !self.multicast_scouting {
            return Err(TransportError::BadEndpoint {
                endpoint: String::new(),
                reason: "no listen or connect endpoint and scouting is off: this node could reach no one".into(),
            });
        }
        Ok(())
    }

    /// Whether every endpoint is on the loopback interface and nothing scouts.
    pub fn is_loopback_only(&self) -> bool {
        !self.multicast_scouting && self.listen.iter().chain(&self.connect).all(|e| is_loopback_endpoint(e))
    }

    /// The Zenoh config for these endpoints.
    pub fn to_config(&self) -> Result<zenoh::Config, TransportError> {
        self.validate()?;
        let mut c = zenoh::Config::default();
        let mode = match self.mode {
            SessionMode::Peer => "peer",
            SessionMode::Client => "client",
            SessionMode::Router => "router",
        };
        let json = |v: &dyn erased::ToJson| v.to_json();
        let set = |c: &mut zenoh::Config, key: &str, value: String| {
            c.insert_json5(key, &value).map_err(|e| TransportError::Config {
                key: key.into(),
                reason: e.to_string(),
            })
        };
        set(&mut c, "mode", json(&mode.to_string()))?;
        set(&mut c, "listen/endpoints", json(&self.listen))?;
        set(&mut c, "connect/endpoints", json(&self.connect))?;
        set(&mut c, "scouting/multicast/enabled", json(&self.multicast_scouting))?;
        set(&mut c, "scouting/gossip/enabled", json(&self.gossip))?;
        if let Some(i) = &self.multicast_interface {
            set(&mut c, "scouting/multicast/interface", json(i))?;
        }
        if let Some(t) = &self.tls {
            for (p, what) in [
                (&t.ca_certificate, "ca_certificate"),
                (&t.certificate, "certificate"),
                (&t.private_key, "private_key"),
            ] {
                if !p.is_file() {
                    return Err(TransportError::Config {
                        key: format!("tls.{what}"),
                        reason: format!("{} is not a readable file", p.display()),
                    });
                }
            }
            let path = |p: &PathBuf| json(&p.display().to_string());
            set(
                &mut c,
                "transport/link/tls/root_ca_certificate",
                path(&t.ca_certificate),
            )?;
            set(&mut c, "transport/link/tls/listen_certificate", path(&t.certificate))?;
            set(&mut c, "transport/link/tls/listen_private_key", path(&t.private_key))?;
            set(&mut c, "transport/link/tls/connect_certificate", path(&t.certificate))?;
            set(&mut c, "transport/link/tls/connect_private_key", path(&t.private_key))?;
            set(&mut c, "transport/link/tls/enable_mtls", json(&true))?;
            set(
                &mut c,
                "transport/link/tls/verify_name_on_connect",
                json(&t.verify_name_on_connect),
            )?;
        }
        if let Some(a) = &self.access_control {
            let keys = aircap_protocol::keys::FleetKeys::new(&a.fleet).map_err(|e| TransportError::Config {
                key: "access_control.fleet".into(),
                reason: e.to_string(),
            })?;
            let mavs: Vec<_> = a.mav_ids.iter().map(|m| aircap_protocol::MavId(*m)).collect();
            set(
                &mut c,
                "access_control",
                crate::acl::access_control(&keys, &mavs, &a.generations).to_string(),
            )?;
        }
        Ok(c)
    }
}

/// Whether an endpoint's host is the loopback interface.
pub fn is_loopback_endpoint(e: &str) -> bool {
    let host = e.split_once('/').map(|(_, a)| a).unwrap_or("");
    host.starts_with("127.") || host.starts_with("[::1]") || host.starts_with("localhost:")
}

mod erased {
    pub trait ToJson {
        fn to_json(&self) -> String;
    }
    impl<T: serde::Serialize> ToJson for T {
        fn to_json(&self) -> String {
            serde_json::to_string(self).unwrap_or_else(|_| "null".into())
        }
    }
}

/// Open a session for these endpoints.
pub async fn open_session(endpoints: &ZenohEndpoints) -> Result<zenoh::Session, TransportError> {
    let config = endpoints.to_config()?;
    zenoh::open(config)
        .await
        .map_err(|e| TransportError::Open(e.to_string()))
}

/// A TCP port on 127.0.0.1 that was free a moment ago (for tests and local demos).
pub fn free_loopback_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or(17447)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_endpoints_are_loopback_and_valid() {
        let e = ZenohEndpoints::loopback(7447, &[7448, 7449]);
        e.validate().unwrap();
        assert!(e.is_loopback_only());
        assert_eq!(e.connect, vec!["tcp/127.0.0.1:7448", "tcp/127.0.0.1:7449"]);
        assert!(e.to_config().is_ok());
    }

    #[test]
    fn bad_endpoints_are_named() {
        for bad in [
            "127.0.0.1:7447",
            "http/1.2.3.4:80",
            "tcp/127.0.0.1",
            "tcp/:7447",
            "tcp/127.0.0.1:99999",
        ] {
            let e = ZenohEndpoints {
                listen: vec![bad.into()],
                ..ZenohEndpoints::loopback(0, &[])
            };
            let err = e.validate().unwrap_err().to_string();
            assert!(err.contains(bad), "{err}");
        }
        let lonely = ZenohEndpoints::loopback(0, &[]);
        assert!(lonely.validate().is_err());
        let tls = TlsFiles {
            ca_certificate: "ca.pem".into(),
            certificate: "mav1.pem".into(),
            private_key: "mav1.key".into(),
            verify_name_on_connect: true,
        };
        let acl = AccessControl {
            fleet: "f".into(),
            mav_ids: vec![1],
            generations: [("drone7".to_string(), 2)].into(),
        };
        let e = ZenohEndpoints::loopback_tls(7447, &[], tls, Some(acl))
            .validate()
            .unwrap_err()
            .to_string();
        assert!(e.contains("access_control.generations") && e.contains("drone7"), "{e}");
        let field = ZenohEndpoints {
            listen: vec!["tcp/0.0.0.0:7447".into()],
            ..ZenohEndpoints::loopback(0, &[])
        };
        assert!(!field.is_loopback_only());
        let e = field.validate().unwrap_err().to_string();
        assert!(e.contains("0.0.0.0") && e.contains("TLS"), "{e}");
        assert!(!field.security_warnings().is_empty());
        let opted = ZenohEndpoints {
            insecure_allow_plain: true,
            ..field
        };
        opted.validate().unwrap();
        assert!(opted.security_warnings().iter().any(|w| w.contains("no TLS")));
        let scouting_everywhere = ZenohEndpoints {
            multicast_scouting: true,
            ..ZenohEndpoints::loopback(7447, &[])
        };
        assert!(
            scouting_everywhere
                .validate()
                .unwrap_err()
                .to_string()
                .contains("named interface")
        );
        let scouting_named = ZenohEndpoints {
            multicast_interface: Some("mesh0".into()),
            ..scouting_everywhere
        };
        scouting_named.validate().unwrap();
        let tls_without_files = ZenohEndpoints {
            listen: vec!["tls/10.0.0.1:7447".into()],
            ..ZenohEndpoints::loopback(0, &[])
        };
        assert!(
            tls_without_files
                .validate()
                .unwrap_err()
                .to_string()
                .contains("[zenoh.tls]")
        );
    }

    #[test]
    fn toml_defaults_keep_scouting_off() {
        #[derive(serde::Deserialize)]
        struct W {
            zenoh: ZenohEndpoints,
        }
        let w: W = toml_like(r#"{"zenoh": {"listen": ["tcp/127.0.0.1:7447"]}}"#);
        assert!(!w.zenoh.multicast_scouting && !w.zenoh.gossip);
        assert_eq!(w.zenoh.mode, SessionMode::Router);
    }

    fn toml_like<T: serde::de::DeserializeOwned>(json: &str) -> T {
        serde_json::from_str(json).unwrap()
    }
}
