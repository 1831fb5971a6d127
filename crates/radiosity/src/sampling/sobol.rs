//! Quasi-random points: Owen-scrambled Sobol points in four dimensions, and the [`Sampler`]
//! choice between them and independent random points.
//!
//! - Sobol (1967) points, the first four dimensions, with the direction numbers of Joe & Kuo
//!   (2008) (dimension 0 is van der Corput's sequence). Any `2^m` consecutive points from an
//!   aligned start form a `(0, m, 1)`-net in each dimension, and dimensions 0 and 1 together a
//!   `(0, m, 2)`-net.
//! - Randomised by nested uniform (Owen 1995) scrambling of each coordinate and of the index,
//!   in the hash-based form of Burley (2020, "Practical Hash-based Owen Scrambling", JCGT 9(4))
//!   after Laine & Karras (2011): unbiased (each point uniform on `[0, 1)^4`), independent
//!   between keys, and the net properties survive. So each element's rays can use points
//!   `0..count` of its own scrambled sequence (the key is a hash of seed, batch, step and
//!   element), and estimates stay a pure function of the key.
//!
//! Written by hand: four dimensions are a few lines, and the crates that offer Sobol either
//! lack Owen scrambling or the per-key independence this needs.
//!
//! Cost: about 40 integer operations a 4D point. Limits: 2^32 points per key.

use super::{mix64, Rng};
use crate::error::{Error, Result};

/// Direction numbers `v_k` (32-bit, `k = 0..32`) of Sobol dimensions 0-3.
const DIRECTIONS: [[u32; 32]; 4] = directions();

/// Sobol direction numbers from the primitive polynomials and initial numbers of Joe & Kuo:
/// dimension 1: degree 1, `m = 1`; dimension 2: degree 2, `a = 1`, `m = 1, 3`; dimension 3:
/// degree 3, `a = 1`, `m = 1, 3, 1`.
const fn directions() -> [[u32; 32]; 4] {
    let mut v = [[0u32; 32]; 4];
    let mut k = 0;
    while k < 32 {
        v[0][k] = 1 << (31 - k);
        k += 1;
    }
    // (degree s, coefficients a_1..a_{s-1} as bits from the top, initial m_1..m_s)
    let polys: [(usize, u32, [u32; 3]); 3] =
        [(1, 0, [1, 0, 0]), (2, 1, [1, 3, 0]), (3, 1, [1, 3, 1])];
    let mut d = 0;
    while d < 3 {
        let (s, a, m) = polys[d];
        let mut k = 0;
        while k < 32 {
            v[d + 1][k] = if k < s {
                m[k] << (31 - k)
            } else {
                let mut x = v[d + 1][k - s] ^ (v[d + 1][k - s] >> s);
                let mut i = 1;
                while i < s {
                    if (a >> (s - 1 - i)) & 1 == 1 {
                        x ^= v[d + 1][k - i];
                    }
                    i += 1;
                }
                x
            };
            k += 1;
        }
        d += 1;
    }
    v
}

/// Byte tables of [`DIRECTIONS`]: `TABLES[d][b][x]` is the XOR of the direction numbers of
/// the bits of byte `x` in byte position `b` (16 KiB; 4 lookups a coordinate instead of a loop
/// over 32 bits, which the scrambled, effectively random, indices would all take).
static TABLES: [[[u32; 256]; 4]; 4] = tables(false);

/// [`TABLES`] in the bit-reversed domain: `TABLES_REV[d][b][x]` is the XOR of
/// `reverse(v_(31 - 8 b - k))` over the bits `k` of `x`, so that for `i = reverse(j)`,
/// `reverse(sobol(i, d))` is four lookups on the bytes of `j`. Owen scrambling works on reversed
/// bits (`reverse(hash(reverse(x)))`); keeping the scrambled index and the coordinates reversed
/// between the steps needs 5 bit reversals a 4D point instead of 10 (measured: the point was
/// 13% of an `mc-shooting` run at 10,000 elements).
static TABLES_REV: [[[u32; 256]; 4]; 4] = tables(true);

/// The byte tables, plain or in the bit-reversed domain.
const fn tables(reversed: bool) -> [[[u32; 256]; 4]; 4] {
    let mut t = [[[0u32; 256]; 4]; 4];
    let mut d = 0;
    while d < 4 {
        let mut b = 0;
        while b < 4 {
            let mut x = 0;
            while x < 256 {
                let mut v = 0u32;
                let mut k = 0;
                while k < 8 {
                    if (x >> k) & 1 == 1 {
                        v ^= if reversed {
                            DIRECTIONS[d][31 - (8 * b + k)].reverse_bits()
                        } else {
                            DIRECTIONS[d][8 * b + k]
                        };
                    }
                    k += 1;
                }
                t[d][b][x] = v;
                x += 1;
            }
            b += 1;
        }
        d += 1;
    }
    t
}

/// `reverse(sobol(reverse(j), dim))`.
#[inline]
fn sobol_rev(j: u32, dim: usize) -> u32 {
    let t = &TABLES_REV[dim];
    let j = j as usize;
    t[0][j & 255] ^ t[1][(j >> 8) & 255] ^ t[2][(j >> 16) & 255] ^ t[3][j >> 24]
}

/// The unscrambled Sobol coordinate of point `index` in dimension `dim` (0-3).
#[inline]
pub fn sobol(index: u32, dim: usize) -> u32 {
    let t = &TABLES[dim];
    let i = index as usize;
    t[0][i & 255] ^ t[1][(i >> 8) & 255] ^ t[2][(i >> 16) & 255] ^ t[3][i >> 24]
}

/// The loop form of [`sobol`] (the definition; tests check the tables against it).
#[cfg(test)]
fn sobol_loop(index: u32, dim: usize) -> u32 {
    let v = &DIRECTIONS[dim];
    let mut x = 0u32;
    let mut i = index;
    let mut k = 0;
    while i != 0 {
        if i & 1 == 1 {
            x ^= v[k];
        }
        i >>= 1;
        k += 1;
    }
    x
}

/// Laine-Karras style hash permutation whose low bits never depend on higher ones.
#[inline]
fn laine_karras(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Nested uniform scramble of a 32-bit fraction (Burley 2020).
#[inline]
pub fn owen_scramble(x: u32, seed: u32) -> u32 {
    laine_karras(x.reverse_bits(), seed).reverse_bits()
}

const INV_2_32: f64 = 1.0 / 4_294_967_296.0;

/// Which points the Monte Carlo solvers use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Sampler {
    /// Independent uniform points (counter-based hash generator).
    Random,
    /// Owen-scrambled Sobol points (the default: lower error for the same rays).
    #[default]
    Sobol,
}

impl Sampler {
    /// Valid names.
    pub const NAMES: &'static str = "random, sobol";

    /// The sampler by name (`random` or `sobol`).
    pub fn from_name(name: &str) -> Result<Sampler> {
        match name.trim().to_ascii_lowercase().as_str() {
            "random" => Ok(Sampler::Random),
            "sobol" => Ok(Sampler::Sobol),
            _ => Err(Error::UnknownName {
                kind: "sampler",
                name: name.into(),
                valid: Self::NAMES.into(),
            }),
        }
    }

    /// The sampler's name.
    pub fn name(self) -> &'static str {
        match self {
            Sampler::Random => "random",
            Sampler::Sobol => "sobol",
        }
    }

    /// The point sequence of one key (a hash of everything that identifies it).
    #[inline]
    pub fn sequence(self, key: u64) -> Sequence {
        let h = mix64(key);
        Sequence {
            kind: self,
            key,
            seeds: [
                h as u32,
                mix64(h ^ 1) as u32,
                mix64(h ^ 2) as u32,
                mix64(h ^ 3) as u32,
                mix64(h ^ 4) as u32,
            ],
        }
    }
}

/// One randomised sequence of 4D points ([`Sampler::sequence`]).
#[derive(Clone, Copy, Debug)]
pub struct Sequence {
    kind: Sampler,
    key: u64,
    /// Scramble seeds: the index's, then one per dimension.
    seeds: [u32; 5],
}

impl Sequence {
    /// Point `index` of the sequence, in `[0, 1)^4`.
    #[inline(always)]
    pub fn point(&self, index: u32) -> [f64; 4] {
        match self.kind {
            Sampler::Random => {
                let mut r = Rng::new(mix64(
                    self.key ^ (index as u64).wrapping_mul(0xd6e8_feb8_6659_fd93),
                ));
                [r.next_f64(), r.next_f64(), r.next_f64(), r.next_f64()]
            }
            Sampler::Sobol => {
                // `owen_scramble(sobol(owen_scramble(index, s0), d), s_d)`, reversals
                // cancelled (see `TABLES_REV`).
                let s = &self.seeds;
                let j = laine_karras(index.reverse_bits(), s[0]);
                let c = |d: usize| {
                    laine_karras(sobol_rev(j, d), s[d + 1]).reverse_bits() as f64 * INV_2_32
                };
                [c(0), c(1), c(2), c(3)]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each of the first 2^m points falls in its own interval of width 2^-m (every dimension),
    /// and dimensions 0 and 1 together put one point in each elementary box of area 2^-m.
    fn assert_nets(points: &[[f64; 4]], m: u32) {
        let n = 1usize << m;
        for d in 0..4 {
            let mut seen = vec![false; n];
            for p in points {
                let k = (p[d] * n as f64) as usize;
                assert!(!seen[k], "dimension {d}: two points in interval {k} of {n}");
                seen[k] = true;
            }
        }
        for a in 0..=m {
            let (nx, ny) = (1usize << a, 1usize << (m - a));
            let mut seen = vec![false; n];
            for p in points {
                let k = (p[0] * nx as f64) as usize * ny + (p[1] * ny as f64) as usize;
                assert!(!seen[k], "box {nx} x {ny}: two points in one box");
                seen[k] = true;
            }
        }
    }

    #[test]
    fn sobol_points_are_nets_before_and_after_scrambling() {
        for m in [1, 4, 8, 10] {
            let raw: Vec<[f64; 4]> = (0..1u32 << m)
                .map(|i| std::array::from_fn(|d| sobol(i, d) as f64 * INV_2_32))
                .collect();
            assert_nets(&raw, m);
            for key in [0u64, 7, 123_456_789] {
                let s = Sampler::Sobol.sequence(key);
                let pts: Vec<[f64; 4]> = (0..1u32 << m).map(|i| s.point(i)).collect();
                assert_nets(&pts, m);
            }
        }
    }

    #[test]
    fn tables_match_the_definition() {
        let mut r = Rng::new(5);
        for _ in 0..10_000 {
            let i = r.next_u64() as u32;
            for d in 0..4 {
                assert_eq!(sobol(i, d), sobol_loop(i, d));
            }
        }
    }

    /// The reversed-domain point equals the plain composition of scrambles.
    #[test]
    fn reversed_tables_give_the_plain_scrambled_points() {
        let mut r = Rng::new(9);
        for _ in 0..10_000 {
            let (j, seed) = (r.next_u64() as u32, r.next_u64() as u32);
            for d in 0..4 {
                assert_eq!(sobol_rev(j, d), sobol(j.reverse_bits(), d).reverse_bits());
            }
            let seq = Sampler::Sobol.sequence(seed as u64);
            let p = seq.point(j);
            let i = owen_scramble(j, seq.seeds[0]);
            for d in 0..4 {
                let want = owen_scramble(sobol(i, d), seq.seeds[d + 1]) as f64 * INV_2_32;
                assert_eq!(p[d], want);
            }
        }
    }

    #[test]
    fn known_sobol_values() {
        // Dimension 1 of Sobol's sequence in index (not Gray-code) order.
        let want = [0.0, 0.5, 0.75, 0.25, 0.625, 0.125, 0.375, 0.875];
        for (i, w) in want.iter().enumerate() {
            assert_eq!(sobol(i as u32, 1) as f64 * INV_2_32, *w);
        }
    }

    /// Scrambled points are uniform: the mean of f(x) = x0 x1 x2 x3 over many keys is 1/16,
    /// and different keys give different points.
    #[test]
    fn scrambled_points_are_unbiased() {
        for sampler in [Sampler::Random, Sampler::Sobol] {
            let mut sum = 0.0;
            let keys = 4000;
            for key in 0..keys {
                let p = sampler.sequence(key).point(0);
                assert!(p.iter().all(|x| (0.0..1.0).contains(x)));
                sum += p[0] * p[1] * p[2] * p[3];
            }
            let mean = sum / keys as f64;
            // sd of the product is about 0.075; 4 sigma over 4000 keys.
            assert!((mean - 1.0 / 16.0).abs() < 0.005, "{sampler:?}: {mean}");
            assert_ne!(sampler.sequence(1).point(3), sampler.sequence(2).point(3));
        }
    }

    #[test]
    fn names() {
        assert_eq!(Sampler::from_name("Sobol").unwrap(), Sampler::Sobol);
        assert_eq!(Sampler::from_name("random").unwrap().name(), "random");
        assert!(Sampler::from_name("halton")
            .unwrap_err()
            .to_string()
            .contains("random, sobol"));
    }
}
