//! Consistency of a factor matrix, and repairs.
//!
//! # Checks ([`check`])
//!
//! - `reciprocity`: the largest `|A_i F_ij - A_j F_ji| / max(A_i F_ij, A_j F_ji)` over pairs
//!   whose larger `A F` is at least `1e-9` of the smaller area (relative, per pair), and
//!   `reciprocity_row`: the largest `sum_j |A_i F_ij - A_j F_ji| / A_i` (in units of a row sum:
//!   how much of row i reciprocity moves).
//! - `row_sum_min`, `row_sum_max`; `overfull`: rows above `1 + tolerance`; `empty`: rows that
//!   sum to 0 (a surface that sees nothing: usually a face turned the wrong way).
//! - `bound_violations`: entries with `A_i F_ij < 0` or `> min(A_i, A_j)` (no surface can send
//!   more than it emits, nor receive more than its area allows).
//!
//! # Repairs ([`Repair`], [`repair`])
//!
//! Every repair first averages `G_ij = (A_i F_ij + A_j F_ji) / 2` (the nearest reciprocal
//! matrix in least squares), works on the symmetric `G`, keeps zeros zero (no new pairs) and
//! ends by clamping `0 <= G_ij <= min(A_i, A_j)`; then `F_ij = G_ij / A_i`.
//!
//! - `normaf`: closed enclosures. Scales `G_ij <- s_i G_ij s_j` so that every row sums to 1
//!   while `A F` stays symmetric — the aim of View3D's `NormAF` (Walton 2002), done here by
//!   symmetric Sinkhorn-Knopp iteration `s_i <- sqrt(s_i A_i / sum_j G_ij s_j)` (Knight,
//!   *SIAM J. Matrix Anal. Appl.* 2008), to a row-sum error of 1e-12 or 10,000 sweeps. Empty
//!   rows cannot be scaled and are left (and reported).
//! - `least-squares`: closed enclosures. The smallest relative change of `G` that restores
//!   closure, `min sum ((G_ij - G^_ij) / G^_ij)^2` subject to `sum_j G_ij = A_i` (Lawson,
//!   *Int. J. Heat Mass Transfer* 1995, after Larsen & Howell 1986): `G_ij = G^_ij + G^_ij^2
//!   (l_i + l_j)` with the multipliers `l` from the sparse symmetric system
//!   `(diag(sum_j W_ij) + W) l = A - G^ 1`, `W_ij = G^_ij^2`, solved by conjugate gradients (a
//!   tiny ridge keeps it definite when a pattern cannot close exactly, e.g. two plates of
//!   unequal size). Entries pushed negative are clamped and the solve repeated (up to 5
//!   rounds).
//! - `open`: open domains (the rest of each row goes to the environment). Conservative: only
//!   reciprocity is restored and rows above 1 are scaled down (`G_ij <- G_ij min(1, 1/r_i,
//!   1/r_j)`); rows below 1 are left as they are. Refused with [`Error::InvalidArgument`],
//!   naming the worst row, when a row sums above `1 + tolerance` or reciprocity moves more
//!   than `tolerance` of a row (default 0.1): a matrix that far off (View3D's F = 1.31, row sum
//!   1.56 of uDALES #359) needs recomputing, not repair.
//!
//! Cost: `O(nnz)` per sweep (checks: one pass plus a binary search per stored entry).

use super::sparse::Csr;
use super::Factors;
use crate::error::{Error, Result};
use rayon::prelude::*;

/// What [`check`] found.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Checks {
    /// Largest relative reciprocity error of a pair.
    pub reciprocity: f64,
    /// Largest `sum_j |A_i F_ij - A_j F_ji| / A_i`.
    pub reciprocity_row: f64,
    /// Smallest row sum.
    pub row_sum_min: f64,
    /// Largest row sum.
    pub row_sum_max: f64,
    /// Rows above `1 + tolerance`.
    pub overfull: Vec<usize>,
    /// Rows that sum to 0.
    pub empty: Vec<usize>,
    /// Entries with `A_i F_ij` outside `[0, min(A_i, A_j)]`.
    pub bound_violations: usize,
}

/// Checks factors; `tolerance` is how far above 1 a row may sum before it counts as overfull.
pub fn check(f: &dyn Factors, tolerance: f64) -> Checks {
    let n = f.len();
    let rows: Vec<(f64, f64, f64, usize)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let ai = f.area(i);
            let (mut sum, mut rel, mut row_err, mut bad) = (0.0, 0.0f64, 0.0, 0usize);
            f.for_each(i, &mut |j, x| {
                sum += x;
                let aj = f.area(j);
                let gij = ai * x;
                let gji = aj * f.get(j, i);
                if !(0.0..=ai.min(aj) * (1.0 + 1e-9)).contains(&gij) {
                    bad += 1;
                }
                let diff = (gij - gji).abs();
                row_err += diff;
                let big = gij.max(gji);
                if big >= 1e-9 * ai.min(aj) {
                    rel = rel.max(diff / big);
                }
            });
            (sum, rel, row_err / ai, bad)
        })
        .collect();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    if n == 0 {
        (lo, hi) = (0.0, 0.0);
    }
    let mut c = Checks {
        reciprocity: 0.0,
        reciprocity_row: 0.0,
        row_sum_min: 0.0,
        row_sum_max: 0.0,
        overfull: Vec::new(),
        empty: Vec::new(),
        bound_violations: 0,
    };
    for (i, (sum, rel, row, bad)) in rows.into_iter().enumerate() {
        lo = lo.min(sum);
        hi = hi.max(sum);
        c.reciprocity = c.reciprocity.max(rel);
        c.reciprocity_row = c.reciprocity_row.max(row);
        c.bound_violations += bad;
        if sum > 1.0 + tolerance {
            c.overfull.push(i);
        }
        if sum == 0.0 {
            c.empty.push(i);
        }
    }
    c.row_sum_min = lo;
    c.row_sum_max = hi;
    c
}

/// A repair of a factor matrix (see the module header).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Repair {
    /// Symmetric row scaling to closure (View3D NormAF's aim).
    NormAf,
    /// Least squares on reciprocity and closure (Lawson 1995).
    LeastSquares,
    /// Conservative: reciprocity, and rows above 1 scaled down; refuses bad matrices.
    Open,
}

/// Names of the repairs, as the CLI takes them.
pub const REPAIR_NAMES: &[&str] = &["normaf", "least-squares", "open"];

impl std::str::FromStr for Repair {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "normaf" => Ok(Repair::NormAf),
            "least-squares" => Ok(Repair::LeastSquares),
            "open" => Ok(Repair::Open),
            _ => Err(Error::UnknownName {
                kind: "repair",
                name: s.into(),
                valid: REPAIR_NAMES.join(", "),
            }),
        }
    }
}

/// Repairs `f` in place (see the module header). `names` (may be empty) name rows in errors;
/// `tolerance` bounds what `open` accepts.
pub fn repair(f: &mut Csr, how: Repair, tolerance: f64, names: &[String]) -> Result<()> {
    let name = |i: usize| names.get(i).cloned().unwrap_or_else(|| format!("#{i}"));
    if how == Repair::Open {
        let c = check(f, tolerance);
        if c.row_sum_max > 1.0 + tolerance {
            let i = (0..f.n)
                .max_by(|a, b| f.row_sum(*a).total_cmp(&f.row_sum(*b)))
                .unwrap_or(0);
            return Err(Error::InvalidArgument(format!(
                "repair open: row '{}' sums to {:.4}, more than 1 + {tolerance}: these factors \
                 are too far off to repair conservatively; recompute them (a finer mesh, \
                 occlusion, faces turned the right way)",
                name(i),
                c.row_sum_max
            )));
        }
        if c.reciprocity_row > tolerance {
            return Err(Error::InvalidArgument(format!(
                "repair open: reciprocity moves up to {:.4} of a row, more than {tolerance}: \
                 these factors are too far off to repair conservatively; recompute them",
                c.reciprocity_row
            )));
        }
    }
    // G = symmetric average, stored in f.data as G (not F) until the end.
    let mut g = f.symmetric_g();
    match how {
        Repair::Open => {
            let r: Vec<f64> = (0..f.n).map(|i| g.row_sum(i) / f.area[i]).collect();
            g.scale_pairs(|i, j| 1.0f64.min(1.0 / r[i]).min(1.0 / r[j]));
        }
        Repair::NormAf => {
            let mut s = vec![1.0f64; f.n];
            for _ in 0..10_000 {
                let mut worst: f64 = 0.0;
                for i in 0..f.n {
                    let (idx, val) = g.row(i);
                    let t: f64 = idx.iter().zip(val).map(|(j, x)| x * s[*j as usize]).sum();
                    if t > 0.0 {
                        worst = worst.max((s[i] * t / f.area[i] - 1.0).abs());
                        s[i] = (s[i] * f.area[i] / t).sqrt();
                    }
                }
                if worst < 1e-12 {
                    break;
                }
            }
            g.scale_pairs(|i, j| s[i] * s[j]);
        }
        Repair::LeastSquares => {
            for _round in 0..5 {
                let w: Vec<f64> = g.data.iter().map(|x| x * x).collect();
                let r: Vec<f64> = (0..f.n).map(|i| f.area[i] - g.row_sum(i)).collect();
                let l = cg_lawson(&g, &w, &r);
                let mut clamped = false;
                for i in 0..f.n {
                    for k in g.indptr[i]..g.indptr[i + 1] {
                        let j = g.indices[k] as usize;
                        let v = g.data[k] + w[k] * (l[i] + l[j]);
                        g.data[k] = if v < 0.0 {
                            clamped = true;
                            0.0
                        } else {
                            v
                        };
                    }
                }
                if !clamped {
                    break;
                }
            }
        }
    }
    // Bounds, then back to F.
    for i in 0..f.n {
        for k in g.indptr[i]..g.indptr[i + 1] {
            let j = g.indices[k] as usize;
            let lim = f.area[i].min(f.area[j]);
            g.data[k] = g.data[k].clamp(0.0, lim) / f.area[i];
        }
    }
    *f = g;
    Ok(())
}

/// Conjugate gradients on `(diag(sum_j W_ij) + W + ridge) l = r` over the pattern of `g`.
fn cg_lawson(g: &Csr, w: &[f64], r: &[f64]) -> Vec<f64> {
    let n = g.n;
    let diag: Vec<f64> = (0..n)
        .map(|i| w[g.indptr[i]..g.indptr[i + 1]].iter().sum())
        .collect();
    let mean = diag.iter().sum::<f64>() / n.max(1) as f64;
    let ridge = 1e-12 * mean;
    let apply = |x: &[f64], y: &mut [f64]| {
        y.par_iter_mut().enumerate().for_each(|(i, yi)| {
            let mut s = (diag[i] + ridge) * x[i];
            for k in g.indptr[i]..g.indptr[i + 1] {
                s += w[k] * x[g.indices[k] as usize];
            }
            *yi = s;
        });
    };
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut x = vec![0.0; n];
    let mut res = r.to_vec();
    let mut p = res.clone();
    let mut ap = vec![0.0; n];
    let mut rr = dot(&res, &res);
    let stop = 1e-28 * rr.max(f64::MIN_POSITIVE);
    for _ in 0..(10 * n).max(100) {
        if rr <= stop {
            break;
        }
        apply(&p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            break;
        }
        let alpha = rr / pap;
        for i in 0..n {
            x[i] += alpha * p[i];
            res[i] -= alpha * ap[i];
        }
        let rr2 = dot(&res, &res);
        let beta = rr2 / rr;
        rr = rr2;
        for i in 0..n {
            p[i] = res[i] + beta * p[i];
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::super::Dense;
    use super::*;

    /// A unit cube's six faces (exact factors 0.2000438 opposite, 0.1999891 adjacent),
    /// perturbed: no reciprocity, rows off 1.
    fn perturbed_cube(area: [f64; 6]) -> Dense {
        let (po, pa) = (0.199_990_5_f64, 0.200_002_4_f64);
        let opposite = [1, 0, 3, 2, 5, 4];
        let mut data = vec![0.0; 36];
        for i in 0..6 {
            for j in 0..6 {
                if i != j {
                    let base = if opposite[i] == j { po } else { pa };
                    data[i * 6 + j] = base * (1.0 + 0.03 * (((i * 7 + j * 3) % 5) as f64 - 2.0));
                }
            }
        }
        Dense {
            n: 6,
            area: area.to_vec(),
            data,
        }
    }

    fn closed_and_reciprocal(f: &Csr) {
        let c = check(f, 1e-9);
        assert!(c.reciprocity < 1e-9, "{c:?}");
        assert!((c.row_sum_min - 1.0).abs() < 1e-9, "{c:?}");
        assert!((c.row_sum_max - 1.0).abs() < 1e-9, "{c:?}");
        assert_eq!(c.bound_violations, 0);
    }

    #[test]
    fn checks_find_what_is_wrong() {
        let mut d = perturbed_cube([1.0, 1.0, 2.0, 2.0, 0.5, 0.5]);
        d.data[2 * 6 + 3] = 0.0;
        for j in 0..6 {
            d.data[4 * 6 + j] = 0.0; // row 4 sees nothing
        }
        d.data[6 + 2] = 2.5; // A_1 F_12 = 2.5 > min(1, 2)
        let c = check(&d, 0.01);
        assert_eq!(c.empty, vec![4]);
        assert!(c.overfull.contains(&1));
        assert_eq!(c.bound_violations, 1);
        assert!(c.reciprocity > 0.5);
        assert_eq!(c.row_sum_min, 0.0);
    }

    #[test]
    fn normaf_and_least_squares_close_a_perturbed_enclosure() {
        for how in [Repair::NormAf, Repair::LeastSquares] {
            let mut f = Csr::from_dense(&perturbed_cube([1.0; 6]));
            repair(&mut f, how, 0.1, &[]).unwrap();
            closed_and_reciprocal(&f);
        }
    }

    #[test]
    fn open_repair_is_conservative_and_refuses_bad_matrices() {
        // Two plates seeing each other and the sky: rows 0.6 and 1.05, reciprocity off.
        let d = Dense {
            n: 2,
            area: vec![1.0, 1.0],
            data: vec![0.0, 0.6, 1.05, 0.0],
        };
        let mut f = Csr::from_dense(&d);
        repair(&mut f, Repair::Open, 0.5, &[]).unwrap();
        let c = check(&f, 1e-12);
        assert!(c.reciprocity < 1e-12);
        assert!(c.row_sum_max <= 1.0 + 1e-12);
        assert!((f.get(0, 1) - 0.825).abs() < 1e-12);
        // uDALES #359: View3D's F = 1.31 with a row sum of 1.56.
        let bad = Dense {
            n: 3,
            area: vec![1.0, 1.0, 1.0],
            data: vec![0.0, 1.31, 0.25, 0.3, 0.0, 0.2, 0.25, 0.2, 0.0],
        };
        let mut f = Csr::from_dense(&bad);
        let e = repair(
            &mut f,
            Repair::Open,
            0.1,
            &["wall".into(), "b".into(), "c".into()],
        )
        .unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("'wall'") && m.contains("1.56") && m.contains("recompute"),
            "{m}"
        );
    }

    #[test]
    fn repairs_keep_zeros_and_bounds() {
        let mut d = perturbed_cube([1.0, 1.0, 2.0, 2.0, 0.5, 0.5]);
        d.data[1] = 0.0;
        d.data[6] = 0.0;
        let f0 = Csr::from_dense(&d);
        for how in [Repair::NormAf, Repair::LeastSquares, Repair::Open] {
            let mut f = f0.clone();
            // The areas do not fit these factors (reciprocity moves rows a lot): let open take it.
            repair(&mut f, how, 10.0, &[]).unwrap();
            assert_eq!(f.get(0, 1), 0.0);
            assert_eq!(f.get(1, 0), 0.0);
            assert_eq!(check(&f, 0.0).bound_violations, 0);
        }
    }
}
