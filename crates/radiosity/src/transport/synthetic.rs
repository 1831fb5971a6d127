//! Synthetic form-factor methods with known properties, for tests and benchmarks of the
//! solvers before (or without) real geometry. Both are [`FormFactorMethod`]s computed on the
//! fly in `O(1)` per entry, so they can feed [`super::OnDemand`] directly or be stored with
//! [`FormFactorMethod::matrix`] for [`super::DenseTransport`].
//!
//! - [`Enclosure`]: `f_ij = A_j / A_total` for all `i, j` (including `i = j`). Reciprocal
//!   (`A_i f_ij = A_i A_j / A_total`), rows sum to 1 (closed). The classic idealised enclosure:
//!   with uniform `rho` and `e` the exact radiosity is `e / (1 - rho)` everywhere.
//! - [`RandomReciprocal`]: `f_ij = g_ij / A_i` with `g` symmetric, non-negative, zero diagonal
//!   (like planar elements), pseudo-random from a seed. Closed (`A_i = sum_j g_ij`, rows sum
//!   to 1) or open (`A_i = sum_j g_ij / s_i`, row `i` sums to `s_i`, drawn in `[min_row_sum, 1)`).
//!   Construction is `O(n^2)` (the row sums); each row after that `O(n)`.
//!
//! Form factors are returned as `f32`, so reciprocity and row sums hold to `f32` rounding
//! (relative `6e-8`).

use crate::error::{Error, Result};
use crate::form_factor::FormFactorMethod;
use crate::ids::ElementId;

/// The idealised enclosure `f_ij = A_j / A_total`.
#[derive(Clone, Debug)]
pub struct Enclosure {
    area: Vec<f64>,
    total: f64,
}

impl Enclosure {
    /// An enclosure of elements with these areas (each finite and `> 0`, at least one).
    pub fn new(area: Vec<f64>) -> Result<Self> {
        if area.is_empty() {
            return Err(Error::InvalidArgument("an enclosure needs elements".into()));
        }
        if let Some(i) = area.iter().position(|a| !(a.is_finite() && *a > 0.0)) {
            return Err(Error::InvalidArgument(format!(
                "area of element {i} is {}, must be finite and > 0",
                area[i]
            )));
        }
        let total = area.iter().sum();
        Ok(Enclosure { area, total })
    }

    /// The element areas.
    pub fn areas(&self) -> &[f64] {
        &self.area
    }
}

impl FormFactorMethod for Enclosure {
    fn name(&self) -> &'static str {
        "enclosure"
    }

    fn len(&self) -> usize {
        self.area.len()
    }

    fn area(&self, i: ElementId) -> f64 {
        self.area[i.index()]
    }

    fn row(&self, _i: ElementId, out: &mut [f32]) {
        for (o, a) in out.iter_mut().zip(&self.area) {
            *o = (a / self.total) as f32;
        }
    }

    fn column(&self, j: ElementId, out: &mut [f32]) {
        out.fill((self.area[j.index()] / self.total) as f32);
    }
}

/// A pseudo-random reciprocal form-factor matrix `f_ij = g_ij / A_i`, `g` symmetric.
#[derive(Clone, Debug)]
pub struct RandomReciprocal {
    seed: u64,
    weight: Vec<f64>,
    area: Vec<f64>,
}

/// SplitMix64 finaliser: a well-mixed 64-bit hash.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform number in `[0, 1)` from a hash.
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

impl RandomReciprocal {
    /// A closed scene: every row sums to 1.
    pub fn closed(n: usize, seed: u64) -> Self {
        Self::build(n, seed, None)
    }

    /// An open scene: row `i` sums to `s_i`, uniform in `[min_row_sum, 1)`; `min_row_sum` is
    /// clamped to `[0, 1]`.
    pub fn open(n: usize, seed: u64, min_row_sum: f64) -> Self {
        Self::build(n, seed, Some(min_row_sum.clamp(0.0, 1.0)))
    }

    fn build(n: usize, seed: u64, open: Option<f64>) -> Self {
        // Element weights in [0.1, 1] make areas (and so form factors) vary by about 10x.
        let weight: Vec<f64> = (0..n)
            .map(|i| 0.1 + 0.9 * unit(mix(seed ^ mix(i as u64 ^ 0x5eed))))
            .collect();
        let mut me = RandomReciprocal {
            seed,
            weight,
            area: vec![1.0; n],
        };
        for i in 0..n {
            let sum: f64 = (0..n).map(|j| me.g(i, j)).sum();
            let s = match open {
                None => 1.0,
                Some(lo) => lo + (1.0 - lo) * unit(mix(seed ^ mix(!(i as u64)))),
            };
            // A lone element (n = 1) or an all-zero row gets area 1 and an empty row.
            me.area[i] = if sum > 0.0 && s > 0.0 { sum / s } else { 1.0 };
        }
        me
    }

    /// `g_ij = g_ji >= 0`, zero on the diagonal.
    fn g(&self, i: usize, j: usize) -> f64 {
        if i == j {
            return 0.0;
        }
        let (a, b) = if i < j { (i, j) } else { (j, i) };
        let u = unit(mix(self.seed ^ mix(((a as u64) << 32) ^ b as u64)));
        self.weight[i] * self.weight[j] * u * u
    }

    /// The element areas.
    pub fn areas(&self) -> &[f64] {
        &self.area
    }
}

impl FormFactorMethod for RandomReciprocal {
    fn name(&self) -> &'static str {
        "random-reciprocal"
    }

    fn len(&self) -> usize {
        self.area.len()
    }

    fn area(&self, i: ElementId) -> f64 {
        self.area[i.index()]
    }

    fn row(&self, i: ElementId, out: &mut [f32]) {
        let i = i.index();
        let ai = self.area[i];
        for (j, o) in out.iter_mut().enumerate() {
            *o = (self.g(i, j) / ai) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row_sum(m: &dyn FormFactorMethod, i: usize) -> f64 {
        let mut r = vec![0.0f32; m.len()];
        m.row(ElementId::from(i), &mut r);
        r.iter().map(|&f| f as f64).sum()
    }

    #[test]
    fn enclosure_is_closed_and_reciprocal() {
        let e = Enclosure::new(vec![1.0, 4.0, 0.5]).unwrap();
        let mut r = vec![0.0f32; 3];
        e.row(ElementId(1), &mut r);
        assert!((r[0] - 1.0 / 5.5).abs() < 1e-7);
        for i in 0..3 {
            assert!((row_sum(&e, i) - 1.0).abs() < 1e-6);
        }
        let mut c = vec![0.0f32; 3];
        e.column(ElementId(2), &mut c);
        assert!(c.iter().all(|&f| (f - 0.5 / 5.5).abs() < 1e-7));
        assert!(Enclosure::new(vec![]).is_err());
        assert!(Enclosure::new(vec![1.0, -1.0]).is_err());
    }

    #[test]
    fn random_is_reciprocal_with_the_asked_row_sums() {
        let n = 50;
        for (m, lo) in [
            (RandomReciprocal::closed(n, 3), 1.0),
            (RandomReciprocal::open(n, 3, 0.4), 0.4),
        ] {
            let mut ri = vec![0.0f32; n];
            let mut rj = vec![0.0f32; n];
            for i in 0..n {
                let s = row_sum(&m, i);
                assert!(s >= lo - 1e-6 && s <= 1.0 + 1e-6, "row {i} sums to {s}");
                m.row(ElementId::from(i), &mut ri);
                assert_eq!(ri[i], 0.0);
                for j in 0..n {
                    m.row(ElementId::from(j), &mut rj);
                    let (a, b) = (m.area[i] * ri[j] as f64, m.area[j] * rj[i] as f64);
                    assert!((a - b).abs() <= 1e-6 * a.max(b), "A_i F_ij != A_j F_ji");
                }
            }
            let (lo_a, hi_a) = m
                .areas()
                .iter()
                .fold((f64::MAX, 0.0f64), |(l, h), &a| (l.min(a), h.max(a)));
            assert!(hi_a > 3.0 * lo_a, "areas should vary: {lo_a}..{hi_a}");
        }
    }
}
