//! Deterministic sampling helpers: a counter-based hash RNG (so that results do not depend on
//! thread scheduling) and stratified points on triangles and quads.
//!
//! Written by hand rather than with `rand`: every sample must be a pure function of
//! (seed, pair, index) so parallel runs are bit-identical, which is a few lines of hashing.

use glam::DVec3;

pub mod sobol;
pub use sobol::{Sampler, Sequence};

/// SplitMix64 finaliser: a high-quality 64-bit mix.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A small deterministic generator seeded from a key.
#[derive(Clone, Copy, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator for the given key (any 64-bit value: combine ids with [`mix64`]).
    #[inline]
    pub fn new(key: u64) -> Self {
        Rng(mix64(key ^ 0x9e37_79b9_7f4a_7c15))
    }
    /// Next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.0)
    }
    /// Uniform in [0, 1).
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Point of a triangle or (convex, planar) quad at unit-square coordinates (u, v): bilinear for
/// quads, the area-preserving square-to-triangle map for triangles. Uniform (u, v) gives points
/// uniform in area for triangles and parallelograms.
#[inline(always)]
pub fn point_on_polygon(v: &[DVec3], u: f64, w: f64) -> DVec3 {
    if v.len() == 4 {
        (1.0 - u) * (1.0 - w) * v[0] + u * (1.0 - w) * v[1] + u * w * v[2] + (1.0 - u) * w * v[3]
    } else {
        let s = u.sqrt();
        (1.0 - s) * v[0] + s * (1.0 - w) * v[1] + s * w * v[2]
    }
}

/// `n x n` jittered stratified points on a polygon, appended to `out`.
pub fn stratified_points(v: &[DVec3], n: usize, rng: &mut Rng, out: &mut Vec<DVec3>) {
    let inv = 1.0 / n as f64;
    for a in 0..n {
        for b in 0..n {
            let u = (a as f64 + rng.next_f64()) * inv;
            let w = (b as f64 + rng.next_f64()) * inv;
            out.push(point_on_polygon(v, u, w));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rng_is_uniform_enough() {
        let mut r = Rng::new(7);
        let n = 100_000;
        let mean: f64 = (0..n).map(|_| r.next_f64()).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.01);
    }

    #[test]
    fn triangle_points_are_inside_and_uniform() {
        let t = [
            DVec3::ZERO,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
        ];
        let mut r = Rng::new(1);
        let mut pts = Vec::new();
        stratified_points(&t, 64, &mut r, &mut pts);
        let c: DVec3 = pts.iter().copied().sum::<DVec3>() / pts.len() as f64;
        assert!((c - DVec3::new(2.0 / 3.0, 1.0 / 3.0, 0.0)).length() < 0.01);
        assert!(pts
            .iter()
            .all(|p| p.x >= 0.0 && p.y >= 0.0 && p.x / 2.0 + p.y <= 1.0 + 1e-12));
    }
}
