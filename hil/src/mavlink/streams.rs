//! Which telemetry messages a link streams and when, like ArduPilot: nothing but HEARTBEAT until
//! a ground station or companion asks (SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM); like PX4
//! ([`StreamScheduler::new_px4`]): its default set streams from the start.

use std::collections::BTreeMap;

pub const HEARTBEAT: u32 = 0;
pub const SYS_STATUS: u32 = 1;
pub const GPS_RAW_INT: u32 = 24;
pub const ATTITUDE: u32 = 30;
pub const LOCAL_POSITION_NED: u32 = 32;
pub const GLOBAL_POSITION_INT: u32 = 33;
pub const GPS_GLOBAL_ORIGIN: u32 = 49;
pub const BATTERY_STATUS: u32 = 147;
pub const HOME_POSITION: u32 = 242;
/// The landed state (ArduCopter from `land_complete`, PX4 from its land detector).
pub const EXTENDED_SYS_STATE: u32 = 245;

/// Messages this autopilot can stream.
pub const STREAMABLE: [u32; 10] = [
    HEARTBEAT,
    SYS_STATUS,
    GPS_RAW_INT,
    ATTITUDE,
    LOCAL_POSITION_NED,
    GLOBAL_POSITION_INT,
    GPS_GLOBAL_ORIGIN,
    BATTERY_STATUS,
    HOME_POSITION,
    EXTENDED_SYS_STATE,
];

/// PX4's default streams (message id, Hz) on an onboard link, for the messages we have.
pub const PX4_DEFAULT_STREAMS: [(u32, f64); 9] = [
    (HEARTBEAT, 1.0),
    (SYS_STATUS, 5.0),
    (GPS_RAW_INT, 5.0),
    (ATTITUDE, 100.0),
    (LOCAL_POSITION_NED, 30.0),
    (GLOBAL_POSITION_INT, 50.0),
    (BATTERY_STATUS, 0.5),
    (HOME_POSITION, 0.5),
    (EXTENDED_SYS_STATE, 1.0),
];

/// Fastest stream: the physics step rate.
pub const MAX_RATE_HZ: f64 = 400.0;

/// The rate used for "interval 0" (the default rate).
fn default_rate_hz(msg_id: u32) -> f64 {
    match msg_id {
        HEARTBEAT | EXTENDED_SYS_STATE => 1.0,
        ATTITUDE | LOCAL_POSITION_NED | GLOBAL_POSITION_INT => 10.0,
        GPS_RAW_INT => 5.0,
        SYS_STATUS | BATTERY_STATUS => 2.0,
        _ => 0.2,
    }
}

/// The legacy REQUEST_DATA_STREAM groups, as ArduPilot fills them (for what we have).
pub fn data_stream_group(stream_id: u8) -> &'static [u32] {
    match stream_id {
        0 => &[
            SYS_STATUS,
            GPS_RAW_INT,
            ATTITUDE,
            LOCAL_POSITION_NED,
            GLOBAL_POSITION_INT,
            BATTERY_STATUS,
        ],
        2 => &[SYS_STATUS, GPS_RAW_INT],
        6 => &[GLOBAL_POSITION_INT, LOCAL_POSITION_NED],
        10 => &[ATTITUDE],
        12 => &[BATTERY_STATUS],
        _ => &[],
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StreamError {
    #[error("message id {0} cannot be streamed by this autopilot")]
    NotStreamable(u32),
    #[error("invalid interval {0} µs")]
    BadInterval(f64),
}

#[derive(Debug, Clone)]
pub struct StreamScheduler {
    /// msg id → (interval, next due time), ns.
    streams: BTreeMap<u32, (i64, i64)>,
}

impl StreamScheduler {
    pub fn new(now_ns: i64) -> Self {
        let mut streams = BTreeMap::new();
        streams.insert(HEARTBEAT, (1_000_000_000, now_ns));
        StreamScheduler { streams }
    }

    /// PX4 streams a default message set on every link without being asked (its onboard link
    /// profile; rates of PX4's `MAVLINK_MODE_ONBOARD`, for the messages this simulator has).
    /// SET_MESSAGE_INTERVAL changes them as usual.
    pub fn new_px4(now_ns: i64) -> Self {
        let mut s = Self::new(now_ns);
        for (id, rate_hz) in PX4_DEFAULT_STREAMS {
            s.set_rate(id, rate_hz, now_ns);
        }
        s
    }

    fn set_rate(&mut self, msg_id: u32, rate_hz: f64, now_ns: i64) {
        if rate_hz <= 0.0 {
            self.streams.remove(&msg_id);
            return;
        }
        let interval = (1e9 / rate_hz.min(MAX_RATE_HZ)).round() as i64;
        self.streams.insert(msg_id, (interval, now_ns));
    }

    /// SET_MESSAGE_INTERVAL semantics: −1 disables, 0 restores the default rate, else µs.
    pub fn set_message_interval(&mut self, msg_id: u32, interval_us: f64, now_ns: i64) -> Result<(), StreamError> {
        if !STREAMABLE.contains(&msg_id) {
            return Err(StreamError::NotStreamable(msg_id));
        }
        if !interval_us.is_finite() || (interval_us < 0.0 && interval_us != -1.0) {
            return Err(StreamError::BadInterval(interval_us));
        }
        let rate = if interval_us == -1.0 {
            0.0
        } else if interval_us == 0.0 {
            default_rate_hz(msg_id)
        } else {
            1e6 / interval_us
        };
        self.set_rate(msg_id, rate, now_ns);
        Ok(())
    }

    /// REQUEST_DATA_STREAM semantics: a group at a rate, or stopped.
    pub fn request_data_stream(&mut self, stream_id: u8, rate_hz: u16, start: bool, now_ns: i64) {
        let rate = if start { rate_hz as f64 } else { 0.0 };
        for id in data_stream_group(stream_id) {
            self.set_rate(*id, rate, now_ns);
        }
    }

    pub fn interval_ns(&self, msg_id: u32) -> Option<i64> {
        self.streams.get(&msg_id).map(|s| s.0)
    }

    /// Messages due at `now_ns` (each at most once per call; missed slots are skipped, not queued).
    pub fn due(&mut self, now_ns: i64) -> Vec<u32> {
        let mut out = Vec::new();
        for (id, (interval, next)) in self.streams.iter_mut() {
            if now_ns >= *next {
                out.push(*id);
                *next += *interval;
                if *next <= now_ns {
                    *next = now_ns + *interval;
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(s: &mut StreamScheduler, id: u32, from: i64, seconds: i64) -> usize {
        (0..seconds * 400)
            .map(|k| from + k * 2_500_000)
            .filter(|t| s.due(*t).contains(&id))
            .count()
    }

    #[test]
    fn only_heartbeat_until_requested() {
        let mut s = StreamScheduler::new(0);
        let mut seen = std::collections::BTreeSet::new();
        for k in 0..4000 {
            seen.extend(s.due(k * 2_500_000));
        }
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![HEARTBEAT]);
    }

    #[test]
    fn intervals_rates_and_disabling() {
        let mut s = StreamScheduler::new(0);
        s.set_message_interval(ATTITUDE, 20_000.0, 0).unwrap();
        assert_eq!(count(&mut s, ATTITUDE, 0, 2), 100);
        s.set_message_interval(ATTITUDE, -1.0, 2_000_000_000).unwrap();
        assert_eq!(count(&mut s, ATTITUDE, 2_000_000_000, 1), 0);
        s.set_message_interval(GLOBAL_POSITION_INT, 0.0, 0).unwrap();
        assert_eq!(s.interval_ns(GLOBAL_POSITION_INT), Some(100_000_000));
        // Faster than the physics rate is capped.
        s.set_message_interval(LOCAL_POSITION_NED, 100.0, 0).unwrap();
        assert_eq!(s.interval_ns(LOCAL_POSITION_NED), Some(2_500_000));
        assert_eq!(
            s.set_message_interval(77, 1000.0, 0),
            Err(StreamError::NotStreamable(77))
        );
        assert!(s.set_message_interval(ATTITUDE, -5.0, 0).is_err());
    }

    #[test]
    fn data_stream_groups() {
        let mut s = StreamScheduler::new(0);
        s.request_data_stream(6, 50, true, 0);
        assert_eq!(s.interval_ns(GLOBAL_POSITION_INT), Some(20_000_000));
        assert_eq!(s.interval_ns(LOCAL_POSITION_NED), Some(20_000_000));
        assert_eq!(s.interval_ns(ATTITUDE), None);
        s.request_data_stream(0, 4, false, 0);
        assert_eq!(s.interval_ns(GLOBAL_POSITION_INT), None);
    }
}
