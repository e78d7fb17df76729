//! `--fit-hz`: Step 3 at a lower frame rate than the recordings. The reference camera's images
//! are taken one per slot of `1/hz` seconds on a grid from the session start (the first image
//! with a person box in each slot), each other camera's nearest image with a person box within
//! `max_offset_s` joins it; only these images get 2D keypoints, the costliest stage. The slots
//! are fixed to the session, so every range and shard picks the same images. The detector and
//! Step 2 still see every frame.

use std::collections::BTreeSet;

use aircap_protocol::Timestamp;

use super::step2::RefinedImage;

/// The images Step 3 uses at `hz` (all of them when `hz` is `None`).
pub fn select(
    images: &[RefinedImage],
    reference: usize,
    session_start: Timestamp,
    hz: Option<f64>,
    max_offset_s: f64,
) -> Vec<RefinedImage> {
    let Some(hz) = hz.filter(|h| h.is_finite() && *h > 0.0) else {
        return images.to_vec();
    };
    let slot_ns = ((1e9 / hz).round() as i64).max(1);
    let mut with_box: Vec<&RefinedImage> = images.iter().filter(|i| i.person_box.is_some()).collect();
    with_box.sort_by_key(|i| (i.stamp, i.mav_index));
    let mut slots = BTreeSet::new();
    let chosen: Vec<Timestamp> = with_box
        .iter()
        .filter(|i| i.mav_index == reference)
        .filter(|i| slots.insert((i.stamp.as_nanos() - session_start.as_nanos()).div_euclid(slot_ns)))
        .map(|i| i.stamp)
        .collect();
    let max_ns = (max_offset_s * 1e9).round() as i64;
    let mut keep: BTreeSet<(usize, Timestamp)> = chosen.iter().map(|t| (reference, *t)).collect();
    let cameras: BTreeSet<usize> = with_box.iter().map(|i| i.mav_index).collect();
    for c in cameras.into_iter().filter(|c| *c != reference) {
        let mine: Vec<Timestamp> = with_box.iter().filter(|i| i.mav_index == c).map(|i| i.stamp).collect();
        for t in &chosen {
            let k = mine.partition_point(|x| x < t);
            let nearest = [k.checked_sub(1), Some(k)]
                .into_iter()
                .flatten()
                .filter_map(|k| mine.get(k))
                .min_by_key(|x| ((x.as_nanos() - t.as_nanos()).abs(), x.as_nanos()));
            if let Some(n) = nearest.filter(|n| (n.as_nanos() - t.as_nanos()).abs() <= max_ns) {
                keep.insert((c, *n));
            }
        }
    }
    images
        .iter()
        .filter(|i| keep.contains(&(i.mav_index, i.stamp)))
        .cloned()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::PixelRect;
    use aircap_protocol::frames::CameraPose;

    fn image(mav_index: usize, ms: i64, person: bool) -> RefinedImage {
        let pose = CameraPose {
            position_enu_m: nalgebra::Vector3::zeros(),
            enu_from_optical: aircap_protocol::frames::Rot::identity(),
        };
        RefinedImage {
            mav_index,
            stamp: Timestamp::from_millis(ms),
            corrected_pose: pose,
            believed_pose: pose,
            roi: None,
            person_box: person.then_some(PixelRect {
                x_min_px: 0.0,
                y_min_px: 0.0,
                x_max_px: 10.0,
                y_max_px: 30.0,
            }),
            filtered: None,
            smoothed: None,
        }
    }

    #[test]
    fn one_reference_image_per_slot_and_the_nearest_of_each_other_camera() {
        // Reference camera 0 at 35 Hz-ish (every 28 ms), camera 1 offset by 10 ms; 10 Hz.
        let mut images = Vec::new();
        for k in 0..36 {
            images.push(image(0, 1000 + 28 * k, k != 4)); // one image without a person
            images.push(image(1, 1010 + 28 * k, true));
        }
        let got = select(&images, 0, Timestamp::from_millis(1000), Some(10.0), 0.1);
        let refs: Vec<i64> = got
            .iter()
            .filter(|i| i.mav_index == 0)
            .map(|i| i.stamp.as_nanos() / 1_000_000)
            .collect();
        // Slots of 100 ms from 1000: the first image with a person in each.
        assert_eq!(refs, [1000, 1140, 1224, 1308, 1420, 1504, 1616, 1700, 1812, 1924]);
        let others: Vec<i64> = got
            .iter()
            .filter(|i| i.mav_index == 1)
            .map(|i| i.stamp.as_nanos() / 1_000_000)
            .collect();
        assert_eq!(others.len(), refs.len());
        for (r, o) in refs.iter().zip(&others) {
            assert_eq!(o - r, 10, "the nearest: 10 ms after");
        }
        assert_eq!(
            select(&images, 0, Timestamp::from_millis(1000), None, 0.1).len(),
            images.len()
        );
        // Shifting what the caller holds (a shard's hull) does not move the slots.
        let tail: Vec<RefinedImage> = images
            .iter()
            .filter(|i| i.stamp.as_nanos() >= 1_400_000_000)
            .cloned()
            .collect();
        let got_tail = select(&tail, 0, Timestamp::from_millis(1000), Some(10.0), 0.1);
        let tail_refs: Vec<i64> = got_tail
            .iter()
            .filter(|i| i.mav_index == 0)
            .map(|i| i.stamp.as_nanos() / 1_000_000)
            .collect();
        assert_eq!(
            tail_refs,
            refs.iter().copied().filter(|&t| t >= 1400).collect::<Vec<_>>()
        );
    }
}
