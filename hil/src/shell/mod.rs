//! The real-time shell: scenario loading, the pacing loop, MAVLink links, render workers and
//! Zenoh publishing. All simulation logic lives in the library; this only moves data.

pub mod args;
mod links;
pub mod lockstep;
mod publish;
mod samples;
mod truth_record;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use aircap_body::BodyModel;
use aircap_hil::endpoints::{default_mavlink_endpoint_from, parse_udp_endpoint};
use aircap_hil::mavlink::{LinkState, due_telemetry, handle_inbound, telemetry};
use aircap_hil::render::{Scene, render};
use aircap_hil::scenario::Scenario;
use aircap_hil::world::{Capture, World};
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::keys::FleetKeys;
use aircap_protocol::messages::{CameraFrame, ImageEncoding};
use aircap_transport::{ZenohEndpoints, free_loopback_port, open_session};
use anyhow::{Context, bail};
use tokio::sync::mpsc;

use args::Args;
use links::{Inbound, open_link};
use lockstep::{Backlog, ClockMode, Pacer, RateMeter};
use publish::{Outgoing, Publishers};
use truth_record::{CaptureRecord, TruthRecorder};

/// Simulated time between truth messages.
const TRUTH_PERIOD_S: f64 = 1.0 / 30.0;

fn load_scenario(args: &Args) -> anyhow::Result<Scenario> {
    let mut s = match &args.scenario {
        Some(p) => Scenario::load(p)?,
        None => Scenario::default_scenario(),
    };
    if let Some(seed) = args.seed {
        s.seed = seed;
    }
    if let Some(t) = args.gps_fix_after_s {
        s.gps.fix_after_s = t;
    }
    if let Some(size) = &args.camera_size {
        let parsed = size
            .split_once('x')
            .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)));
        let Some((w, h)) = parsed else {
            bail!("--camera-size {size:?}: expected WIDTHxHEIGHT, e.g. 640x480")
        };
        s.camera.width_px = w;
        s.camera.height_px = h;
    }
    // Explicit endpoints from the command line, then the base-port default for the rest.
    for spec in &args.mavlink {
        let (id, ep) = spec
            .split_once('=')
            .with_context(|| format!("--mavlink {spec:?}: expected ID=ENDPOINT"))?;
        let id: u16 = id
            .parse()
            .with_context(|| format!("--mavlink {spec:?}: {id:?} is not a MAV id"))?;
        parse_udp_endpoint(ep).with_context(|| format!("--mavlink {spec:?}"))?;
        let Some(m) = s.mavs.iter_mut().find(|m| m.id == id) else {
            bail!("--mavlink {spec:?}: the scenario has no MAV {id}")
        };
        m.mavlink = Some(ep.to_string());
    }
    for (i, m) in s.mavs.iter_mut().enumerate() {
        if m.mavlink.is_none() {
            m.mavlink = Some(default_mavlink_endpoint_from(args.mavlink_base_port, i));
        }
    }
    if (args.speed > 0.0 || args.clock == ClockMode::Sim) && !args.keep_scenario_clock {
        // Frame and state stamps must compare with the companion's wall clock.
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .context("system clock before 1970")?;
        s.start_unix_ns = now.as_nanos() as i64;
    }
    s.validate()?;
    Ok(s)
}

fn load_body(args: &Args) -> anyhow::Result<BodyModel> {
    match &args.body_model {
        Some(p) => BodyModel::load_smpl_npz(p).with_context(|| format!("loading body model {}", p.display())),
        None => Ok(BodyModel::embedded_default()),
    }
}

pub async fn run(args: Args) -> anyhow::Result<()> {
    if !(args.speed >= 0.0 && args.speed.is_finite()) {
        bail!("--speed must be ≥ 0 (0 = as fast as possible), got {}", args.speed);
    }
    let scenario = load_scenario(&args)?;
    let mut world = World::new(&scenario, load_body(&args)?, &args.workspace)?;
    for (name, src) in &world.person().clip_sources {
        tracing::info!("person motion {name}: {src:?}");
    }
    for p in &world.person().clip_problems {
        tracing::warn!("prepared motion clip not used: {p}");
    }
    if let Some(dir) = &args.render_samples {
        return samples::render_samples(&mut world, dir, args.render_threads);
    }
    let endpoints: Vec<String> = (0..world.num_mavs()).map(|i| scenario.mavlink_endpoint(i)).collect();
    println!(
        "aircap-hil: scenario {:?}, seed {}, {} MAVs, speed {}, clock {:?}",
        scenario.name,
        scenario.seed,
        world.num_mavs(),
        args.speed,
        args.clock
    );
    for (i, ep) in endpoints.iter().enumerate() {
        let companion = ep.replacen("udpin:", "udpout:", 1);
        println!(
            "  mav{} MAVLink {ep}  (companion connects with {companion})",
            world.mav_id(i).0
        );
    }
    let keys = FleetKeys::new(&scenario.fleet)?;
    let zenoh_eps = if args.no_zenoh {
        None
    } else {
        let listen = if args.zenoh_listen.is_empty() {
            vec![free_loopback_port()]
        } else {
            args.zenoh_listen.clone()
        };
        let mut z = ZenohEndpoints::loopback(listen[0], &args.zenoh_connect);
        z.listen = listen.iter().map(|p| format!("tcp/127.0.0.1:{p}")).collect();
        println!("  zenoh listen {:?} connect {:?}", z.listen, z.connect);
        for i in 0..world.num_mavs() {
            println!(
                "  mav{} camera frames on {}",
                world.mav_id(i).0,
                keys.mav(world.mav_id(i), aircap_protocol::keys::Topic::Camera)
            );
        }
        Some(z)
    };
    if args.print_endpoints {
        return Ok(());
    }

    // MAVLink links.
    let (in_tx, mut in_rx) = mpsc::channel::<Inbound>(8192);
    let mut links = Vec::new();
    let mut states = Vec::new();
    let signing_key = args
        .mavlink_signing_key
        .as_deref()
        .map(aircap_transport::keyfile::load_secret_32)
        .transpose()?;
    for (i, ep) in endpoints.iter().enumerate() {
        links.push(open_link(i, world.mav_id(i).0 as u8, ep, in_tx.clone(), signing_key).await?);
        states.push(LinkState::new(&world, i));
    }
    drop(in_tx);

    // Zenoh publishing and render workers.
    let (out_tx, out_rx) = mpsc::channel::<Outgoing>(256);
    let lockstep = args.clock == ClockMode::Sim;
    if lockstep && zenoh_eps.is_none() {
        bail!("--clock sim publishes the simulation clock over Zenoh: drop --no-zenoh");
    }
    let mut sim_clock_tx = None;
    let _session = match &zenoh_eps {
        Some(z) => {
            let session = open_session(z).await.context("opening the Zenoh session")?;
            let mavs: Vec<_> = (0..world.num_mavs()).map(|i| world.mav_id(i)).collect();
            let pubs = Publishers::declare(&session, &keys, &mavs, lockstep).await?;
            tokio::spawn(pubs.run(out_rx));
            if lockstep {
                sim_clock_tx = Some(lockstep::spawn_clock_publisher(&session, &keys, world.now()).await?);
            }
            Some(session)
        }
        None => None,
    };
    let rendered_per_mav: Arc<Vec<AtomicU64>> = Arc::new((0..world.num_mavs()).map(|_| AtomicU64::new(0)).collect());
    let render_on = zenoh_eps.is_some() && !args.no_render;
    // One queue per worker and each MAV always on the same worker, so a MAV's frames are
    // published in capture order.
    let n_workers = args.render_workers.clamp(1, world.num_mavs().max(1));
    let mut job_txs = Vec::new();
    let mut workers = Vec::new();
    if render_on {
        for _ in 0..n_workers {
            // One capture waiting at most: when rendering can't keep up, frames are dropped at
            // capture (as a real camera's driver would) instead of queueing up latency.
            let (tx, rx) = std::sync::mpsc::sync_channel::<Capture>(1);
            job_txs.push(tx);
            let out = out_tx.clone();
            let terrain = *world.terrain();
            let k = *world.intrinsics();
            let threads = args.render_threads;
            let counts = rendered_per_mav.clone();
            workers.push(std::thread::spawn(move || {
                render_worker(rx, out, terrain, k, threads, counts)
            }));
        }
    }

    let mut truth_rec = match &args.truth_record {
        Some(p) => {
            println!("  truth recorded to {}", p.display());
            Some(TruthRecorder::create(p)?)
        }
        None => None,
    };
    println!("aircap-hil: running");
    let wall0 = Instant::now();
    let wall_anchored = args.speed > 0.0 && !args.keep_scenario_clock;
    let sim0 = world.elapsed_s();
    let mut next_truth_s = 0.0;
    let mut next_calibration_s = 0.0;
    let (mut frames_queued, mut frames_dropped) = (0u64, 0u64);
    let mut pacer = Pacer::new(args.speed, sim0);
    let mut backlog = Backlog::new(job_txs.len());
    let mut rate = RateMeter::new(sim0);
    let mut last_clock_sent: Option<(Instant, i64)> = None;
    let mut ticker = tokio::time::interval(Duration::from_millis(2));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    loop {
        // Inbound MAVLink, subject to link faults.
        while let Ok(Inbound { index, msg }) = in_rx.try_recv() {
            if world.link_down(index) || world.drop_packet(index) {
                continue;
            }
            let replies = handle_inbound(&mut world, &mut states[index], &msg);
            send_all(&mut world, &links, index, replies);
        }
        // Advance the simulation to where the wall clock says it should be (lockstep: at
        // most that far, and not while a capture waits for its render worker).
        backlog.flush(&job_txs);
        let target_s = if lockstep {
            pacer.target_s(world.elapsed_s())
        } else if wall_anchored {
            // Paced from the scenario's start stamp (set to the wall clock at start-up), not
            // from `wall0`: the set-up time (loading, sockets, Zenoh) would otherwise become
            // a constant lag of every frame and truth stamp behind the companions' clocks.
            wall_s_since(scenario.start_unix_ns) * args.speed
        } else if args.speed > 0.0 {
            sim0 + wall0.elapsed().as_secs_f64() * args.speed
        } else {
            world.elapsed_s() + 0.05
        };
        let mut steps = 0;
        while world.elapsed_s() < target_s && steps < 2000 && backlog.is_empty() {
            steps += 1;
            let ev = world.step();
            for (i, t) in &ev.texts {
                let m = telemetry::statustext(t);
                send_all(&mut world, &links, *i, vec![m]);
            }
            for (i, state) in states.iter_mut().enumerate() {
                let msgs = due_telemetry(&mut world, state);
                send_all(&mut world, &links, i, msgs);
            }
            if render_on {
                for c in ev.captures {
                    frames_queued += 1;
                    let (mav, seq, stamp) = (c.mav, c.seq, c.stamp);
                    let worker = c.mav_index % n_workers;
                    let rendered = if lockstep {
                        // Never dropped: the world waits until the worker takes it.
                        backlog.push(worker, c, &job_txs);
                        true
                    } else {
                        job_txs[worker].try_send(c).is_ok()
                    };
                    if !rendered {
                        // Rendering cannot keep up: drop rather than slow the physics.
                        frames_dropped += 1;
                    }
                    if let Some(r) = truth_rec.as_mut() {
                        r.capture(&CaptureRecord {
                            mav,
                            seq,
                            stamp,
                            rendered,
                        });
                    }
                }
            }
            let t = world.elapsed_s();
            if let Some(r) = truth_rec.as_mut().filter(|_| t >= next_truth_s) {
                for i in 0..world.num_mavs() {
                    r.vehicle(&world.vehicle_truth(i));
                }
                r.person(&world.person_truth());
                if t >= next_calibration_s {
                    for i in 0..world.num_mavs() {
                        r.calibration(world.now(), &world.camera_calibration(i));
                    }
                }
            }
            if zenoh_eps.is_some() && t >= next_truth_s {
                for i in 0..world.num_mavs() {
                    let _ = out_tx.try_send(Outgoing::Vehicle(i, world.vehicle_truth(i)));
                }
                let _ = out_tx.try_send(Outgoing::Person(world.person_truth()));
            }
            if t >= next_truth_s {
                next_truth_s = t + TRUTH_PERIOD_S;
            }
            if zenoh_eps.is_some() && t >= next_calibration_s {
                for i in 0..world.num_mavs() {
                    let _ = out_tx.try_send(Outgoing::Calibration(i, world.camera_calibration(i)));
                }
            }
            if t >= next_calibration_s {
                next_calibration_s = t + 1.0;
            }
        }
        if let Some(tx) = &sim_clock_tx {
            let now_ns = world.now().as_nanos();
            let due = last_clock_sent.is_none_or(|(at, ns)| ns != now_ns || at.elapsed() >= lockstep::CLOCK_PERIOD);
            if due {
                tx.send_replace(aircap_protocol::messages::SimClock {
                    sim_time: world.now(),
                    real_time_factor: rate.sample(world.elapsed_s()),
                    paused: !backlog.is_empty(),
                });
                last_clock_sent = Some((Instant::now(), now_ns));
            }
        }
        if args.duration.is_some_and(|d| world.elapsed_s() >= d) {
            break;
        }
        // A lockstep world waiting for its renderers sleeps too (no spinning on their cores).
        if args.speed > 0.0 || !backlog.is_empty() {
            tokio::select! {
                _ = ticker.tick() => {}
                _ = &mut ctrl_c => break,
            }
        } else {
            tokio::task::yield_now().await;
        }
    }
    backlog.drain_blocking(&job_txs);
    drop(job_txs);
    for w in workers {
        let _ = w.join();
    }
    if let Some(r) = truth_rec.take() {
        if r.dropped > 0 {
            tracing::warn!(dropped = r.dropped, "truth records dropped (writer queue full)");
        }
        r.finish()?;
    }
    let wall = wall0.elapsed().as_secs_f64();
    println!(
        "aircap-hil: done: {:.1} s simulated in {:.1} s wall ({:.1}×), frames queued {frames_queued}, dropped {frames_dropped}",
        world.elapsed_s(),
        wall,
        world.elapsed_s() / wall.max(1e-9)
    );
    // One line per MAV, for scripts (scripts/demo.sh compares them with the recordings).
    for (i, n) in rendered_per_mav.iter().enumerate() {
        println!(
            "aircap-hil: mav{} frames rendered {}",
            world.mav_id(i).0,
            n.load(Ordering::Relaxed)
        );
    }
    Ok(())
}

/// Seconds of wall-clock time since `start_unix_ns` (0 if the clock is before it).
fn wall_s_since(start_unix_ns: i64) -> f64 {
    let now_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(start_unix_ns);
    ((now_ns - start_unix_ns) as f64 * 1e-9).max(0.0)
}

/// Sends messages on link `i`, unless the link is cut or a packet is lost.
fn send_all(
    world: &mut World,
    links: &[links::LinkHandle],
    i: usize,
    msgs: Vec<::mavlink::dialects::ardupilotmega::MavMessage>,
) {
    if msgs.is_empty() || world.link_down(i) {
        return;
    }
    for m in msgs {
        if world.drop_packet(i) {
            continue;
        }
        if links[i].tx.try_send(m).is_err() {
            tracing::debug!("MAVLink send queue of {} full", links[i].endpoint);
        }
    }
}

fn render_worker(
    jobs: std::sync::mpsc::Receiver<Capture>,
    out: mpsc::Sender<Outgoing>,
    terrain: aircap_hil::world::terrain::Terrain,
    k: Intrinsics,
    threads: usize,
    rendered_per_mav: Arc<Vec<AtomicU64>>,
) {
    loop {
        let Ok(c) = jobs.recv() else { return };
        let r = render(&Scene::new(&terrain, &c.posed_person()), &k, &c.camera_pose, threads);
        let frame = CameraFrame {
            mav: c.mav,
            stamp: c.stamp,
            seq: c.seq,
            width_px: r.width_px,
            height_px: r.height_px,
            encoding: ImageEncoding::Rgb8,
            data: r.rgb,
            truth: Some(r.truth),
        };
        if let Some(n) = rendered_per_mav.get(c.mav_index) {
            n.fetch_add(1, Ordering::Relaxed);
        }
        if out
            .blocking_send(Outgoing::Frame(c.mav_index, Box::new(frame)))
            .is_err()
        {
            return;
        }
    }
}
