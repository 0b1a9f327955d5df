//! Best-buddies nearest-neighbour matching between two feature sets (Dekel et al. 2015,
//! "Best-Buddies Similarity for Robust Template Matching") and FMimic's relaxed criterion `bb_r`
//! (paper §III-C, keypoint transfer II, eq. bb_r).
//!
//! Features are `DMatrix` rows (one row per point, any number of columns). The reference set is
//! the paper's `V̂` (demonstration object), the target set its `V` (new object).

use nalgebra::DMatrix;
#[cfg(feature = "parallel")]
use rayon::prelude::*;

use super::error::{GeometryError, GeometryResult};

/// The feature-space distance `d` of the matching.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FeatureDistance {
    /// `‖a − b‖₂`.
    Euclidean,
    /// `1 − a·b / (‖a‖ ‖b‖)`, in [0, 2]; the paper compares its feature fields by cosine similarity.
    #[default]
    Cosine,
}

/// Parameters of [`best_buddies`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BestBuddiesConfig {
    /// The neighbourhood threshold `d_t` of eq. bb_r, in units of `distance`; 0 gives strict
    /// mutual nearest neighbours.
    pub neighbourhood_d_t: f64,
    pub distance: FeatureDistance,
}

impl Default for BestBuddiesConfig {
    fn default() -> Self {
        Self {
            neighbourhood_d_t: 0.0,
            distance: FeatureDistance::Cosine,
        }
    }
}

/// One match: row `reference` of the reference set with row `target` of the target set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuddyPair {
    pub reference: usize,
    pub target: usize,
    /// `d(v̂_reference, v_target)`.
    pub distance: f64,
}

/// Feature rows, row-major and (for the cosine distance) normalised, ready for distance scans.
struct Features {
    values: Vec<f64>,
    dim: usize,
}

impl Features {
    fn new(
        m: &DMatrix<f64>,
        distance: FeatureDistance,
        what: &'static str,
    ) -> GeometryResult<Self> {
        if m.nrows() == 0 {
            return Err(GeometryError::EmptyInput { what });
        }
        if m.ncols() == 0 {
            return Err(GeometryError::Degenerate {
                what,
                reason: "features have no dimension",
            });
        }
        let dim = m.ncols();
        let mut values = Vec::with_capacity(m.len());
        for (index, row) in m.row_iter().enumerate() {
            if !row.iter().all(|v| v.is_finite()) {
                return Err(GeometryError::NonFinite { what, index });
            }
            let norm = match distance {
                FeatureDistance::Euclidean => 1.0,
                FeatureDistance::Cosine => row.norm(),
            };
            if norm == 0.0 {
                return Err(GeometryError::Degenerate {
                    what,
                    reason: "zero feature vector under the cosine distance",
                });
            }
            values.extend(row.iter().map(|v| v / norm));
        }
        Ok(Self { values, dim })
    }

    fn len(&self) -> usize {
        self.values.len() / self.dim
    }

    fn row(&self, i: usize) -> &[f64] {
        &self.values[i * self.dim..(i + 1) * self.dim]
    }
}

fn feature_distance(a: &[f64], b: &[f64], distance: FeatureDistance) -> f64 {
    match distance {
        FeatureDistance::Euclidean => a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt(),
        FeatureDistance::Cosine => {
            (1.0 - a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>()).max(0.0)
        }
    }
}

/// For every row of `from`, the index of its nearest row in `to` (lowest index on ties).
fn nearest_rows(from: &Features, to: &Features, distance: FeatureDistance) -> Vec<usize> {
    let nearest = |i: usize| {
        let query = from.row(i);
        (0..to.len())
            .map(|j| (j, feature_distance(query, to.row(j), distance)))
            .fold(
                (0, f64::INFINITY),
                |best, (j, d)| if d < best.1 { (j, d) } else { best },
            )
            .0
    };
    #[cfg(feature = "parallel")]
    return (0..from.len()).into_par_iter().map(nearest).collect();
    #[cfg(not(feature = "parallel"))]
    return (0..from.len()).map(nearest).collect();
}

fn prepare(
    reference: &DMatrix<f64>,
    target: &DMatrix<f64>,
    distance: FeatureDistance,
) -> GeometryResult<(Features, Features)> {
    let r = Features::new(reference, distance, "best buddies reference features")?;
    let t = Features::new(target, distance, "best buddies target features")?;
    if r.dim != t.dim {
        return Err(GeometryError::LengthMismatch {
            what: "best buddies feature dimension",
            left: r.dim,
            right: t.dim,
        });
    }
    Ok((r, t))
}

/// Strict best buddies (Dekel et al. 2015, eq. 2): pairs that are each other's nearest neighbour,
/// sorted by reference index.
pub fn mutual_nearest_neighbours(
    reference: &DMatrix<f64>,
    target: &DMatrix<f64>,
    distance: FeatureDistance,
) -> GeometryResult<Vec<BuddyPair>> {
    let (r, t) = prepare(reference, target, distance)?;
    let nn_in_target = nearest_rows(&r, &t, distance);
    let nn_in_reference = nearest_rows(&t, &r, distance);
    Ok(nn_in_target
        .iter()
        .enumerate()
        .filter(|&(i, &j)| nn_in_reference[j] == i)
        .map(|(i, &j)| BuddyPair {
            reference: i,
            target: j,
            distance: feature_distance(r.row(i), t.row(j), distance),
        })
        .collect())
}

/// Relaxed best buddies, eq. bb_r of the paper:
///
/// ```text
/// bb_r(Ĉᵢ, Cᵢ) = 1  iff  d(NN(V, V̂_Ĉᵢ), V_Cᵢ) ≤ d_t  ∧  d(NN(V_Cᵢ, V̂), V̂_Ĉᵢ) ≤ d_t
/// ```
///
/// Our reading: `NN(V, v̂)` is the nearest neighbour of the reference feature `v̂ = V̂_Ĉᵢ` among
/// the target features `V`, and `NN(v, V̂)` the nearest neighbour of the target feature
/// `v = V_Cᵢ` among the reference features (the argument order in the second term is the
/// paper's; both terms are "nearest neighbour of the one, taken in the other set"). So reference
/// row `i` and target row `j` match when `j` lies within `d_t` of `i`'s nearest target and `i`
/// lies within `d_t` of `j`'s nearest reference — "mutually located within a feature-space
/// neighbourhood". With `d_t = 0` and distinct features this is exactly the mutual nearest
/// neighbour test of [`mutual_nearest_neighbours`]: a set's own row counts as distance 0 to
/// itself, so rounding in the cosine distance cannot drop a strict match.
///
/// Every matching pair is returned, sorted by (reference, target); a large `d_t` can give many
/// pairs per point, which the paper filters with RANSAC next.
pub fn best_buddies(
    reference: &DMatrix<f64>,
    target: &DMatrix<f64>,
    config: &BestBuddiesConfig,
) -> GeometryResult<Vec<BuddyPair>> {
    let d_t = config.neighbourhood_d_t;
    if !d_t.is_finite() || d_t < 0.0 {
        return Err(GeometryError::InvalidParameter {
            name: "neighbourhood_d_t",
            value: d_t,
            expected: "finite, ≥ 0",
        });
    }
    let distance = config.distance;
    let (r, t) = prepare(reference, target, distance)?;
    let nn_in_target = nearest_rows(&r, &t, distance);
    let nn_in_reference = nearest_rows(&t, &r, distance);
    let within = |set: &Features, a: usize, b: usize| {
        a == b || feature_distance(set.row(a), set.row(b), distance) <= d_t
    };

    let matches_of = |i: usize| -> Vec<BuddyPair> {
        let k = nn_in_target[i];
        (0..t.len())
            .filter(|&j| within(&t, k, j) && within(&r, nn_in_reference[j], i))
            .map(|j| BuddyPair {
                reference: i,
                target: j,
                distance: feature_distance(r.row(i), t.row(j), distance),
            })
            .collect()
    };
    #[cfg(feature = "parallel")]
    let per_reference: Vec<Vec<BuddyPair>> = (0..r.len()).into_par_iter().map(matches_of).collect();
    #[cfg(not(feature = "parallel"))]
    let per_reference: Vec<Vec<BuddyPair>> = (0..r.len()).map(matches_of).collect();
    Ok(per_reference.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn rows(values: &[&[f64]]) -> DMatrix<f64> {
        DMatrix::from_row_iterator(
            values.len(),
            values[0].len(),
            values.iter().flat_map(|r| r.iter().copied()),
        )
    }

    fn pairs(matches: &[BuddyPair]) -> Vec<(usize, usize)> {
        matches.iter().map(|m| (m.reference, m.target)).collect()
    }

    #[test]
    fn strict_matches_are_mutual_nearest_neighbours() {
        // 1-D features. Reference 0 ↔ target 0 are mutual; reference 1 (1.0) has nearest target
        // 1 (1.4), but target 1's nearest reference is 2 (1.5): no match for reference 1.
        let reference = rows(&[&[0.0], &[1.0], &[1.5]]);
        let target = rows(&[&[0.1], &[1.4], &[5.0]]);
        let euclid = BestBuddiesConfig {
            neighbourhood_d_t: 0.0,
            distance: FeatureDistance::Euclidean,
        };
        let strict = best_buddies(&reference, &target, &euclid).expect("matches");
        assert_eq!(pairs(&strict), [(0, 0), (2, 1)]);
        approx::assert_relative_eq!(strict[1].distance, 0.1, epsilon = 1e-12);
        let mnn = mutual_nearest_neighbours(&reference, &target, FeatureDistance::Euclidean)
            .expect("mnn");
        assert_eq!(pairs(&mnn), pairs(&strict));
    }

    #[test]
    fn relaxed_threshold_admits_neighbourhood_matches() {
        let reference = rows(&[&[0.0], &[1.0], &[1.5]]);
        let target = rows(&[&[0.1], &[1.4], &[5.0]]);
        // d_t = 0.5: reference 1 now matches target 1, since target 1's nearest reference (1.5)
        // is within 0.5 of 1.0; reference 2's nearest target is 1, and target 1 is within d_t of
        // itself, so (2, 1) stays. Target 2 (5.0) matches nothing.
        let config = BestBuddiesConfig {
            neighbourhood_d_t: 0.5,
            distance: FeatureDistance::Euclidean,
        };
        let relaxed = best_buddies(&reference, &target, &config).expect("matches");
        assert_eq!(pairs(&relaxed), [(0, 0), (1, 1), (2, 1)]);
    }

    #[test]
    fn cosine_distance_ignores_scale() {
        let reference = rows(&[&[1.0, 0.0], &[0.0, 2.0]]);
        let target = rows(&[&[0.0, 5.0], &[3.0, 0.1]]);
        let matches =
            best_buddies(&reference, &target, &BestBuddiesConfig::default()).expect("matches");
        assert_eq!(pairs(&matches), [(0, 1), (1, 0)]);
        assert!(matches[1].distance.abs() < 1e-12);
    }

    #[test]
    fn refuses_bad_input() {
        let ok = rows(&[&[1.0, 0.0]]);
        let config = BestBuddiesConfig::default();
        let empty = DMatrix::<f64>::zeros(0, 2);
        assert!(matches!(
            best_buddies(&empty, &ok, &config),
            Err(GeometryError::EmptyInput { .. })
        ));
        assert!(matches!(
            best_buddies(&ok, &empty, &config),
            Err(GeometryError::EmptyInput { .. })
        ));
        let three = rows(&[&[1.0, 0.0, 0.0]]);
        assert!(matches!(
            best_buddies(&ok, &three, &config),
            Err(GeometryError::LengthMismatch { .. })
        ));
        let nan = rows(&[&[1.0, 0.0], &[f64::NAN, 0.0]]);
        assert!(matches!(
            best_buddies(&nan, &ok, &config),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        let zero = rows(&[&[0.0, 0.0]]);
        assert!(matches!(
            best_buddies(&zero, &ok, &config),
            Err(GeometryError::Degenerate { .. })
        ));
        let bad_dt = BestBuddiesConfig {
            neighbourhood_d_t: -0.1,
            ..config
        };
        assert!(matches!(
            best_buddies(&ok, &ok, &bad_dt),
            Err(GeometryError::InvalidParameter { .. })
        ));
        let nan_dt = BestBuddiesConfig {
            neighbourhood_d_t: f64::NAN,
            ..config
        };
        assert!(matches!(
            best_buddies(&ok, &ok, &nan_dt),
            Err(GeometryError::InvalidParameter { .. })
        ));
    }

    fn random_features(rng: &mut ChaCha8Rng, n: usize, dim: usize) -> DMatrix<f64> {
        DMatrix::from_fn(n, dim, |_, _| rng.random_range(-1.0..1.0))
    }

    proptest! {
        #[test]
        fn zero_threshold_is_mutual_nearest_neighbours(seed in 0u64..1000, n in 1usize..40, m in 1usize..40) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (reference, target) = (random_features(&mut rng, n, 8), random_features(&mut rng, m, 8));
            for distance in [FeatureDistance::Euclidean, FeatureDistance::Cosine] {
                let strict = mutual_nearest_neighbours(&reference, &target, distance).expect("mnn");
                let config = BestBuddiesConfig { neighbourhood_d_t: 0.0, distance };
                let relaxed = best_buddies(&reference, &target, &config).expect("bb_r");
                prop_assert_eq!(pairs(&strict), pairs(&relaxed));
                prop_assert!(!strict.is_empty(), "the globally closest pair is always mutual");
            }
        }

        #[test]
        fn matches_grow_with_the_threshold(seed in 0u64..1000, d_small in 0.0..0.5f64, extra in 0.0..0.5f64) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (reference, target) = (random_features(&mut rng, 25, 4), random_features(&mut rng, 30, 4));
            let at = |d_t| {
                let config = BestBuddiesConfig { neighbourhood_d_t: d_t, distance: FeatureDistance::Euclidean };
                pairs(&best_buddies(&reference, &target, &config).expect("bb_r"))
            };
            let (small, large) = (at(d_small), at(d_small + extra));
            prop_assert!(small.iter().all(|p| large.contains(p)));
        }

        #[test]
        fn a_permuted_copy_matches_itself(seed in 0u64..1000) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let reference = random_features(&mut rng, 30, 16);
            let order: Vec<usize> = (0..30).rev().collect();
            let target = reference.select_rows(order.iter());
            let matches = mutual_nearest_neighbours(&reference, &target, FeatureDistance::Cosine).expect("mnn");
            prop_assert_eq!(matches.len(), 30);
            prop_assert!(matches.iter().all(|m| order[m.target] == m.reference));
        }
    }
}
