//! The pure conversions camera sources use: capture clock → UNIX time, YUYV → RGB against
//! known BT.601 pixels, and row unpadding.

use aircap_companion::camera::clock::{ClockError, ClockOffset, pipeline_clock_ns, timeval_to_ns};
use aircap_companion::camera::packing::{PackingError, pack_rows};
use aircap_companion::camera::yuyv::{YuyvError, ycbcr_to_rgb, yuyv_to_rgb8};
use aircap_protocol::Timestamp;

const UNIX_2026_NS: i64 = 1_797_000_000_000_000_000;

#[test]
fn offset_uses_the_midpoint_of_the_source_readings() {
    // Source clock read at 1000 and 1400 ns around a UNIX reading: the UNIX reading lies at 1200.
    let o = ClockOffset::from_readings(1_000, UNIX_2026_NS, 1_400).unwrap();
    assert_eq!(o.unix_minus_source_ns, UNIX_2026_NS - 1_200);
    assert_eq!(o.half_window_ns, 200);
    // A frame captured 5 ms (source clock) before the reading is 5 ms before it in UNIX time.
    let o = ClockOffset::from_readings(10_000_000_000, UNIX_2026_NS, 10_000_000_000).unwrap();
    assert_eq!(
        o.to_unix(9_995_000_000).unwrap(),
        Timestamp::from_nanos(UNIX_2026_NS - 5_000_000)
    );
    assert_eq!(o.to_unix(10_000_000_000).unwrap(), Timestamp::from_nanos(UNIX_2026_NS));
}

#[test]
fn backwards_source_readings_and_out_of_range_stamps_are_errors() {
    assert_eq!(
        ClockOffset::from_readings(2_000, UNIX_2026_NS, 1_000),
        Err(ClockError::NonMonotonicReading {
            before_ns: 2_000,
            after_ns: 1_000
        })
    );
    // A UNIX clock at 1970 + 1 s and a source at 10 s: a stamp from source time 0 is before 1970.
    let o = ClockOffset::from_readings(10_000_000_000, 1_000_000_000, 10_000_000_000).unwrap();
    assert!(matches!(o.to_unix(0), Err(ClockError::OutOfRange { .. })));
    let o = ClockOffset::from_readings(0, i64::MAX, 0).unwrap();
    assert!(matches!(o.to_unix(u64::MAX), Err(ClockError::OutOfRange { .. })));
}

#[test]
fn timevals_and_pipeline_times_convert_exactly() {
    assert_eq!(timeval_to_ns(12, 345_678).unwrap(), 12_345_678_000);
    assert_eq!(timeval_to_ns(0, 0).unwrap(), 0);
    assert!(timeval_to_ns(-1, 0).is_err());
    assert!(timeval_to_ns(1, 1_000_000).is_err());
    assert!(timeval_to_ns(1, -1).is_err());
    assert_eq!(pipeline_clock_ns(7_000_000_000, 33_333_333).unwrap(), 7_033_333_333);
    assert!(pipeline_clock_ns(u64::MAX, 1).is_err());
}

#[test]
fn bt601_limited_range_reference_pixels() {
    assert_eq!(ycbcr_to_rgb(16, 128, 128), [0, 0, 0]);
    assert_eq!(ycbcr_to_rgb(235, 128, 128), [255, 255, 255]);
    assert_eq!(ycbcr_to_rgb(126, 128, 128), [128, 128, 128]);
    // The 100 % colour bars of BT.601 (Y, Cb, Cr) → saturated RGB, within rounding.
    let bars: [((u8, u8, u8), [u8; 3]); 4] = [
        ((81, 90, 240), [255, 0, 0]),
        ((145, 54, 34), [0, 255, 0]),
        ((41, 240, 110), [0, 0, 255]),
        ((210, 16, 146), [255, 255, 0]),
    ];
    for ((y, cb, cr), want) in bars {
        let got = ycbcr_to_rgb(y, cb, cr);
        for c in 0..3 {
            assert!(
                (got[c] as i32 - want[c] as i32).abs() <= 2,
                "{y},{cb},{cr}: {got:?} vs {want:?}"
            );
        }
    }
}

#[test]
fn yuyv_pairs_share_chroma_and_stride_padding_is_skipped() {
    // 2×2 image, stride 6 (2 bytes of padding per row): row 0 black|white, row 1 red-ish pair.
    let src = [
        16, 128, 235, 128, 0xEE, 0xEE, //
        81, 90, 81, 240, 0xEE, 0xEE,
    ];
    let rgb = yuyv_to_rgb8(&src, 2, 2, 6).unwrap();
    assert_eq!(rgb.len(), 2 * 2 * 3);
    assert_eq!(&rgb[0..6], &[0, 0, 0, 255, 255, 255]);
    assert_eq!(&rgb[6..9], &ycbcr_to_rgb(81, 90, 240));
    assert_eq!(&rgb[9..12], &ycbcr_to_rgb(81, 90, 240));
    // The last row need not carry its padding.
    assert!(yuyv_to_rgb8(&src[..10], 2, 2, 6).is_ok());
    assert!(matches!(
        yuyv_to_rgb8(&src[..9], 2, 2, 6),
        Err(YuyvError::ShortBuffer { .. })
    ));
    assert!(matches!(yuyv_to_rgb8(&src, 3, 2, 6), Err(YuyvError::OddWidth { .. })));
    assert!(matches!(
        yuyv_to_rgb8(&src, 2, 2, 3),
        Err(YuyvError::ShortStride { .. })
    ));
}

#[test]
fn pack_rows_removes_padding_and_checks_sizes() {
    let src = [1, 2, 3, 0, 4, 5, 6, 0];
    assert_eq!(pack_rows(&src, 3, 4, 2).unwrap(), vec![1, 2, 3, 4, 5, 6]);
    assert_eq!(pack_rows(&src[..7], 3, 4, 2).unwrap(), vec![1, 2, 3, 4, 5, 6]);
    assert_eq!(pack_rows(&src, 4, 4, 2).unwrap(), src.to_vec());
    assert!(matches!(
        pack_rows(&src[..6], 3, 4, 2),
        Err(PackingError::ShortBuffer { .. })
    ));
    assert!(matches!(
        pack_rows(&src, 5, 4, 2),
        Err(PackingError::ShortStride { .. })
    ));
}
