use std::time::Duration;

use aircap_protocol::Timestamp;

use super::sim_source::{StallCheck, check_stall};
use super::*;

const T0: i64 = 1_800_000_000_000_000_000;

fn at(ms: i64) -> Timestamp {
    Timestamp::from_nanos(T0 + ms * 1_000_000)
}

#[test]
fn the_sim_clock_is_the_newest_time_heard_and_never_goes_back() {
    let (clock, feed) = Clock::sim();
    assert_eq!(clock.now(), Timestamp::ZERO, "nothing heard yet");
    feed.advance(at(100));
    assert_eq!(clock.now(), at(100));
    let m = clock.mark();
    feed.advance(at(50));
    assert_eq!(clock.now(), at(100), "an older message does not turn the clock back");
    feed.advance(at(350));
    assert_eq!(clock.since(m), Duration::from_millis(250));
    // Clones share the time.
    assert_eq!(clock.clone().now(), at(350));
}

#[test]
fn the_wall_clock_is_unix_time() {
    let c = Clock::wall();
    let unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i64;
    assert!((c.now().as_nanos() - unix).abs() < 1_000_000_000);
    assert!(c.sim_silence().is_none());
    let m = c.mark();
    std::thread::sleep(Duration::from_millis(5));
    assert!(c.since(m) >= Duration::from_millis(5));
}

#[tokio::test]
async fn a_sim_sleep_wakes_only_when_sim_time_passes_its_deadline() {
    let (clock, feed) = Clock::sim();
    feed.advance(at(0));
    let c = clock.clone();
    let sleeper = tokio::spawn(async move {
        c.sleep(Duration::from_millis(200)).await;
        c.now()
    });
    // Much wall time, little sim time: still asleep.
    tokio::time::sleep(Duration::from_millis(50)).await;
    feed.advance(at(150));
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(!sleeper.is_finished(), "woke at sim +150 ms for a 200 ms sleep");
    feed.advance(at(210));
    let woke_at = tokio::time::timeout(Duration::from_secs(2), sleeper)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(woke_at, at(210));
}

#[tokio::test]
async fn a_sim_timeout_fires_on_sim_time_not_wall_time() {
    let (clock, feed) = Clock::sim();
    feed.advance(at(0));
    let c = clock.clone();
    let waiting = tokio::spawn(async move {
        c.timeout(Duration::from_millis(100), std::future::pending::<()>())
            .await
    });
    tokio::time::sleep(Duration::from_millis(150)).await;
    assert!(
        !waiting.is_finished(),
        "150 ms of wall time, 0 of sim time: no timeout yet"
    );
    feed.advance(at(100));
    let r = tokio::time::timeout(Duration::from_secs(2), waiting)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(r, Err(Elapsed));
    // A future that finishes first wins.
    assert_eq!(clock.timeout(Duration::from_millis(1), async { 7 }).await, Ok(7));
}

#[tokio::test]
async fn a_sim_interval_ticks_once_per_period_of_sim_time_without_bursts() {
    let (clock, feed) = Clock::sim();
    feed.advance(at(0));
    let mut iv = clock.interval(Duration::from_millis(100));
    iv.tick().await; // immediate
    let c = clock.clone();
    let ticks = tokio::spawn(async move {
        let mut n = 0;
        loop {
            iv.tick().await;
            n += 1;
            if c.now() >= at(1000) {
                return n;
            }
        }
    });
    // Sim time advances in 10 ms steps to 1 s: 10 ticks.
    for ms in (10..=1000).step_by(10) {
        feed.advance(at(ms));
        tokio::task::yield_now().await;
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    let n = tokio::time::timeout(Duration::from_secs(2), ticks)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(n, 10);

    // A jump of 1 s gives one tick, not ten.
    let mut iv = clock.interval(Duration::from_millis(100));
    iv.tick().await;
    feed.advance(at(2000));
    iv.tick().await;
    let next = tokio::time::timeout(Duration::from_millis(100), iv.tick()).await;
    assert!(next.is_err(), "a late interval does not burst");
}

#[tokio::test]
async fn started_waits_for_the_first_sim_time() {
    let (clock, feed) = Clock::sim();
    let c = clock.clone();
    let w = tokio::spawn(async move { c.started().await });
    tokio::time::sleep(Duration::from_millis(30)).await;
    assert!(!w.is_finished());
    feed.advance(at(1));
    tokio::time::timeout(Duration::from_secs(2), w).await.unwrap().unwrap();
    assert!(clock.sim_silence().unwrap() < Duration::from_secs(1));
}

#[test]
fn stall_detection_names_silence_and_a_clock_never_heard() {
    let d = Duration::from_secs_f64;
    assert_eq!(check_stall(Some(d(0.5)), d(100.0), 5.0), StallCheck::Running);
    assert_eq!(
        check_stall(Some(d(6.0)), d(100.0), 5.0),
        StallCheck::Stalled { silent_s: 6.0 }
    );
    assert_eq!(check_stall(None, d(2.0), 5.0), StallCheck::Running);
    assert_eq!(check_stall(None, d(7.0), 5.0), StallCheck::NeverHeard { waited_s: 7.0 });
}

#[test]
fn the_clock_config_defaults_to_wall_and_validates_sim() {
    use crate::config::CompanionConfig;
    let base = include_str!("../../config/hil-mav1.toml");
    let cfg = CompanionConfig::from_toml_str(base).unwrap();
    assert_eq!(
        cfg.clock.source,
        ClockSource::Wall,
        "real deployments keep the wall clock"
    );
    let sim = CompanionConfig::from_toml_str(&format!("{base}\n[clock]\nsource = \"sim\"\n")).unwrap();
    assert_eq!(sim.clock.source, ClockSource::Sim);
    assert_eq!(sim.clock.stall_alert_s, 5.0);
    // A misspelt source and a nonsense stall bound are refused, naming the field.
    let e = CompanionConfig::from_toml_str(&format!("{base}\n[clock]\nsource = \"simulated\"\n")).unwrap_err();
    assert!(e.to_string().contains("simulated"), "{e}");
    let e = CompanionConfig::from_toml_str(&format!("{base}\n[clock]\nsource = \"sim\"\nstall_alert_s = 0.0\n"))
        .unwrap_err();
    assert!(e.to_string().contains("clock.stall_alert_s"), "{e}");
    // The sim clock comes from the hil, the hub a companion connects to: no connect, no sim clock.
    let no_zenoh = base.replace("connect = [\"tcp/127.0.0.1:7447\"]", "connect = []");
    let e = CompanionConfig::from_toml_str(&format!("{no_zenoh}\n[clock]\nsource = \"sim\"\n")).unwrap_err();
    assert!(e.to_string().contains("clock.source"), "{e}");
}
