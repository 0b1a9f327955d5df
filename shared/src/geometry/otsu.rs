//! Otsu thresholding of scalar scores (Otsu 1979, "A Threshold Selection Method from Gray-Level
//! Histograms"): the split of a histogram that maximises the between-class variance.
//!
//! FMimic applies it to the cosine similarities `SIM_V` of voxel features to the reference
//! keypoint feature, to keep the keypoint-relevant region (paper §III-C, keypoint transfer I).

use super::error::{GeometryError, GeometryResult};

/// Histogram resolution of [`otsu`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OtsuConfig {
    /// Number of equal-width bins over `[min, max]` of the scores (≥ 2).
    pub bins: usize,
}

impl Default for OtsuConfig {
    fn default() -> Self {
        Self { bins: 256 }
    }
}

/// The selected split and the two classes it makes.
#[derive(Debug, Clone, PartialEq)]
pub struct OtsuSplit {
    /// Scores `≥ threshold` form the high class (up to the bin quantisation, see [`otsu`]).
    pub threshold: f64,
    /// `above[i]` is true when `scores[i]` is in the high class.
    pub above: Vec<bool>,
    /// Mean of the scores in the low class.
    pub mean_below: f64,
    /// Mean of the scores in the high class.
    pub mean_above: f64,
    /// The maximised between-class variance `σ_B² = ω₀ ω₁ (μ₀ − μ₁)²` (on bin centres).
    pub between_class_variance: f64,
}

/// Otsu's threshold of `scores`.
///
/// Builds a histogram of `config.bins` equal bins over `[min, max]`; for every split after bin
/// `k` evaluates `σ_B²(k) = ω₀(k) ω₁(k) (μ₀(k) − μ₁(k))²` (Otsu eq. 18, on bin centres) and keeps
/// the maximum. Class membership follows the bins, so it is exact: a score is above when its bin
/// is after the split. When several consecutive splits tie (empty bins in a gap), the threshold
/// is the middle of the gap they span, so a clean bimodal set is cut half way between its modes.
///
/// Refuses an empty slice, a non-finite score, fewer than 2 bins, and scores that are all equal
/// (there is nothing to split).
pub fn otsu(scores: &[f64], config: &OtsuConfig) -> GeometryResult<OtsuSplit> {
    const WHAT: &str = "otsu";
    if scores.is_empty() {
        return Err(GeometryError::EmptyInput { what: WHAT });
    }
    if let Some(index) = scores.iter().position(|s| !s.is_finite()) {
        return Err(GeometryError::NonFinite { what: WHAT, index });
    }
    if config.bins < 2 {
        return Err(GeometryError::InvalidParameter {
            name: "bins",
            value: config.bins as f64,
            expected: "≥ 2",
        });
    }
    let (min, max) = scores
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &s| {
            (lo.min(s), hi.max(s))
        });
    if max <= min {
        return Err(GeometryError::Degenerate {
            what: WHAT,
            reason: "all scores are equal",
        });
    }

    let bins = config.bins;
    let width = (max - min) / bins as f64;
    let bin_of = |s: f64| (((s - min) / width) as usize).min(bins - 1);
    let mut histogram = vec![0usize; bins];
    for &s in scores {
        histogram[bin_of(s)] += 1;
    }
    let centre = |k: usize| min + (k as f64 + 0.5) * width;
    let total = scores.len() as f64;
    let total_sum: f64 = histogram
        .iter()
        .enumerate()
        .map(|(k, &h)| h as f64 * centre(k))
        .sum();

    // Cumulative ω₀(k) and Σ centre·count over bins 0..=k; split k = "bin k is the last low bin".
    let mut best: Option<(usize, usize, f64)> = None; // (first k, last k of the tying run, σ_B²)
    let (mut count_low, mut sum_low) = (0.0, 0.0);
    for (k, &count) in histogram.iter().enumerate().take(bins - 1) {
        count_low += count as f64;
        sum_low += count as f64 * centre(k);
        let count_high = total - count_low;
        if count_low == 0.0 || count_high == 0.0 {
            continue;
        }
        let (w0, w1) = (count_low / total, count_high / total);
        let (mu0, mu1) = (sum_low / count_low, (total_sum - sum_low) / count_high);
        let variance = w0 * w1 * (mu0 - mu1) * (mu0 - mu1);
        best = match best {
            None => Some((k, k, variance)),
            // A run of ties is the same partition (empty bins between): extend it.
            Some((first, last, v)) if count == 0 && last + 1 == k => Some((first, k, v)),
            Some((_, _, v)) if variance > v => Some((k, k, variance)),
            keep => keep,
        };
    }
    // max > min puts the maximum in the last bin and the minimum in bin 0, so some split exists.
    let (first, last, between_class_variance) = best.ok_or(GeometryError::Degenerate {
        what: WHAT,
        reason: "no split with two non-empty classes",
    })?;

    let upper_edge = |k: usize| min + (k + 1) as f64 * width;
    let threshold = 0.5 * (upper_edge(first) + upper_edge(last));
    let above: Vec<bool> = scores.iter().map(|&s| bin_of(s) > first).collect();
    let mean_of = |want: bool| {
        let (sum, n) = scores
            .iter()
            .zip(&above)
            .filter(|(_, a)| **a == want)
            .fold((0.0, 0usize), |(sum, n), (s, _)| (sum + s, n + 1));
        sum / n as f64
    };
    Ok(OtsuSplit {
        threshold,
        mean_below: mean_of(false),
        mean_above: mean_of(true),
        above,
        between_class_variance,
    })
}

#[cfg(test)]
mod tests {
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    use super::*;

    #[test]
    fn hand_worked_four_bins() {
        // Scores {0, 0, 1, 3, 3, 3}, 4 bins over [0, 3]: width 0.75, centres 0.375, 1.125, 1.875,
        // 2.625, histogram [2, 1, 0, 3]. Splits (ω₀ ω₁ (μ₀ − μ₁)²):
        //   k = 0: (2/6)(4/6)(0.375 − 2.25)²  = 0.78125
        //   k = 1: (3/6)(3/6)(0.625 − 2.625)² = 1.0
        //   k = 2: bin 2 is empty → the same partition as k = 1, σ_B² = 1.0
        // The tie spans edges 1.5 and 2.25, so the threshold is their middle, 1.875.
        let scores = [0.0, 0.0, 1.0, 3.0, 3.0, 3.0];
        let split = otsu(&scores, &OtsuConfig { bins: 4 }).expect("split");
        assert_relative_eq!(split.between_class_variance, 1.0, epsilon = 1e-12);
        assert_relative_eq!(split.threshold, 1.875, epsilon = 1e-12);
        assert_eq!(split.above, [false, false, false, true, true, true]);
        assert_relative_eq!(split.mean_below, 1.0 / 3.0, epsilon = 1e-12);
        assert_relative_eq!(split.mean_above, 3.0, epsilon = 1e-12);
    }

    #[test]
    fn bimodal_cosine_similarities_split_between_modes() {
        // Like SIM_V: most voxels dissimilar (≈ 0.1), a region similar (≈ 0.8).
        let mut scores: Vec<f64> = (0..200)
            .map(|i| 0.1 + 0.05 * ((i as f64) * 0.37).sin())
            .collect();
        scores.extend((0..50).map(|i| 0.8 + 0.05 * ((i as f64) * 0.91).cos()));
        let split = otsu(&scores, &OtsuConfig::default()).expect("split");
        assert!(
            split.threshold > 0.15 && split.threshold < 0.75,
            "threshold {}",
            split.threshold
        );
        assert_eq!(split.above.iter().filter(|a| **a).count(), 50);
        assert!(split.above[200..].iter().all(|a| *a));
        assert!((split.mean_below - 0.1).abs() < 0.01 && (split.mean_above - 0.8).abs() < 0.01);
    }

    #[test]
    fn refuses_degenerate_input() {
        let config = OtsuConfig::default();
        assert!(matches!(
            otsu(&[], &config),
            Err(GeometryError::EmptyInput { .. })
        ));
        assert!(matches!(
            otsu(&[0.5; 10], &config),
            Err(GeometryError::Degenerate { .. })
        ));
        assert!(matches!(
            otsu(&[0.1, f64::NAN, 0.3], &config),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            otsu(&[0.1, f64::INFINITY], &config),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            otsu(&[0.1, 0.2], &OtsuConfig { bins: 1 }),
            Err(GeometryError::InvalidParameter { .. })
        ));
    }

    #[test]
    fn two_values_split_between_them() {
        let split = otsu(&[2.0, 5.0], &OtsuConfig::default()).expect("split");
        assert_eq!(split.above, [false, true]);
        assert_relative_eq!(split.threshold, 3.5, epsilon = 1e-9);
    }

    proptest! {
        #[test]
        fn invariant_to_power_of_two_scaling(
            scores in prop::collection::vec(-100.0..100.0f64, 2..200),
            exponent in -8i32..8,
        ) {
            prop_assume!(scores.iter().any(|s| *s != scores[0]));
            let scale = 2f64.powi(exponent);
            let scaled: Vec<f64> = scores.iter().map(|s| s * scale).collect();
            let config = OtsuConfig::default();
            let a = otsu(&scores, &config).expect("split");
            let b = otsu(&scaled, &config).expect("split of scaled");
            prop_assert_eq!(&a.above, &b.above);
            prop_assert!((a.threshold * scale - b.threshold).abs() <= 1e-12 * scale * 100.0);
        }

        #[test]
        fn classes_are_ordered(scores in prop::collection::vec(0.0..1.0f64, 2..200)) {
            prop_assume!(scores.iter().any(|s| *s != scores[0]));
            let split = otsu(&scores, &OtsuConfig::default()).expect("split");
            let max_below = scores.iter().zip(&split.above).filter(|(_, a)| !**a).map(|(s, _)| *s).fold(f64::MIN, f64::max);
            let min_above = scores.iter().zip(&split.above).filter(|(_, a)| **a).map(|(s, _)| *s).fold(f64::MAX, f64::min);
            prop_assert!(max_below < min_above);
            prop_assert!(split.mean_below < split.mean_above);
        }
    }
}
