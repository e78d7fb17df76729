//! Camera source configs: the v4l2 / gstreamer / video_file kinds parse with their
//! defaults, bad values name their field, and the factory builds the source each asks for.

use std::path::Path;

use aircap_companion::camera::source_from_config;
use aircap_companion::camera::v4l2::FormatPreference;
use aircap_companion::config::{CameraSourceConfig, CompanionConfig, ConfigError};
use aircap_protocol::MavId;
use aircap_protocol::keys::FleetKeys;
use aircap_transport::{ZenohEndpoints, free_loopback_port, open_session};

/// The hil example config (640×480 calibration) with another camera source.
fn with_source(source: &str) -> String {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hil-mav1.toml")).unwrap();
    let from = "source = { kind = \"hil\" }";
    assert!(text.contains(from), "fixture lacks {from}");
    text.replacen(from, &format!("source = {source}"), 1)
}

fn parse(source: &str) -> Result<CompanionConfig, ConfigError> {
    CompanionConfig::from_toml_str(&with_source(source))
}

fn invalid_field(source: &str) -> String {
    match parse(source) {
        Err(ConfigError::Invalid { field, .. }) => field,
        other => panic!("{source}: expected an Invalid error, got {other:?}"),
    }
}

#[test]
fn v4l2_parses_with_defaults() {
    let c = parse(r#"{ kind = "v4l2", device = "/dev/video0", width_px = 640, height_px = 480, fps = 30.0 }"#).unwrap();
    assert_eq!(
        c.camera.source,
        CameraSourceConfig::V4l2 {
            device: "/dev/video0".into(),
            width_px: 640,
            height_px: 480,
            fps: 30.0,
            format: FormatPreference::Auto,
            buffers: 4,
        }
    );
    let c = parse(
        r#"{ kind = "v4l2", device = "/dev/video2", width_px = 640, height_px = 480, fps = 29.97, format = "yuyv", buffers = 6 }"#,
    )
    .unwrap();
    assert!(matches!(
        c.camera.source,
        CameraSourceConfig::V4l2 {
            format: FormatPreference::Yuyv,
            buffers: 6,
            ..
        }
    ));
}

#[test]
fn v4l2_bad_values_name_their_field() {
    let base = r#"{ kind = "v4l2", device = "/dev/video0", width_px = 640, height_px = 480, fps = 30.0 }"#;
    let cases = [
        (r#"device = "/dev/video0""#, r#"device = """#, "camera.source.device"),
        ("width_px = 640", "width_px = 1280", "camera.source.width_px"),
        ("height_px = 480", "height_px = 720", "camera.source.height_px"),
        ("fps = 30.0", "fps = 0.0", "camera.source.fps"),
        ("fps = 30.0", "fps = 30.0, buffers = 1", "camera.source.buffers"),
    ];
    for (from, to, field) in cases {
        assert_eq!(invalid_field(&base.replacen(from, to, 1)), field, "{to}");
    }
    match parse(&base.replacen("fps = 30.0", r#"fps = 30.0, format = "h264""#, 1)) {
        Err(ConfigError::Parse(m)) => assert!(m.contains("h264"), "{m}"),
        other => panic!("{other:?}"),
    }
    match parse(r#"{ kind = "v4l2", device = "/dev/video0" }"#) {
        Err(ConfigError::Parse(m)) => assert!(m.contains("width_px"), "{m}"),
        other => panic!("{other:?}"),
    }
}

#[cfg(feature = "gstreamer")]
#[test]
fn gstreamer_and_video_file_parse_and_check_their_fields() {
    let c = parse(
        r#"{ kind = "gstreamer", pipeline = "v4l2src ! videoconvert ! video/x-raw,format=RGB ! appsink name=aircap" }"#,
    )
    .unwrap();
    assert!(matches!(c.camera.source, CameraSourceConfig::Gstreamer { .. }));
    let c = parse(r#"{ kind = "video_file", path = "/data/flight.mp4" }"#).unwrap();
    assert_eq!(
        c.camera.source,
        CameraSourceConfig::VideoFile {
            path: "/data/flight.mp4".into(),
            realtime: true
        }
    );
    assert_eq!(
        invalid_field(r#"{ kind = "gstreamer", pipeline = "videotestsrc ! fakesink" }"#),
        "camera.source.pipeline"
    );
    assert_eq!(
        invalid_field(r#"{ kind = "gstreamer", pipeline = " " }"#),
        "camera.source.pipeline"
    );
    assert_eq!(
        invalid_field(r#"{ kind = "video_file", path = "", realtime = false }"#),
        "camera.source.path"
    );
}

#[cfg(not(feature = "gstreamer"))]
#[test]
fn gstreamer_kinds_are_rejected_when_not_built_in() {
    for s in [
        r#"{ kind = "gstreamer", pipeline = "videotestsrc ! appsink name=aircap" }"#,
        r#"{ kind = "video_file", path = "/data/flight.mp4" }"#,
    ] {
        match parse(s) {
            Err(ConfigError::Invalid { field, reason }) => {
                assert_eq!(field, "camera.source.kind");
                assert!(reason.contains("gstreamer"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn the_factory_builds_the_configured_source() {
    let session = open_session(&ZenohEndpoints::loopback(free_loopback_port(), &[]))
        .await
        .unwrap();
    let keys = FleetKeys::new("aircap").unwrap();
    let mut cases = vec![
        (r#"{ kind = "hil" }"#.to_string(), Some("hil:".to_string())),
        (
            r#"{ kind = "image_dir", path = "/data/frames", fps = 10.0 }"#.into(),
            Some("image_dir:/data/frames".into()),
        ),
        (
            r#"{ kind = "v4l2", device = "/dev/video0", width_px = 640, height_px = 480, fps = 30.0 }"#.into(),
            Some("v4l2:/dev/video0".into()),
        ),
        (r#"{ kind = "none" }"#.into(), None),
    ];
    if cfg!(feature = "gstreamer") {
        cases.push((
            r#"{ kind = "video_file", path = "/data/flight.mp4" }"#.into(),
            Some("video_file:/data/flight.mp4".into()),
        ));
        cases.push((
            r#"{ kind = "gstreamer", pipeline = "videotestsrc ! appsink name=aircap" }"#.into(),
            Some("gstreamer:videotestsrc ! appsink name=aircap".into()),
        ));
    }
    for (source, want) in cases {
        let cfg = parse(&source).unwrap();
        let built = source_from_config(&cfg.camera, &session, &keys, MavId(1)).unwrap();
        match (built, want) {
            (Some(s), Some(prefix)) => assert!(s.name().starts_with(&prefix), "{source}: {}", s.name()),
            (None, None) => {}
            (b, w) => panic!("{source}: built {:?}, wanted {w:?}", b.map(|s| s.name())),
        }
    }
    session.close().await.unwrap();
}
