//! Cholesky factorisation of a symmetric positive-definite band matrix (Golub & Van Loan,
//! "Matrix Computations", alg. 4.3.5): O(n p²) for n unknowns and half-bandwidth p. The
//! normal equations of a pose chain with factors on at most three consecutive poses are of
//! this shape (p = 17 for 6-dimensional blocks).

/// The lower band of a symmetric n × n matrix, entries (i, j) with 0 ≤ i − j ≤ p.
#[derive(Debug, Clone, PartialEq)]
pub struct BandMatrix {
    n: usize,
    p: usize,
    band: Vec<f64>,
}

/// The matrix is not positive definite (pivot `index` was `pivot`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NotPositiveDefinite {
    pub index: usize,
    pub pivot: f64,
}

impl BandMatrix {
    pub fn zeros(n: usize, p: usize) -> Self {
        Self {
            n,
            p,
            band: vec![0.0; n * (p + 1)],
        }
    }

    pub fn size(&self) -> usize {
        self.n
    }

    fn at(&self, i: usize, j: usize) -> usize {
        debug_assert!(i >= j && i - j <= self.p && i < self.n);
        i * (self.p + 1) + self.p + j - i
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        if i - j > self.p {
            0.0
        } else {
            self.band[self.at(i, j)]
        }
    }

    /// Adds `value` at (i, j), i ≥ j, inside the band (entries outside it are dropped: callers
    /// keep their blocks inside).
    pub fn add(&mut self, i: usize, j: usize, value: f64) {
        if i >= j && i - j <= self.p && i < self.n {
            let k = self.at(i, j);
            self.band[k] += value;
        }
    }

    /// Solves A x = b in place of a copy of A.
    pub fn solve(&self, b: &[f64]) -> Result<Vec<f64>, NotPositiveDefinite> {
        let (n, p) = (self.n, self.p);
        let mut l = self.clone();
        for i in 0..n {
            let lo = i.saturating_sub(p);
            for j in lo..=i {
                let mut s = l.band[l.at(i, j)];
                for k in lo.max(j.saturating_sub(p))..j {
                    s -= l.band[l.at(i, k)] * l.band[l.at(j, k)];
                }
                let at = l.at(i, j);
                if i == j {
                    if !(s > 0.0 && s.is_finite()) {
                        return Err(NotPositiveDefinite { index: i, pivot: s });
                    }
                    l.band[at] = s.sqrt();
                } else {
                    l.band[at] = s / l.band[l.at(j, j)];
                }
            }
        }
        let mut y = b.to_vec();
        for i in 0..n {
            let lo = i.saturating_sub(p);
            let s = y[i]
                - (lo..i)
                    .zip(&y[lo..i])
                    .map(|(k, yk)| l.band[l.at(i, k)] * yk)
                    .sum::<f64>();
            y[i] = s / l.band[l.at(i, i)];
        }
        for i in (0..n).rev() {
            let hi = (i + p + 1).min(n);
            let s = y[i]
                - (i + 1..hi)
                    .zip(&y[i + 1..hi])
                    .map(|(k, yk)| l.band[l.at(k, i)] * yk)
                    .sum::<f64>();
            y[i] = s / l.band[l.at(i, i)];
        }
        Ok(y)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{DMatrix, DVector};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn solves_like_a_dense_cholesky() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (n, p) = (40, 5);
        // A = Bᵀ B + I with B banded: symmetric positive definite with half-bandwidth p.
        let mut b = DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            for j in i..(i + 3).min(n) {
                b[(i, j)] = rng.random_range(-1.0..1.0);
            }
        }
        let a = b.transpose() * &b + DMatrix::identity(n, n);
        let mut band = BandMatrix::zeros(n, p);
        for i in 0..n {
            for j in i.saturating_sub(p)..=i {
                band.add(i, j, a[(i, j)]);
            }
        }
        let rhs: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let x = band.solve(&rhs).unwrap();
        let dense = a.cholesky().unwrap().solve(&DVector::from_vec(rhs));
        for i in 0..n {
            assert!(
                (x[i] - dense[i]).abs() < 1e-10,
                "{i}: {} vs {}",
                x[i],
                dense[i]
            );
        }
    }

    #[test]
    fn indefinite_matrix_is_refused() {
        let mut band = BandMatrix::zeros(3, 1);
        band.add(0, 0, 1.0);
        band.add(1, 0, 2.0);
        band.add(1, 1, 1.0);
        band.add(2, 2, 1.0);
        assert_eq!(band.solve(&[1.0, 1.0, 1.0]).unwrap_err().index, 1);
    }
}
