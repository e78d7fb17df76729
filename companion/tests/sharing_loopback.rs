//! Three companions' TeamLinks over real Zenoh sessions on loopback (scouting off): each gets
//! its teammates' messages, never its own; foreign and malformed payloads are counted, not
//! fatal; a teammate that goes silent is dropped and rejoins when it returns.

use std::time::Duration;

use aircap_companion::sharing::{TeamEvent, TeamLink, TeamMessage, TeamUpdate};
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{MavId, PersonEstimate, PlannedTrajectory, Timestamp, TrackStatus, TrajectoryPoint};
use aircap_transport::{ZenohEndpoints, free_loopback_port, open_session};

fn estimate(producer: MavId, x: f64) -> PersonEstimate {
    PersonEstimate {
        producer,
        stamp: Timestamp::from_millis(1000),
        status: TrackStatus::Tracking,
        position_enu_m: [x, 0.0, 0.9],
        velocity_enu_mps: [0.0; 3],
        covariance: std::array::from_fn(|r| std::array::from_fn(|c| if r == c { 0.1 } else { 0.0 })),
        self_offset_enu_m: [0.0; 3],
        last_update: Timestamp::from_millis(1000),
    }
}

/// Wait (bounded) for an update matching `want`; other updates are skipped.
async fn wait_for(link: &mut TeamLink, what: &str, want: impl Fn(&TeamUpdate) -> bool) -> TeamUpdate {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    loop {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        match tokio::time::timeout(left, link.recv()).await {
            Ok(Some(u)) if want(&u) => return u,
            Ok(Some(_)) => continue,
            Ok(None) => panic!("session closed while waiting for {what}"),
            Err(_) => panic!("no {what} within 20 s"),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn teammates_exchange_messages_and_membership_follows_silence() {
    let keys = FleetKeys::new("looptest").unwrap();
    let ports: Vec<u16> = (0..3).map(|_| free_loopback_port()).collect();
    let mut sessions = Vec::new();
    for i in 0..3 {
        let peers: Vec<u16> = ports[..i].to_vec();
        let ep = ZenohEndpoints::loopback(ports[i], &peers);
        assert!(ep.is_loopback_only());
        sessions.push(open_session(&ep).await.expect("zenoh session"));
    }
    let timeout_s = 1.0;
    let mut links = Vec::new();
    for (i, s) in sessions.iter().enumerate() {
        links.push(
            TeamLink::open(s, keys.clone(), MavId(i as u16), timeout_s)
                .await
                .expect("team link"),
        );
    }
    tokio::time::sleep(Duration::from_millis(500)).await;

    // 1 and 2 publish; 0 hears both, as Joined + messages, and never its own.
    links[0].publish_estimate(&estimate(MavId(0), 0.0)).await.unwrap();
    links[1].publish_estimate(&estimate(MavId(1), 1.0)).await.unwrap();
    links[2]
        .publish_plan(&PlannedTrajectory {
            mav: MavId(2),
            stamp: Timestamp::from_millis(1000),
            dt_s: 0.1,
            points: vec![TrajectoryPoint {
                position_enu_m: [1.0, 2.0, 8.0],
                velocity_enu_mps: [0.0; 3],
            }],
        })
        .await
        .unwrap();
    let mut got_est = false;
    let mut got_plan = false;
    let mut joined = Vec::new();
    while !(got_est && got_plan && joined.len() == 2) {
        match wait_for(&mut links[0], "teammate traffic", |_| true).await {
            TeamUpdate::Message {
                from,
                msg: TeamMessage::Estimate(e),
            } => {
                assert_eq!(from, MavId(1));
                assert_eq!(e.position_enu_m[0], 1.0);
                got_est = true;
            }
            TeamUpdate::Message {
                from,
                msg: TeamMessage::Plan(_),
            } => {
                assert_eq!(from, MavId(2));
                got_plan = true;
            }
            TeamUpdate::Membership(TeamEvent::Joined(m)) => joined.push(m),
            other => panic!("unexpected {other:?}"),
        }
    }
    joined.sort();
    assert_eq!(joined, vec![MavId(1), MavId(2)]);
    assert_eq!(links[0].team().members(), vec![MavId(1), MavId(2)]);
    assert!(links[0].team().view(MavId(2)).unwrap().plan.is_some());

    // Garbage on a teammate's key, and a message whose key names another MAV: counted, ignored.
    sessions[1]
        .put(keys.mav(MavId(1), Topic::Estimate), vec![1u8, 2, 3, 4, 5])
        .await
        .unwrap();
    let spoof = aircap_protocol::encode(&estimate(MavId(2), 9.0)).unwrap();
    sessions[1]
        .put(keys.mav(MavId(1), Topic::Estimate), spoof)
        .await
        .unwrap();
    sessions[1]
        .put(
            keys.key(Node::GroundStation, Topic::Estimate),
            aircap_protocol::encode(&estimate(MavId(1), 9.0)).unwrap(),
        )
        .await
        .unwrap();
    links[1].publish_estimate(&estimate(MavId(1), 2.0)).await.unwrap();
    let u = wait_for(&mut links[0], "the valid estimate after the garbage", |u| {
        matches!(
            u,
            TeamUpdate::Message {
                msg: TeamMessage::Estimate(_),
                ..
            }
        )
    })
    .await;
    let TeamUpdate::Message {
        msg: TeamMessage::Estimate(e),
        ..
    } = u
    else {
        unreachable!()
    };
    assert_eq!(
        e.position_enu_m[0], 2.0,
        "the spoofed/foreign estimates must not come through"
    );
    assert!(links[0].decode_errors() >= 1, "garbage was not counted");
    assert!(links[0].counters().foreign >= 2, "{:?}", links[0].counters());

    // MAV 2 goes silent (MAV 1 keeps talking): 0 drops 2 after the timeout; 2 returns, rejoins.
    let (link0, rest) = links.split_at_mut(1);
    let link1 = &rest[0];
    let keepalive = async {
        for k in 0..30 {
            link1.publish_estimate(&estimate(MavId(1), k as f64)).await.unwrap();
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    };
    let left = async {
        wait_for(&mut link0[0], "MAV 2 leaving", |u| {
            matches!(u, TeamUpdate::Membership(TeamEvent::Left(MavId(2))))
        })
        .await
    };
    let (left_update, _) = tokio::join!(left, keepalive);
    assert_eq!(left_update, TeamUpdate::Membership(TeamEvent::Left(MavId(2))));
    assert_eq!(
        links[0].team().members(),
        vec![MavId(1)],
        "MAV 1 kept talking and stays"
    );
    links[2].publish_estimate(&estimate(MavId(2), 5.0)).await.unwrap();
    wait_for(&mut links[0], "MAV 2 rejoining", |u| {
        matches!(u, TeamUpdate::Membership(TeamEvent::Rejoined(MavId(2))))
    })
    .await;
    assert!(links[0].team().is_member(MavId(2)));
    // Zenoh delivers a session's own publications to its subscribers: seen, counted, ignored.
    assert!(links[0].counters().own_echoes >= 1, "{:?}", links[0].counters());
}
