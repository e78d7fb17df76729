//! A fit's part: everything the outputs and the report are made from, for one range of one
//! session (`part.json` in every run's folder). `aircap-gs merge` combines the parts of a
//! session that ran as separate processes (`--shard K/N` or `--range`, e.g. a cluster array job)
//! into one, then writes the outputs as a single run would. Pure: data in, data out; the files
//! are read and written by the job.
//!
//! Merging is exact, not approximate: every part ran Step 2 over the same window and fitted
//! whole [`super::blocks`], so a frame's result does not depend on the part it came from.

use std::collections::BTreeSet;

use aircap_protocol::Timestamp;
use serde::{Deserialize, Serialize};

use crate::fit::{FrameFit, FrameObservation};

use super::mcap_stream::Skipped;
use super::range::TimeRange;
use super::report::StageTime;
use super::step2::Step2Result;

/// Bumped when the file's meaning changes; parts of another format are refused.
pub const PART_FORMAT: u32 = 1;

/// What must agree for parts to merge: the session and every setting that changes a result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartSettings {
    pub session_start_ns: i64,
    /// The MAV recordings' file names.
    pub recordings: Vec<String>,
    pub body_model: String,
    pub keypoints: Vec<String>,
    pub block_s: f64,
    pub overlap_s: f64,
    pub max_offset_s: f64,
    pub ground: String,
    /// Step 2's window beyond the range; `None` = the whole session.
    pub step2_margin_s: Option<f64>,
    /// `--fit-hz`; `None` = every image.
    pub fit_hz: Option<f64>,
    pub reference: Option<String>,
}

/// One variant's kept frames, in time order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartVariant {
    pub name: String,
    pub frames: Vec<FrameObservation>,
    pub fits: Vec<FrameFit>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitPart {
    pub format: u32,
    pub settings: PartSettings,
    /// The kept range (ends included; `None` = open).
    pub range_start: Option<Timestamp>,
    pub range_end: Option<Timestamp>,
    pub detector: String,
    pub prior: String,
    pub ground_height_m: Option<f64>,
    /// Step 2 over its window; `images` only those inside the range. The counters are the
    /// window's (the same in every part of one session).
    pub step2: Step2Result,
    pub variants: Vec<PartVariant>,
    pub skipped: Vec<Skipped>,
    /// Keypoint crops from the cache / computed.
    pub cache: (usize, usize),
    pub images_without_pose: usize,
    pub stages: Vec<StageTime>,
    /// How many parts this one was merged from (1 for a run).
    pub merged_from: usize,
}

/// A part file: these 8 bytes, the format (u32, little-endian), then the part in postcard
/// (binary, every f64 bit for bit — a merge must equal the single run exactly, and a JSON float
/// may not survive its text exactly).
const MAGIC: &[u8; 8] = b"AIRCAPPT";

impl FitPart {
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&PART_FORMAT.to_le_bytes());
        // Serialising plain data to a Vec cannot fail.
        out.extend(postcard::to_stdvec(self).unwrap_or_default());
        out
    }

    /// Reads a part file's bytes; the error says what is wrong with them.
    pub fn from_bytes(b: &[u8]) -> Result<FitPart, String> {
        if b.len() < 12 || &b[..8] != MAGIC {
            return Err("not an aircap-gs fit part (no part header)".into());
        }
        let format = u32::from_le_bytes([b[8], b[9], b[10], b[11]]);
        if format != PART_FORMAT {
            return Err(format!("part format {format}, this build reads format {PART_FORMAT}"));
        }
        postcard::from_bytes(&b[12..]).map_err(|e| format!("damaged part ({} bytes): {e}", b.len()))
    }

    pub fn range(&self) -> TimeRange {
        TimeRange {
            start: self.range_start,
            end: self.range_end,
        }
    }
}

/// Why parts cannot merge; `part` is the index in the list given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MergeError {
    #[error("no parts to merge")]
    Empty,
    #[error("part {part}: format {found}, this build reads format {PART_FORMAT}")]
    Format { part: usize, found: u32 },
    #[error(
        "part {part} differs from part 0 in {field}: {a} vs {b} (a part of another session or run with other settings)"
    )]
    Settings {
        part: usize,
        field: &'static str,
        a: String,
        b: String,
    },
    #[error("the parts leave a gap: nothing covers {from_s:.3}..{to_s:.3} s (a missing shard?)")]
    Gap { from_s: f64, to_s: f64 },
}

fn first_difference(a: &PartSettings, b: &PartSettings) -> Option<(&'static str, String, String)> {
    let d = |field: &'static str, x: String, y: String| (x != y).then_some((field, x, y));
    d(
        "session start",
        a.session_start_ns.to_string(),
        b.session_start_ns.to_string(),
    )
    .or_else(|| d("recordings", a.recordings.join(","), b.recordings.join(",")))
    .or_else(|| d("body model", a.body_model.clone(), b.body_model.clone()))
    .or_else(|| d("keypoint families", a.keypoints.join(","), b.keypoints.join(",")))
    .or_else(|| d("--block-s", a.block_s.to_string(), b.block_s.to_string()))
    .or_else(|| d("--overlap-s", a.overlap_s.to_string(), b.overlap_s.to_string()))
    .or_else(|| d("--max-offset-s", a.max_offset_s.to_string(), b.max_offset_s.to_string()))
    .or_else(|| d("--ground", a.ground.clone(), b.ground.clone()))
    .or_else(|| {
        d(
            "--step2-margin-s",
            format!("{:?}", a.step2_margin_s),
            format!("{:?}", b.step2_margin_s),
        )
    })
    .or_else(|| d("--fit-hz", format!("{:?}", a.fit_hz), format!("{:?}", b.fit_hz)))
    .or_else(|| d("reference", format!("{:?}", a.reference), format!("{:?}", b.reference)))
}

/// Combines parts of one session into one: frames and images in time order (a frame kept by
/// two parts — overlapping ranges — once), the range their union, stage times and counts
/// summed. Refuses parts of other sessions/settings and parts that leave a gap.
pub fn merge(parts: Vec<FitPart>) -> Result<FitPart, MergeError> {
    let Some(first) = parts.first() else {
        return Err(MergeError::Empty);
    };
    for (i, p) in parts.iter().enumerate() {
        if p.format != PART_FORMAT {
            return Err(MergeError::Format {
                part: i,
                found: p.format,
            });
        }
        if let Some((field, a, b)) = first_difference(&first.settings, &p.settings) {
            return Err(MergeError::Settings { part: i, field, a, b });
        }
        let (a, b) = (
            first.variants.iter().map(|v| v.name.as_str()).collect::<Vec<_>>(),
            p.variants.iter().map(|v| v.name.as_str()).collect::<Vec<_>>(),
        );
        if a != b {
            return Err(MergeError::Settings {
                part: i,
                field: "variants",
                a: a.join(","),
                b: b.join(","),
            });
        }
    }
    let start = Timestamp(first.settings.session_start_ns);
    // Coverage: ranges sorted by start must touch or overlap (ends are included: the next
    // may start 1 ns after).
    let mut order: Vec<usize> = (0..parts.len()).collect();
    order.sort_by_key(|&i| (parts[i].range_start.map_or(i64::MIN, |t| t.as_nanos()), i));
    let mut reach: Option<Option<Timestamp>> = None; // Some(None) = open end reached
    for &i in &order {
        let p = &parts[i];
        if let Some(Some(end)) = reach
            && let Some(s) = p.range_start
            && s.as_nanos() > end.as_nanos() + 1
        {
            return Err(MergeError::Gap {
                from_s: end.seconds_since(start),
                to_s: s.seconds_since(start),
            });
        }
        reach = match (reach, p.range_end) {
            (Some(None), _) | (_, None) => Some(None),
            (Some(Some(a)), Some(b)) => Some(Some(a.max(b))),
            (None, Some(b)) => Some(Some(b)),
        };
    }
    let sorted: Vec<&FitPart> = order.iter().map(|&i| &parts[i]).collect();
    let range_start = if sorted.iter().any(|p| p.range_start.is_none()) {
        None
    } else {
        sorted.iter().filter_map(|p| p.range_start).min()
    };
    let range_end = match reach {
        Some(Some(e)) => Some(e),
        _ => None,
    };

    let mut variants = Vec::new();
    for (k, v0) in first.variants.iter().enumerate() {
        let mut all: Vec<(&FrameObservation, &FrameFit)> = sorted
            .iter()
            .flat_map(|p| p.variants[k].frames.iter().zip(&p.variants[k].fits))
            .collect();
        // Stable: of a frame kept twice, the part with the earlier range wins.
        all.sort_by_key(|(f, _)| f.timestamp);
        all.dedup_by_key(|(f, _)| f.timestamp);
        let (frames, fits) = all.into_iter().map(|(f, x)| (f.clone(), x.clone())).unzip();
        variants.push(PartVariant {
            name: v0.name.clone(),
            frames,
            fits,
        });
    }
    let mut images: Vec<_> = sorted.iter().flat_map(|p| p.step2.images.iter().cloned()).collect();
    images.sort_by_key(|i| (i.stamp, i.mav_index));
    images.dedup_by_key(|i| (i.stamp, i.mav_index));
    let mut step2 = first.step2.clone();
    step2.images = images;

    let mut seen = BTreeSet::new();
    let skipped = sorted
        .iter()
        .flat_map(|p| p.skipped.iter())
        .filter(|s| seen.insert(s.to_string()))
        .cloned()
        .collect();
    let mut stages: Vec<StageTime> = Vec::new();
    for p in &sorted {
        for s in &p.stages {
            match stages.iter_mut().find(|x| x.stage == s.stage) {
                Some(x) => {
                    x.items += s.items;
                    x.seconds += s.seconds;
                }
                None => stages.push(s.clone()),
            }
        }
    }
    Ok(FitPart {
        format: PART_FORMAT,
        settings: first.settings.clone(),
        range_start,
        range_end,
        detector: first.detector.clone(),
        prior: first.prior.clone(),
        ground_height_m: first.ground_height_m,
        step2,
        variants,
        skipped,
        cache: sorted.iter().fold((0, 0), |(h, m), p| (h + p.cache.0, m + p.cache.1)),
        images_without_pose: sorted.iter().map(|p| p.images_without_pose).sum(),
        stages,
        merged_from: sorted.iter().map(|p| p.merged_from).sum(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::params::FrameState;
    use aircap_body::{BodyPose, Shape};
    use nalgebra::Vector3;

    fn settings() -> PartSettings {
        PartSettings {
            session_start_ns: 0,
            recordings: vec!["s_mav1.mcap".into()],
            body_model: "embedded".into(),
            keypoints: vec!["blazepose_full".into()],
            block_s: 10.0,
            overlap_s: 2.0,
            max_offset_s: 0.1,
            ground: "None".into(),
            step2_margin_s: None,
            fit_hz: None,
            reference: None,
        }
    }

    fn fit(x: f64) -> FrameFit {
        FrameFit {
            state: FrameState {
                pose: BodyPose {
                    root_translation_m: Vector3::new(x, 0.0, 0.0),
                    joint_axis_angle: vec![Vector3::zeros(); 2],
                },
                shape: Shape(vec![0.1]),
                cameras: Vec::new(),
                latent: Vec::new(),
            },
            cost: 1.0,
            informative_views: 2,
            keypoints: 30,
            low_confidence: false,
            iterations: 4,
        }
    }

    /// A part keeping frames at the given seconds.
    fn part(range: (Option<i64>, Option<i64>), secs: &[i64]) -> FitPart {
        let frames = secs
            .iter()
            .map(|&s| FrameObservation {
                timestamp: Timestamp::from_millis(s * 1000),
                views: Vec::new(),
            })
            .collect();
        FitPart {
            format: PART_FORMAT,
            settings: settings(),
            range_start: range.0.map(Timestamp::from_millis),
            range_end: range.1.map(Timestamp::from_millis),
            detector: "ssd".into(),
            prior: "p".into(),
            ground_height_m: None,
            step2: Step2Result {
                images: Vec::new(),
                measurements: 5,
                accepted: 4,
                gated: 1,
                unprojectable: 0,
            },
            variants: vec![PartVariant {
                name: "step3 sequence".into(),
                frames,
                fits: secs.iter().map(|&s| fit(s as f64)).collect(),
            }],
            skipped: Vec::new(),
            cache: (1, 2),
            images_without_pose: 1,
            stages: vec![StageTime::new("fit", 3, "frame fits", 1.5)],
            merged_from: 1,
        }
    }

    #[test]
    fn parts_merge_in_time_order_whatever_order_they_come_in() {
        let a = part((Some(0), Some(10_000)), &[1, 5, 9]);
        let b = part((Some(10_000), Some(20_000)), &[10, 15]);
        let c = part((Some(20_000), None), &[20, 30]);
        let m = merge(vec![c.clone(), a.clone(), b.clone()]).unwrap();
        let secs: Vec<f64> = m.variants[0]
            .fits
            .iter()
            .map(|f| f.state.pose.root_translation_m.x)
            .collect();
        assert_eq!(secs, [1.0, 5.0, 9.0, 10.0, 15.0, 20.0, 30.0]);
        assert_eq!((m.range_start, m.range_end), (Some(Timestamp::from_millis(0)), None));
        assert_eq!((m.cache, m.images_without_pose, m.merged_from), ((3, 6), 3, 3));
        assert_eq!((m.stages[0].items, m.stages[0].seconds), (9, 4.5));
        // Merging a merge with nothing new is the same merge.
        assert_eq!(merge(vec![m.clone()]).unwrap(), m);
    }

    #[test]
    fn overlapping_ranges_keep_a_frame_once_and_gaps_or_foreign_parts_are_refused() {
        let a = part((Some(0), Some(20_000)), &[5, 20]);
        let b = part((Some(20_000), Some(40_000)), &[20, 30]);
        let m = merge(vec![a.clone(), b.clone()]).unwrap();
        assert_eq!(m.variants[0].frames.len(), 3);
        let far = part((Some(25_000), Some(40_000)), &[30]);
        let e = merge(vec![a.clone(), far]).unwrap_err();
        assert!(
            matches!(e, MergeError::Gap { from_s, to_s } if (from_s - 20.0).abs() < 1e-9 && (to_s - 25.0).abs() < 1e-9),
            "{e}"
        );
        let mut other = b.clone();
        other.settings.block_s = 5.0;
        let e = merge(vec![a.clone(), other]).unwrap_err().to_string();
        assert!(e.contains("--block-s") && e.contains("part 1"), "{e}");
        let mut old = b;
        old.format = 0;
        assert!(matches!(
            merge(vec![a, old]),
            Err(MergeError::Format { part: 1, found: 0 })
        ));
        assert_eq!(merge(Vec::new()), Err(MergeError::Empty));
    }

    #[test]
    fn a_part_survives_its_file_bit_for_bit_and_damage_is_named() {
        let mut p = part((Some(0), None), &[1, 2]);
        p.variants[0].fits[1].cost = f64::INFINITY; // a frame that did not fit
        p.variants[0].fits[0].state.pose.root_translation_m.y = 0.1 + 0.2; // not a short decimal
        let bytes = p.to_bytes();
        assert_eq!(FitPart::from_bytes(&bytes).unwrap(), p);
        assert!(FitPart::from_bytes(b"{\"json\": 1}").unwrap_err().contains("header"));
        let e = FitPart::from_bytes(&bytes[..bytes.len() / 2]).unwrap_err();
        assert!(e.contains("damaged"), "{e}");
        let mut other = bytes.clone();
        other[8] = 9;
        assert!(FitPart::from_bytes(&other).unwrap_err().contains("format 9"));
    }
}
