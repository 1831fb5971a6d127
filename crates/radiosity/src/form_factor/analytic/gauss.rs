//! Gauss-Legendre rules on `[0, 1]`, computed once by Newton's method on the Legendre
//! recurrence (nodes and weights accurate to a few ulps) and cached.

use std::sync::OnceLock;

/// Highest order cached.
pub const MAX_ORDER: usize = 32;

/// An `n`-point rule on `[0, 1]`: nodes ascending, weights summing to 1.
#[derive(Clone, Debug)]
pub struct Rule {
    /// Nodes in `(0, 1)`.
    pub x: Vec<f64>,
    /// Weights.
    pub w: Vec<f64>,
}

fn compute(n: usize) -> Rule {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n.div_ceil(2) {
        // Initial guess (Tricomi), then Newton on P_n.
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            if n == 1 {
                p1 = z;
            } else {
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
            }
            // p1 = P_n(z), p0 = P_{n-1}(z).
            dp = if n == 1 {
                1.0
            } else {
                n as f64 * (z * p1 - p0) / (z * z - 1.0)
            };
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        let wt = 2.0 / ((1.0 - z * z) * dp * dp);
        // Map [-1, 1] -> [0, 1].
        x[i] = 0.5 * (1.0 - z);
        x[n - 1 - i] = 0.5 * (1.0 + z);
        w[i] = 0.5 * wt;
        w[n - 1 - i] = 0.5 * wt;
    }
    Rule { x, w }
}

/// The cached `n`-point rule, `1 <= n <= MAX_ORDER` (clamped).
pub fn rule(n: usize) -> &'static Rule {
    static RULES: OnceLock<Vec<Rule>> = OnceLock::new();
    let rules = RULES.get_or_init(|| (0..=MAX_ORDER).map(|k| compute(k.max(1))).collect());
    &rules[n.clamp(1, MAX_ORDER)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_integrate_polynomials_exactly() {
        for n in 1..=MAX_ORDER {
            let r = rule(n);
            assert_eq!(r.x.len(), n);
            // x^k for k <= 2n-1: exact integral 1/(k+1).
            for k in 0..(2 * n) {
                let s: f64 =
                    r.x.iter()
                        .zip(&r.w)
                        .map(|(x, w)| w * x.powi(k as i32))
                        .sum();
                let exact = 1.0 / (k as f64 + 1.0);
                assert!((s - exact).abs() < 4e-15, "n={n} k={k} err={}", s - exact);
            }
        }
    }
}
