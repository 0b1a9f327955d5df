//! The demonstrator's finger opening over a demo: a robot demo's gripper width channel, or a
//! hand's thumb-tip to index-tip distance. A held object is let go where the fingers open
//! ([`OpeningTrack::release_after`]), which the object's tracked pose shows only late (a
//! tracker dragged along by the fingers) or early (a pose lost in the occlusion).

use std::path::Path;

use crate::ingest::{ChannelMap, FrameReader, IngestError};

/// MediaPipe indices of the thumb and index finger tips.
const THUMB_TIP: usize = 4;
const INDEX_TIP: usize = 8;
/// The fingers are opening once they are this much wider than their narrowest while holding (m).
pub const RELEASE_OPENING_M: f64 = 0.003;

/// The opening (m) frame by frame; frames without a reading are absent.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OpeningTrack {
    pub frames: Vec<u32>,
    pub opening_m: Vec<f64>,
}

impl OpeningTrack {
    /// `(frame, opening)` pairs in frame order.
    pub fn from_pairs(pairs: impl IntoIterator<Item = (u32, f64)>) -> Self {
        let mut pairs: Vec<(u32, f64)> = pairs.into_iter().filter(|(_, w)| w.is_finite()).collect();
        pairs.sort_by_key(|(f, _)| *f);
        pairs.dedup_by_key(|(f, _)| *f);
        Self {
            frames: pairs.iter().map(|(f, _)| *f).collect(),
            opening_m: pairs.iter().map(|(_, w)| *w).collect(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The last frame the fingers still hold after `grasp_frame`: the frame before the opening
    /// first grows `RELEASE_OPENING_M` past its narrowest since the grasp. `None` when the
    /// fingers never open again, or the track has no reading after the grasp.
    pub fn release_after(&self, grasp_frame: u32) -> Option<u32> {
        let mut narrowest = f64::INFINITY;
        let mut last_held = None;
        for (f, w) in self.frames.iter().zip(&self.opening_m) {
            if *f < grasp_frame {
                continue;
            }
            if *w > narrowest + RELEASE_OPENING_M {
                return last_held;
            }
            narrowest = narrowest.min(*w);
            last_held = Some(*f);
        }
        None
    }

    /// The last frame the fingers hold after `grasp_frame`: the release
    /// ([`Self::release_after`]), or, when they never open again, the last reading (the
    /// recording ends with the object still held). `None` without a reading after the grasp.
    pub fn held_until(&self, grasp_frame: u32) -> Option<u32> {
        self.release_after(grasp_frame).or_else(|| {
            self.frames
                .last()
                .copied()
                .filter(|&last| last >= grasp_frame)
        })
    }
}

/// The opening track of a recording: its gripper width channel, else its hand keypoints;
/// `None` when it has neither.
pub fn read_opening_track(
    path: &Path,
    channels: &ChannelMap,
) -> Result<Option<OpeningTrack>, IngestError> {
    let mut pairs = Vec::new();
    for frame in FrameReader::open(path, channels.clone(), false)?.without_color() {
        let frame = frame?;
        let Ok(index) = u32::try_from(frame.index) else {
            break;
        };
        let opening = frame.gripper_width_m.or_else(|| {
            let k = frame.hand_keypoints_in_camera.as_ref()?;
            Some((k.get(THUMB_TIP)? - k.get(INDEX_TIP)?).norm())
        });
        if let Some(w) = opening {
            pairs.push((index, w));
        }
    }
    let track = OpeningTrack::from_pairs(pairs);
    Ok((!track.is_empty()).then_some(track))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_release_is_the_last_frame_before_the_fingers_open() {
        // Open 80 mm, closing onto a 56 mm fruit by frame 3, held to frame 7, opening from 8.
        let widths = [
            0.08, 0.07, 0.06, 0.056, 0.0555, 0.0556, 0.0555, 0.0556, 0.062, 0.08,
        ];
        let track =
            OpeningTrack::from_pairs(widths.iter().enumerate().map(|(f, w)| (f as u32, *w)));
        assert_eq!(track.release_after(3), Some(7));
        // From a grasp frame while still closing, the closing is no opening.
        assert_eq!(track.release_after(1), Some(7));
        // Fingers that never open again: no release seen.
        let held = OpeningTrack::from_pairs((0..5).map(|f| (f, 0.05)));
        assert_eq!(held.release_after(1), None);
        assert_eq!(OpeningTrack::default().release_after(0), None);
        // … they hold it to the last reading; a release is where the fingers open.
        assert_eq!(held.held_until(1), Some(4));
        assert_eq!(track.held_until(3), Some(7));
        assert_eq!(held.held_until(9), None);
        assert_eq!(OpeningTrack::default().held_until(0), None);
    }
}
