//! Listens to a simulated capture and prints each MAV's person-tracking error against the
//! simulator's ground truth (hil only: the truth topic does not exist in the field).

use std::time::Duration;

use aircap_groundstation::health_eval::{HealthEvaluator, format_health_table};
use aircap_groundstation::tracking_eval::{TrackingEvaluator, format_csv, format_formation, format_table};
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{Heartbeat, PersonEstimate, PersonTruth, Timestamp, VehicleTruth};
use aircap_transport::{TypedSubscriber, ZenohEndpoints, open_session};
use anyhow::Context;
use clap::Parser;

#[derive(Parser)]
#[command(about = "Measure each MAV's person-tracking error against hil ground truth")]
struct Args {
    #[arg(long, default_value = "default")]
    fleet: String,
    /// Zenoh endpoints to connect to (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long = "connect", required = true)]
    connect: Vec<String>,
    /// How long to listen (wall seconds; simulated seconds with `--clock sim`).
    #[arg(long, default_value_t = 30.0)]
    duration_s: f64,
    /// `sim`: `--duration-s` counts simulated time (the truth's stamps), for a lockstep hil
    /// (`aircap-hil --clock sim`) that runs slower than real time. Warm-up is always sim time.
    #[arg(long, default_value = "wall", value_parser = ["wall", "sim"])]
    clock: String,
    /// Estimates in the first seconds are ignored (filter convergence).
    #[arg(long, default_value_t = 5.0)]
    warmup_s: f64,
    /// Fail (exit 1) when any MAV's median horizontal error exceeds this.
    #[arg(long)]
    max_median_error_m: Option<f64>,
    /// Fail (exit 1) when two MAVs came closer than this (from the hil's vehicle truth).
    #[arg(long)]
    min_separation_m: Option<f64>,
    /// Also write every evaluated estimate next to the truth as CSV.
    #[arg(long, value_name = "PATH")]
    csv: Option<std::path::PathBuf>,
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .init();
    let args = Args::parse();
    let keys = FleetKeys::new(&args.fleet)?;
    let endpoints = ZenohEndpoints {
        connect: args.connect.clone(),
        ..ZenohEndpoints::loopback(0, &[])
    };
    let session = open_session(&endpoints).await.context("opening the Zenoh session")?;
    let mut truth =
        TypedSubscriber::<PersonTruth>::new(&session, keys.key(Node::Simulator, Topic::PersonTruth)).await?;
    let mut estimates = TypedSubscriber::<PersonEstimate>::new(&session, keys.every_node(Topic::Estimate)).await?;
    let mut vehicles = TypedSubscriber::<VehicleTruth>::new(&session, keys.every_node(Topic::VehicleTruth)).await?;
    let mut heartbeats = TypedSubscriber::<Heartbeat>::new(&session, keys.every_node(Topic::Heartbeat)).await?;
    let mut health: Option<HealthEvaluator> = None;

    let mut eval: Option<TrackingEvaluator> = None;
    let sim_clock = args.clock == "sim";
    // On the sim clock the wall deadline only catches a hil that stopped (no truth for long).
    const SIM_SILENCE: Duration = Duration::from_secs(60);
    let wall_budget = if sim_clock {
        SIM_SILENCE
    } else {
        Duration::from_secs_f64(args.duration_s)
    };
    let mut deadline = tokio::time::Instant::now() + wall_budget;
    let mut first_truth: Option<Timestamp> = None;
    loop {
        tokio::select! {
            _ = tokio::time::sleep_until(deadline) => {
                if sim_clock {
                    eprintln!("aircap-eval-tracking: no person truth for {} s (wall): stopping early", SIM_SILENCE.as_secs());
                }
                break;
            }
            Some(t) = truth.recv() => {
                // Simulation time, not wall time: warm-up counts from the first truth seen.
                let start = *first_truth.get_or_insert(t.msg.stamp);
                if sim_clock {
                    if t.msg.stamp.seconds_since(start) >= args.duration_s {
                        break;
                    }
                    deadline = tokio::time::Instant::now() + SIM_SILENCE;
                }
                eval.get_or_insert_with(|| TrackingEvaluator::new(Some(start.plus_secs(args.warmup_s)))).add_truth(&t.msg);
                // Heartbeats are stamped on the wall clock (operator liveness), the truth on the
                // sim clock: the health window opens when the truth passes the warm-up.
                if health.is_none() && t.msg.stamp.seconds_since(start) >= args.warmup_s {
                    health = Some(HealthEvaluator::new(None));
                }
            }
            Some(h) = heartbeats.recv() => {
                if let Some(ev) = health.as_mut() { ev.add(&h.msg); }
            }
            Some(e) = estimates.recv() => {
                if let Some(ev) = eval.as_mut() { ev.add_estimate(&e.msg); }
            }
            Some(v) = vehicles.recv() => {
                if let Some(ev) = eval.as_mut() { ev.add_vehicle_truth(&v.msg); }
            }
        }
    }
    if let (Some(path), Some(ev)) = (&args.csv, &eval) {
        std::fs::write(path, format_csv(&ev.rows())).with_context(|| format!("writing {}", path.display()))?;
    }
    let formation = eval.as_ref().and_then(|e| e.formation_stats());
    let stats = eval.map(|e| e.stats()).unwrap_or_default();
    if stats.is_empty() {
        anyhow::bail!(
            "no evaluable estimates in {} s (truth messages: {}, estimates: {}, undecodable: {})",
            args.duration_s,
            truth.received(),
            estimates.received(),
            truth.decode_errors() + estimates.decode_errors()
        );
    }
    print!("{}", format_table(&stats));
    if let Some(f) = &formation {
        print!("{}", format_formation(f));
    }
    // The companions' own account of the same window (issue 14: degrade visibly).
    match health.map(|h| h.stats()) {
        Some(h) if !h.is_empty() => print!("{}", format_health_table(&h)),
        _ => println!("no companion heartbeats after the warm-up"),
    }
    if let Some(limit) = args.min_separation_m
        && let Some(f) = &formation
        && f.min_separation_m < limit
    {
        anyhow::bail!("two MAVs came {:.2} m close (limit {limit} m)", f.min_separation_m);
    }
    if let Some(limit) = args.max_median_error_m
        && let Some(bad) = stats.iter().find(|s| s.horizontal_median_m > limit)
    {
        anyhow::bail!(
            "{} median horizontal error {:.2} m exceeds {limit} m",
            bad.mav,
            bad.horizontal_median_m
        );
    }
    Ok(())
}
