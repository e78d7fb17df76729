//! `aircap-gcs`: a small operator CLI.
//!
//! `aircap-gcs --fleet F --connect tcp/127.0.0.1:P cmd takeoff 8 [--mav N]` sends an
//! OperatorCommand and prints each targeted MAV's acknowledgement; `status` prints the
//! companions' heartbeats and states; `cmd goto E N U [--yaw-deg Y]` flies to a fleet-frame
//! position and holds there. The CLI is a Zenoh client: connect it to any one router (the hil
//! hub, a base station or any companion) and it reaches the whole fleet. Exit code 0 when
//! every targeted MAV acknowledged positively, 1 otherwise.
//!
//! Security (docs/security.md): `keys --dir D --mav 1 --mav 2` creates the Ed25519 key pairs
//! (`gcs`, `mav<N>`), `certs --dir D --mav 1 --mav 2 [--host IP]` the fleet CA and member
//! certificates, `acl --mav 1 --mav 2` prints the access policy. `--key-dir D` signs
//! commands with `D/gcs.key` (counter in `--counter-file`) and believes only acks signed by
//! `D/mav<N>.pub`; `--tls-dir D` connects over mutual TLS with `D/gcs.{pem,key}`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use aircap_groundstation::operator::acks::WaitFor;
use aircap_groundstation::operator::client::Operator;
use aircap_protocol::keys::FleetKeys;
use aircap_protocol::{CommandKind, MavId};
use aircap_transport::{SessionMode, ZenohEndpoints, open_session};
use clap::{Parser, Subcommand, ValueEnum};

#[derive(Parser)]
#[command(name = "aircap-gcs", about = "AirCap operator CLI")]
struct Args {
    #[arg(long)]
    fleet: String,
    /// Zenoh endpoints to connect to (e.g. tcp/127.0.0.1:7447); repeatable.
    #[arg(long)]
    connect: Vec<String>,
    /// Zenoh endpoints to listen on; repeatable.
    #[arg(long)]
    listen: Vec<String>,
    /// Sign commands with KEY_DIR/gcs.key and verify acks with KEY_DIR/mav<N>.pub.
    #[arg(long)]
    key_dir: Option<PathBuf>,
    /// The persisted command counter (default KEY_DIR/gcs.counter).
    #[arg(long)]
    counter_file: Option<PathBuf>,
    /// Mutual TLS with TLS_DIR/ca.pem and TLS_DIR/gcs.{pem,key}.
    #[arg(long)]
    tls_dir: Option<PathBuf>,
    #[command(subcommand)]
    what: What,
}

#[derive(Subcommand)]
enum What {
    /// Send a command and wait for the acknowledgements.
    Cmd {
        #[command(subcommand)]
        kind: Kind,
        /// Target MAV(s); all companions heard when omitted.
        #[arg(long, global = true)]
        mav: Vec<u16>,
        #[arg(long, global = true, default_value_t = 10.0)]
        timeout_s: f64,
        #[arg(long, global = true, value_enum, default_value_t = Wait::Accepted)]
        wait: Wait,
    },
    /// Print companions' heartbeats and states.
    Status {
        #[arg(long, default_value_t = 2.0)]
        duration_s: f64,
    },
    /// Create Ed25519 key pairs for signed commands: gcs and one per MAV (never overwrites);
    /// with `--mavlink`, also one MAVLink 2 signing key per MAV (`mavlink-mav<N>.key`, 0600).
    Keys {
        #[arg(long)]
        dir: PathBuf,
        #[arg(long)]
        mav: Vec<u16>,
        /// Also create each MAV's MAVLink signing key (companion ↔ autopilot link).
        #[arg(long)]
        mavlink: bool,
        /// Only the MAVLink keys (no Ed25519 pairs).
        #[arg(long, requires = "mavlink")]
        mavlink_only: bool,
    },
    /// Create the fleet CA (when DIR has none) and certificates for gcs, hil, router and MAVs.
    Certs {
        #[arg(long)]
        dir: PathBuf,
        #[arg(long)]
        mav: Vec<u16>,
        /// Addresses/host names the members listen on (certificate alternative names).
        #[arg(long)]
        host: Vec<String>,
        /// Revoke these members' certificates and issue the next generation (`mav2`, `gcs`…):
        /// the old pair moves to DIR/revoked/, DIR/generations.json records the generation.
        #[arg(long)]
        reissue: Vec<String>,
    },
    /// Print the Zenoh access-control policy for these MAVs (`--json`: the config section).
    Acl {
        #[arg(long)]
        mav: Vec<u16>,
        /// (With `--tls-dir D`: D/generations.json names re-issued members.)
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand, Clone)]
enum Kind {
    Takeoff {
        altitude_m: f64,
    },
    Follow,
    Hold,
    Land,
    Rtl,
    Abort,
    RecordStart {
        session: String,
    },
    RecordStop,
    /// Fly to a fleet-frame position (east, north, up in metres about the fleet origin) and hold.
    Goto {
        #[arg(allow_negative_numbers = true)]
        east_m: f64,
        #[arg(allow_negative_numbers = true)]
        north_m: f64,
        #[arg(allow_negative_numbers = true)]
        up_m: f64,
        /// Heading to face there (degrees from north, clockwise); the current one when omitted.
        #[arg(long, allow_negative_numbers = true)]
        yaw_deg: Option<f64>,
    },
}

#[derive(ValueEnum, Clone, Copy)]
enum Wait {
    Accepted,
    Completed,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("starting the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(run(args)) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("aircap-gcs: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// The offline subcommands (no Zenoh session); `None` when `what` needs the network.
fn offline(keys: &FleetKeys, what: &What, tls_dir: Option<&std::path::Path>) -> anyhow::Result<Option<bool>> {
    use aircap_transport::certs::{Member, create_fleet_ca, create_member_certificate};
    match what {
        What::Keys {
            dir,
            mav,
            mavlink,
            mavlink_only,
        } => {
            if !mavlink_only {
                let mut names = vec!["gcs".to_string()];
                names.extend(mav.iter().map(|m| format!("mav{m}")));
                for n in names {
                    let pk = aircap_transport::keyfile::generate_key_pair(dir, &n)?;
                    println!("{n}: {}/{n}.key (0600), {n}.pub {}", dir.display(), pk.fingerprint());
                }
            }
            if *mavlink {
                for m in mav {
                    let path = dir.join(format!("mavlink-mav{m}.key"));
                    aircap_transport::keyfile::generate_secret_32(&path)?;
                    println!(
                        "mav{m} MAVLink signing key: {} (0600; [autopilot.signing] key_file, and the same key in the autopilot)",
                        path.display()
                    );
                }
            }
            Ok(Some(true))
        }
        What::Certs {
            dir,
            mav,
            host,
            reissue,
        } => {
            if !reissue.is_empty() {
                use aircap_transport::certs::{read_generations, reissue_member_certificate};
                let members = reissue
                    .iter()
                    .map(|r| {
                        Member::parse(r)
                            .ok_or_else(|| anyhow::anyhow!("--reissue {r:?}: not a member (mav<N>, gcs, hil, router)"))
                    })
                    .collect::<anyhow::Result<Vec<_>>>()?;
                for m in members {
                    let (f, g) = reissue_member_certificate(dir, m, host)?;
                    println!(
                        "{}: generation {g}: {} + {} (the old pair is in {}/revoked/)",
                        m.common_name(),
                        f.certificate.display(),
                        f.private_key.display(),
                        dir.display()
                    );
                }
                let g = read_generations(dir)?;
                let line = g
                    .iter()
                    .map(|(k, v)| format!("{k} = {v}"))
                    .collect::<Vec<_>>()
                    .join(", ");
                println!(
                    "every member's [zenoh.access_control] must now say: generations = {{ {line} }} (restart them)"
                );
                return Ok(Some(true));
            }
            if !dir.join("ca.pem").exists() {
                create_fleet_ca(dir, keys.fleet())?;
                println!(
                    "fleet CA: {}/ca.pem, ca.key (0600: keep it off the field machines)",
                    dir.display()
                );
            }
            let mut members = vec![Member::GroundStation, Member::Simulator, Member::Router];
            members.extend(mav.iter().map(|m| Member::Mav(MavId(*m))));
            for m in members {
                let f = create_member_certificate(dir, m, host)?;
                println!(
                    "{}: {} + {}",
                    m.common_name(),
                    f.certificate.display(),
                    f.private_key.display()
                );
            }
            Ok(Some(true))
        }
        What::Acl { mav, json } => {
            let mavs: Vec<MavId> = mav.iter().map(|m| MavId(*m)).collect();
            let generations = match tls_dir {
                Some(d) => aircap_transport::certs::read_generations(d)?,
                None => Default::default(),
            };
            if *json {
                println!("{:#}", aircap_transport::acl::access_control(keys, &mavs, &generations));
            } else {
                print!("{}", aircap_transport::acl::describe(keys, &mavs));
            }
            Ok(Some(true))
        }
        _ => Ok(None),
    }
}

async fn run(args: Args) -> anyhow::Result<bool> {
    let keys = FleetKeys::new(&args.fleet)?;
    if let Some(done) = offline(&keys, &args.what, args.tls_dir.as_deref())? {
        return Ok(done);
    }
    // A client attached to one router (the hil hub or any companion): routers relay to the
    // whole fleet, peers would not.
    let endpoints = ZenohEndpoints {
        mode: SessionMode::Client,
        listen: args.listen,
        connect: args.connect,
        tls: args.tls_dir.as_ref().map(|d| {
            let f = aircap_transport::certs::member_files(d, aircap_transport::certs::Member::GroundStation);
            aircap_transport::TlsFiles {
                ca_certificate: f.ca_certificate,
                certificate: f.certificate,
                private_key: f.private_key,
                verify_name_on_connect: false,
            }
        }),
        ..ZenohEndpoints::loopback(0, &[])
    };
    let session = open_session(&endpoints).await?;
    // Give the connection a moment to establish routes before the first put.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut op = Operator::new(session, keys.clone()).await?;
    if let Some(dir) = &args.key_dir {
        let counter = args.counter_file.clone().unwrap_or_else(|| dir.join("gcs.counter"));
        let signer = aircap_groundstation::operator::signer::CommandSigner::load(keys.fleet(), dir, &counter)?;
        op = op.with_signer(signer);
    }
    match args.what {
        What::Status { duration_s } => {
            for l in op.status(Duration::from_secs_f64(duration_s.max(0.1))).await? {
                println!("{l}");
            }
            Ok(true)
        }
        What::Keys { .. } | What::Certs { .. } | What::Acl { .. } => Ok(true),
        What::Cmd {
            kind,
            mav,
            timeout_s,
            wait,
        } => {
            let kind = match kind {
                Kind::Takeoff { altitude_m } => CommandKind::Takeoff { altitude_m },
                Kind::Follow => CommandKind::Follow,
                Kind::Hold => CommandKind::Hold,
                Kind::Land => CommandKind::Land,
                Kind::Rtl => CommandKind::ReturnToLaunch,
                Kind::Abort => CommandKind::Abort,
                Kind::RecordStart { session } => CommandKind::RecordStart { session },
                Kind::RecordStop => CommandKind::RecordStop,
                Kind::Goto {
                    east_m,
                    north_m,
                    up_m,
                    yaw_deg,
                } => CommandKind::GoTo {
                    position_enu_m: [east_m, north_m, up_m],
                    yaw_deg,
                },
            };
            let wait = match wait {
                Wait::Accepted => WaitFor::Accepted,
                Wait::Completed => WaitFor::Completed,
            };
            let targets: Vec<MavId> = mav.into_iter().map(MavId).collect();
            let c = op
                .command(kind, &targets, wait, Duration::from_secs_f64(timeout_s.max(0.1)))
                .await?;
            for l in c.report() {
                println!("{l}");
            }
            Ok(c.all_succeeded())
        }
    }
}
