//! Order-2 real spherical harmonics (9 coefficients per colour channel) for the directional
//! quantities of clusters: the radiant intensity a cluster sends (`sum_s B_s A_s max(0, n_s . w)
//! / pi` over its surfaces) and the incident light a cluster receives (irradiance at normal `n`
//! = `sum_k w_k max(0, n . d_k)` over the links into it).
//!
//! Both are sums of clamped-cosine lobes, which order 2 represents with the convolution weights
//! `pi, 2 pi / 3, pi / 4` (Ramamoorthi & Hanrahan 2001, "An efficient representation for
//! irradiance environment maps"). The integral over the sphere is exact (the `l = 0` term);
//! one lobe alone reads 1.0625 times its peak along its axis and dips to -0.04 of it behind
//! (evaluations are clamped at 0); sums of many lobes, what clusters hold, come out closer.
//! The refinement oracle keeps bright transfers off clusters, so this error stays on the small
//! links (see the module above). Written by hand: nine polynomials, no library needed.

use glam::DVec3;

/// Nine coefficients per channel.
pub type Sh = [DVec3; 9];

/// The zero function.
pub const ZERO: Sh = [DVec3::ZERO; 9];

/// Clamped-cosine convolution weights per coefficient (`l = 0, 1, 1, 1, 2, ...`).
const LOBE: [f64; 9] = {
    use std::f64::consts::PI;
    let a1 = 2.0 * PI / 3.0;
    let a2 = PI / 4.0;
    [PI, a1, a1, a1, a2, a2, a2, a2, a2]
};

/// The nine basis functions at the unit direction `d`.
#[inline]
pub fn basis(d: DVec3) -> [f64; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        0.282_094_791_773_878_1,
        0.488_602_511_902_919_9 * y,
        0.488_602_511_902_919_9 * z,
        0.488_602_511_902_919_9 * x,
        1.092_548_430_592_079_2 * x * y,
        1.092_548_430_592_079_2 * y * z,
        0.315_391_565_252_52 * (3.0 * z * z - 1.0),
        1.092_548_430_592_079_2 * x * z,
        0.546_274_215_296_039_6 * (x * x - y * y),
    ]
}

/// Adds the lobe `w max(0, n . x)` (unit `n`) to `sh`.
#[inline]
pub fn add_lobe(sh: &mut Sh, n: DVec3, w: DVec3) {
    let y = basis(n);
    for k in 0..9 {
        sh[k] += w * (LOBE[k] * y[k]);
    }
}

/// `a += b`.
#[inline]
pub fn add(a: &mut Sh, b: &Sh) {
    for k in 0..9 {
        a[k] += b[k];
    }
}

/// The function at the unit direction `d`, clamped at 0.
#[inline]
pub fn eval(sh: &Sh, d: DVec3) -> DVec3 {
    let y = basis(d);
    let mut v = DVec3::ZERO;
    for k in 0..9 {
        v += sh[k] * y[k];
    }
    v.max(DVec3::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_lobe_matches_its_clamped_cosine_within_the_order_two_error() {
        let n = DVec3::new(0.3, -0.5, 0.8).normalize();
        let mut sh = ZERO;
        add_lobe(&mut sh, n, DVec3::ONE);
        // Along the axis: 1 + 1/16 (the truncated series 1/4 + 1/2 + 5/16).
        assert!((eval(&sh, n).x - 1.0625).abs() < 1e-9);
        // Perpendicular: 1/4 - 5/32.
        let t = n.any_orthonormal_vector();
        assert!((eval(&sh, t).x - 0.09375).abs() < 1e-9);
        // Behind: 1/4 - 1/2 + 5/16.
        assert!((eval(&sh, -n).x - 0.0625).abs() < 1e-9);
    }

    #[test]
    fn lobes_from_every_side_sum_to_a_constant() {
        // Six axis lobes: the sum of max(0, cos) over +-x, +-y, +-z is |x| + |y| + |z|, whose
        // order-2 projection is the constant 3/2 plus l = 2 terms that cancel by symmetry
        // only in part; its mean over the sphere must be exactly 3/2.
        let mut sh = ZERO;
        for a in [DVec3::X, DVec3::Y, DVec3::Z] {
            add_lobe(&mut sh, a, DVec3::ONE);
            add_lobe(&mut sh, -a, DVec3::ONE);
        }
        // The l = 0 coefficient carries the mean: c0 * Y0 = mean.
        assert!((sh[0].x * 0.282_094_791_773_878_1 - 1.5).abs() < 1e-9);
        // Odd terms cancel.
        for k in 1..4 {
            assert!(sh[k].x.abs() < 1e-12);
        }
    }
}
