//! Direct solve: `b = (I - rho F)^-1 e` by LU factorisation with partial pivoting (faer), in
//! `f64`.
//!
//! Method: build `M = I - diag(rho_c) F` column by column (columns of `F` from
//! [`Transport::column`]), factor it in place, and solve for the channels as right-hand sides.
//! `M` depends on the channel through `rho`, so channels whose reflectance columns are equal
//! share one factorisation (grey scenes: one LU, three right-hand sides); otherwise each
//! distinct channel is factored in turn (up to three LUs, one at a time, so memory does not
//! grow). A channel with no emission anywhere is zero and costs nothing. For `rho < 1` and row
//! sums `<= 1`, `M` is strictly diagonally dominant, so it is invertible and pivoting is stable.
//!
//! Parameters ([`SolveParams`]): `memory_limit_bytes` (4 GiB) bounds the `8 n^2` bytes of `M`
//! (n = 23 170 at 4 GiB); `direct_max_elements` (20 000) bounds the time: the factorisation is
//! `2/3 n^3` flops, 5.3 Tflop at 20 000 elements (not yet timed on this project's
//! machines; minutes at tens of Gflop/s). Both are refused with [`Error::TooLarge`] before any
//! work. `tolerance` and `max_iterations` are ignored: one step solves.
//!
//! Residual: after the solve, the exact relative residual (one [`Transport::apply`], power
//! norm, see [`super`]); it measures only rounding (about `1e-15`). [`Solver::converged`] is
//! true once solved, whatever the tolerance.
//!
//! Cost: `O(n^2)` to build, `2/3 n^3` per distinct channel to factor, `O(n^2)` to solve.
//! Memory `8 n^2` bytes plus the transport's own. Use it for reference answers and small scenes.

use glam::DVec3;
use rayon::prelude::*;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::{factor, solve as lu_solve};
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{MatMut, Par};

use super::{SolveParams, Solver, System};
use crate::error::{Error, Result};
use crate::transport::Transport;

/// Direct (LU) solver state.
pub struct Direct<'a> {
    system: System<'a>,
    transport: &'a dyn Transport,
    memory_limit: u128,
    b: Vec<DVec3>,
    residual: f64,
    iterations: usize,
}

/// Bytes of the `n x n` `f64` matrix and the right-hand sides.
pub fn bytes_for(n: usize) -> u128 {
    let n = n as u128;
    8 * n * n + 8 * 3 * n
}

fn mib(bytes: u128) -> f64 {
    bytes as f64 / (1024.0 * 1024.0)
}

fn too_large(n: usize, limit: u128, why: &str) -> Error {
    Error::TooLarge {
        what: format!("the direct solver's {n} x {n} matrix ({why})"),
        needed_mib: mib(bytes_for(n)),
        limit_mib: mib(limit),
        hint: "use an iterative solver (gauss-seidel, jacobi, southwell), or raise the limit"
            .into(),
    }
}

impl<'a> Direct<'a> {
    /// Validates the input and refuses sizes over the memory or time bound.
    pub fn new(
        system: System<'a>,
        transport: &'a dyn Transport,
        params: &SolveParams,
    ) -> Result<Self> {
        params.validate()?;
        let n = transport.len();
        system.validate(n)?;
        if n > params.direct_max_elements {
            return Err(too_large(
                n,
                bytes_for(params.direct_max_elements),
                &format!(
                    "{n} elements is above the time bound of {} elements, since LU takes 2/3 n^3 \
                     flops; the limit shown is that size's memory",
                    params.direct_max_elements
                ),
            ));
        }
        if bytes_for(n) > params.memory_limit_bytes {
            return Err(too_large(n, params.memory_limit_bytes, "memory limit"));
        }
        Ok(Direct {
            system,
            transport,
            memory_limit: params.memory_limit_bytes,
            b: system.emission.to_vec(),
            residual: f64::INFINITY,
            iterations: 0,
        })
    }

    /// Solves the channels in `group` (which share one reflectance column) with one LU.
    fn solve_group(&mut self, rho_channel: usize, group: &[usize]) -> Result<()> {
        let n = self.b.len();
        let sys = self.system;
        let mut data: Vec<f64> = Vec::new();
        data.try_reserve_exact(n * n)
            .map_err(|_| too_large(n, self.memory_limit, "allocation failed"))?;
        data.resize(n * n, 0.0);
        let transport = self.transport;
        data.par_chunks_mut(n).enumerate().for_each_init(
            || vec![0.0f32; n],
            |col, (j, out)| {
                transport.column(j, col);
                for i in 0..n {
                    out[i] = -sys.rho[i][rho_channel] * col[i] as f64;
                }
                out[j] += 1.0;
            },
        );
        let k = group.len();
        let mut rhs = vec![0.0f64; n * k];
        for (g, &c) in group.iter().enumerate() {
            for i in 0..n {
                rhs[g * n + i] = sys.emission[i][c];
            }
        }
        let par = Par::rayon(0);
        let mut m = MatMut::from_column_major_slice_mut(&mut data, n, n);
        let mut perm = vec![0usize; n];
        let mut perm_inv = vec![0usize; n];
        let oom = |_| too_large(n, self.memory_limit, "scratch allocation failed");
        let mut scratch = MemBuffer::try_new(factor::lu_in_place_scratch::<usize, f64>(
            n,
            n,
            par,
            Default::default(),
        ))
        .map_err(oom)?;
        let (_, p) = factor::lu_in_place(
            m.rb_mut(),
            &mut perm,
            &mut perm_inv,
            par,
            MemStack::new(&mut scratch),
            Default::default(),
        );
        let mut scratch =
            MemBuffer::try_new(lu_solve::solve_in_place_scratch::<usize, f64>(n, k, par))
                .map_err(oom)?;
        let x = MatMut::from_column_major_slice_mut(&mut rhs, n, k);
        // L (unit lower) and U share the factored storage.
        lu_solve::solve_in_place(m.rb(), m.rb(), p, x, par, MemStack::new(&mut scratch));
        for (g, &c) in group.iter().enumerate() {
            for i in 0..n {
                let v = rhs[g * n + i];
                if !v.is_finite() {
                    return Err(Error::InvalidArgument(format!(
                        "direct: the system is singular (element {i}); form-factor row sums \
                         are probably above 1"
                    )));
                }
                self.b[i][c] = v;
            }
        }
        Ok(())
    }
}

impl Solver for Direct<'_> {
    fn name(&self) -> &'static str {
        "direct"
    }

    fn step(&mut self) -> Result<()> {
        if self.iterations > 0 {
            return Ok(());
        }
        let n = self.b.len();
        let sys = self.system;
        let mut assigned = [false; 3];
        for c in 0..3 {
            if assigned[c] {
                continue;
            }
            let same = |d: usize| (0..n).all(|i| sys.rho[i][d] == sys.rho[i][c]);
            let group: Vec<usize> = (c..3).filter(|&d| !assigned[d] && same(d)).collect();
            for &d in &group {
                assigned[d] = true;
            }
            let lit: Vec<usize> = group
                .into_iter()
                .filter(|&d| (0..n).any(|i| sys.emission[i][d] != 0.0))
                .collect();
            // Unlit channels stay at b = e = 0.
            if !lit.is_empty() {
                self.solve_group(c, &lit)?;
            }
        }
        self.residual = sys.relative_residual(self.transport, &self.b)?;
        self.iterations = 1;
        Ok(())
    }

    fn residual(&self) -> f64 {
        self.residual
    }

    fn converged(&self) -> bool {
        self.iterations > 0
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
    use crate::form_factor::FormFactorMatrix;
    use crate::progress::NoProgress;
    use crate::solve::{solve, SolverKind};
    use crate::transport::DenseTransport;

    /// Three channels with different reflectances need different matrices: compare with the
    /// closed form of the two-patch system b1 = e + r f b2, b2 = r f b1 => b1 = e / (1 - r^2 f^2).
    #[test]
    fn coloured_reflectance_uses_one_matrix_per_channel() {
        let f = 0.8f32;
        let m = FormFactorMatrix {
            n: 2,
            data: vec![0.0, f, f, 0.0],
        };
        let t = DenseTransport::new(m).unwrap();
        let r = DVec3::new(0.2, 0.5, 0.9);
        let rho = vec![r, r];
        let e = vec![DVec3::new(1.0, 2.0, 3.0), DVec3::ZERO];
        let area = [1.0, 1.0];
        let sys = System::new(&area, &rho, &e);
        let s = solve(
            SolverKind::Direct,
            &sys,
            &t,
            &SolveParams::default(),
            &NoProgress,
        )
        .unwrap();
        let f = f as f64;
        let b1 = e[0] / (DVec3::ONE - r * r * f * f);
        let b2 = r * f * b1;
        assert!((s.b[0] - b1).abs().max_element() < 1e-12);
        assert!((s.b[1] - b2).abs().max_element() < 1e-12);
        assert_eq!(s.iterations, 1);
        assert!(s.residual < 1e-14);
    }

    #[test]
    fn refuses_sizes_over_the_bounds() {
        let n = 300;
        let m = FormFactorMatrix {
            n,
            data: vec![0.0; n * n],
        };
        let t = DenseTransport::new(m).unwrap();
        let area = vec![1.0; n];
        let rho = vec![DVec3::splat(0.5); n];
        let e = vec![DVec3::ONE; n];
        let sys = System::new(&area, &rho, &e);
        let mem = SolveParams {
            memory_limit_bytes: 8 * 299 * 299,
            ..Default::default()
        };
        let err = Direct::new(sys, &t, &mem).err().unwrap();
        assert!(matches!(err, Error::TooLarge { .. }));
        assert!(err.to_string().contains("memory limit"), "{err}");
        let time = SolveParams {
            direct_max_elements: 299,
            ..Default::default()
        };
        let err = Direct::new(sys, &t, &time).err().unwrap();
        assert!(err.to_string().contains("time bound"), "{err}");
        // With no form factors at all, b = e.
        let mut ok = Direct::new(sys, &t, &SolveParams::default()).unwrap();
        ok.step().unwrap();
        assert!(ok.radiosity().iter().all(|b| *b == DVec3::ONE));
    }
}
