//! Gauss-Seidel iteration: gathering sweeps that use each new value at once.
//!
//! Method (Cohen & Greenberg 1985 solved the radiosity system this way): for `i = 0..n` in
//! order,
//!
//! ```text
//! g_i = (e_i + rho_i sum_{j != i} f_ij b_j) / (1 - rho_i f_ii)       (b_j already new for j < i)
//! b_i <- b_i + w (g_i - b_i)
//! ```
//!
//! starting from `b = e`. The diagonal `f_ii` (zero for planar elements) is split off, so this
//! is the true Gauss-Seidel of `(I - rho F) b = e`; `w = 1` (the default) is plain
//! Gauss-Seidel, `1 < w < 2` successive overrelaxation (SOR). For `rho < 1` and row sums `<= 1`
//! the matrix is strictly diagonally dominant, so `w = 1` always converges, monotonically from
//! below; SOR converges for `0 < w <= 1` and usually for `w` a little above 1.
//!
//! Rows as needed: rows come from [`Transport::dense`] when stored (no copy), otherwise a block
//! of rows is computed in parallel ([`Transport::row`]) and then used in order, so an
//! on-demand operator costs `n` row evaluations per sweep and `ROW_BLOCK_BYTES` of buffer.
//!
//! Parameters ([`SolveParams`]): `tolerance` (1e-6), `max_iterations` (1000, sweeps),
//! `overrelaxation` (1, off).
//!
//! Residual: each sweep also evaluates, with the same rows, the exact residual of the vector
//! the sweep *started from* (the previous iterate). [`Solver::residual`] is that value: it lags
//! one sweep behind [`Solver::radiosity`], which is one sweep better (for `w = 1` the error
//! shrinks each sweep by at least `rho_max` in the max norm). So a converged solve has
//! run one sweep past the first iterate measured below tolerance and returns that newer one.
//! Before the first step the residual is that of `b = e` computed with one [`Transport::apply`].
//!
//! Cost: per sweep `4 n^2` flops per channel (two dot products per row, sequential), plus the
//! rows; memory 2 vectors of `n` and the row block. Needs about half the sweeps of Jacobi.

use glam::DVec3;
use rayon::prelude::*;

use super::{check_finite, l1, power_norm, ratio, SolveParams, Solver, System};
use crate::error::{Error, Result};
use crate::transport::{dot_row, Transport};

/// Most bytes of the buffer of rows computed ahead in parallel for an on-demand operator.
pub const ROW_BLOCK_BYTES: usize = 32 << 20;

/// Gauss-Seidel solver state.
pub struct GaussSeidel<'a> {
    system: System<'a>,
    transport: &'a dyn Transport,
    tolerance: f64,
    w: f64,
    b: Vec<DVec3>,
    prev: Vec<DVec3>,
    rows: Vec<f32>,
    block: usize,
    residual: f64,
    iterations: usize,
}

impl<'a> GaussSeidel<'a> {
    /// Validates the input and evaluates the residual of `b = e`.
    pub fn new(
        system: System<'a>,
        transport: &'a dyn Transport,
        params: &SolveParams,
    ) -> Result<Self> {
        params.validate()?;
        let n = transport.len();
        system.validate(n)?;
        let block = if transport.dense().is_some() || n == 0 {
            0
        } else {
            (ROW_BLOCK_BYTES / (4 * n)).clamp(rayon::current_num_threads().max(1), n.max(1))
        };
        let b = system.emission.to_vec();
        let residual = system.relative_residual(transport, &b)?;
        check_finite("gauss-seidel", residual)?;
        Ok(GaussSeidel {
            system,
            transport,
            tolerance: params.tolerance,
            w: params.overrelaxation,
            prev: b.clone(),
            b,
            rows: vec![0.0; block * n],
            block,
            residual,
            iterations: 0,
        })
    }

    /// Updates element `i` from its row; returns the residual of `prev` at `i`.
    #[inline]
    fn update(&mut self, i: usize, row: &[f32]) -> Result<DVec3> {
        let s = &self.system;
        let old = dot_row(row, &self.prev);
        let r_prev = s.emission[i] + s.rho[i] * old - self.prev[i];
        let fii = row[i] as f64;
        let diag = DVec3::ONE - s.rho[i] * fii;
        if diag.min_element() <= 0.0 {
            return Err(Error::InvalidArgument(format!(
                "gauss-seidel: 1 - rho_i f_ii <= 0 at element {i} (f_ii = {fii})"
            )));
        }
        let mixed = dot_row(row, &self.b) - fii * self.b[i];
        let g = (s.emission[i] + s.rho[i] * mixed) / diag;
        let bi = self.b[i];
        self.b[i] = bi + self.w * (g - bi);
        Ok(r_prev)
    }
}

/// One sweep over the rows of a stored matrix; returns the residual numerator.
fn sweep_dense(gs: &mut GaussSeidel<'_>, transport: &dyn Transport) -> Result<f64> {
    let mut num = 0.0;
    if let Some(m) = transport.dense() {
        for i in 0..m.n {
            let r = gs.update(i, m.row(i))?;
            num += gs.system.area[i] * l1(r);
        }
    }
    Ok(num)
}

impl Solver for GaussSeidel<'_> {
    fn name(&self) -> &'static str {
        "gauss-seidel"
    }

    fn step(&mut self) -> Result<()> {
        let n = self.b.len();
        self.prev.copy_from_slice(&self.b);
        let transport = self.transport;
        let num = if transport.dense().is_some() {
            sweep_dense(self, transport)?
        } else {
            let mut num = 0.0;
            let mut rows = std::mem::take(&mut self.rows);
            let mut start = 0;
            while start < n {
                let end = (start + self.block).min(n);
                rows[..(end - start) * n]
                    .par_chunks_mut(n)
                    .enumerate()
                    .for_each(|(k, row)| transport.row(start + k, row));
                for i in start..end {
                    let row = &rows[(i - start) * n..(i - start + 1) * n];
                    match self.update(i, row) {
                        Ok(r) => num += self.system.area[i] * l1(r),
                        Err(e) => {
                            self.rows = rows;
                            return Err(e);
                        }
                    }
                }
                start = end;
            }
            self.rows = rows;
            num
        };
        self.residual = ratio(num, power_norm(self.system.area, &self.prev));
        self.iterations += 1;
        check_finite("gauss-seidel", self.residual)
    }

    fn residual(&self) -> f64 {
        self.residual
    }

    fn converged(&self) -> bool {
        self.residual <= self.tolerance
    }

    fn radiosity(&self) -> &[DVec3] {
        &self.b
    }

    fn iterations(&self) -> usize {
        self.iterations
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::FormFactorMethod;
    use crate::progress::NoProgress;
    use crate::transport::synthetic::{Enclosure, RandomReciprocal};
    use crate::transport::{DenseTransport, OnDemand};

    /// The reported residual is exactly the residual of the iterate the sweep started from,
    /// and iterates grow monotonically from below.
    #[test]
    fn residual_is_that_of_the_previous_iterate() {
        let method = RandomReciprocal::open(40, 5, 0.5);
        let m = method.matrix(u128::MAX, &NoProgress).unwrap();
        let t = DenseTransport::new(m).unwrap();
        let rho: Vec<DVec3> = (0..40)
            .map(|i| DVec3::new(0.8, 0.5, 0.2 + 0.01 * i as f64))
            .collect();
        let e: Vec<DVec3> = (0..40)
            .map(|i| if i % 7 == 0 { DVec3::ONE } else { DVec3::ZERO })
            .collect();
        let sys = System::new(method.areas(), &rho, &e);
        let mut s = GaussSeidel::new(sys, &t, &SolveParams::default()).unwrap();
        let initial = sys.relative_residual(&t, &e).unwrap();
        assert!((s.residual() - initial).abs() <= 1e-12 * initial);
        for _ in 0..4 {
            let before = s.radiosity().to_vec();
            s.step().unwrap();
            let exact = sys.relative_residual(&t, &before).unwrap();
            assert!(
                (s.residual() - exact).abs() <= 1e-9 * exact,
                "{} vs {exact}",
                s.residual()
            );
            // Monotone from below (w = 1, non-negative data).
            for (a, b) in before.iter().zip(s.radiosity()) {
                assert!(b.cmpge(*a - DVec3::splat(1e-15)).all());
            }
        }
    }

    /// On-demand rows in blocks give the same sweeps as the stored matrix, bit for bit.
    #[test]
    fn blocked_rows_match_dense() {
        let method = Enclosure::new((1..=30).map(|i| i as f64).collect()).unwrap();
        let m = method.matrix(u128::MAX, &NoProgress).unwrap();
        let dense = DenseTransport::new(m).unwrap();
        let lazy = OnDemand::new(&method);
        let rho = vec![DVec3::splat(0.7); 30];
        let e: Vec<DVec3> = (0..30).map(|i| DVec3::splat((i % 3) as f64)).collect();
        let sys = System::new(method.areas(), &rho, &e);
        let mut a = GaussSeidel::new(sys, &dense, &SolveParams::default()).unwrap();
        let mut b = GaussSeidel::new(sys, &lazy, &SolveParams::default()).unwrap();
        b.block = 7; // several blocks, the last one short
        b.rows = vec![0.0; 7 * 30];
        for _ in 0..3 {
            a.step().unwrap();
            b.step().unwrap();
            assert_eq!(a.radiosity(), b.radiosity());
            assert_eq!(a.residual(), b.residual());
        }
    }
}
