//! Jacobi iteration: synchronous gathering sweeps.
//!
//! Method: `b <- b + w (e + rho F b - b)`, starting from `b = e`. With `w = 1` (the default)
//! this is `b <- e + rho F b`, the truncated Neumann series `sum_k (rho F)^k e`: sweep `k` adds
//! the light of bounce `k`, so every iterate is a lower bound of the solution. (This is the
//! "Jacobi" of the radiosity literature, e.g. Cohen & Wallace 1993, ch. 5; it does not split
//! off the diagonal `rho_i f_ii`, which is zero for planar elements.)
//!
//! Parameters ([`SolveParams`]): `tolerance` (1e-6), `max_iterations` (1000), `overrelaxation`
//! `w` (1, off). Weighted Jacobi converges for `0 < w < 2 / (1 + rho_max)`; `w > 1` helps
//! little, `w < 1` slows it down.
//!
//! Residual: exact. Each step applies the operator once to the new iterate, so
//! [`Solver::residual`] is `||e + rho F b - b|| / ||b||` (power norm, see [`super`]) of
//! exactly the vector [`Solver::radiosity`] returns. Construction applies it once too.
//!
//! Cost: one [`Transport::apply`] per step (parallel over rows; `2 n^2` flops per channel for
//! a dense matrix, `n` form-factor rows on demand); memory 3 vectors of `n`. Converges like
//! `rho_max^k` (about 130 sweeps per 6 digits at `rho = 0.9`); Gauss-Seidel needs fewer
//! sweeps but is sequential.

use glam::DVec3;

use super::{check_finite, power_norm, ratio, SolveParams, Solver, System};
use crate::error::Result;
use crate::transport::Transport;

/// Jacobi solver state.
pub struct Jacobi<'a> {
    system: System<'a>,
    transport: &'a dyn Transport,
    tolerance: f64,
    w: f64,
    b: Vec<DVec3>,
    /// `e + rho F b - b` for the current `b`.
    r: Vec<DVec3>,
    fb: Vec<DVec3>,
    residual: f64,
    iterations: usize,
}

impl<'a> Jacobi<'a> {
    /// Validates the input and evaluates the residual of `b = e`.
    pub fn new(
        system: System<'a>,
        transport: &'a dyn Transport,
        params: &SolveParams,
    ) -> Result<Self> {
        params.validate()?;
        let n = transport.len();
        system.validate(n)?;
        let mut me = Jacobi {
            system,
            transport,
            tolerance: params.tolerance,
            w: params.overrelaxation,
            b: system.emission.to_vec(),
            r: vec![DVec3::ZERO; n],
            fb: vec![DVec3::ZERO; n],
            residual: 0.0,
            iterations: 0,
        };
        me.evaluate();
        check_finite("jacobi", me.residual)?;
        Ok(me)
    }

    /// `r = e + rho F b - b` and the relative residual.
    fn evaluate(&mut self) {
        self.transport.apply(&self.b, &mut self.fb);
        let s = &self.system;
        for i in 0..self.b.len() {
            self.r[i] = s.emission[i] + s.rho[i] * self.fb[i] - self.b[i];
        }
        self.residual = ratio(power_norm(s.area, &self.r), power_norm(s.area, &self.b));
    }

    /// The latest irradiance `H = F b` (of the current `b`).
    pub fn irradiance(&self) -> &[DVec3] {
        &self.fb
    }
}

impl Solver for Jacobi<'_> {
    fn name(&self) -> &'static str {
        "jacobi"
    }

    fn step(&mut self) -> Result<()> {
        for (b, r) in self.b.iter_mut().zip(&self.r) {
            *b += self.w * *r;
        }
        self.evaluate();
        self.iterations += 1;
        check_finite("jacobi", self.residual)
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
    use crate::solve::l1;
    use crate::transport::synthetic::Enclosure;
    use crate::transport::DenseTransport;

    /// In the enclosure with uniform rho, sweep k gives exactly e (1 - rho^(k+1)) / (1 - rho):
    /// the first k+1 bounces.
    #[test]
    fn sweeps_add_one_bounce_each() {
        let method = Enclosure::new(vec![1.0, 2.0, 3.0]).unwrap();
        let m = method.matrix(u128::MAX, &NoProgress).unwrap();
        let t = DenseTransport::new(m).unwrap();
        let rho = vec![DVec3::splat(0.5); 3];
        let e = vec![DVec3::new(1.0, 2.0, 0.0); 3];
        let sys = System::new(method.areas(), &rho, &e);
        let mut s = Jacobi::new(sys, &t, &SolveParams::default()).unwrap();
        for k in 1..=5 {
            s.step().unwrap();
            let want = (1.0 - 0.5f64.powi(k + 1)) / 0.5;
            for b in s.radiosity() {
                assert!((b.x - want).abs() < 1e-6 && (b.y - 2.0 * want).abs() < 1e-6);
                assert_eq!(b.z, 0.0);
            }
            // The reported residual is the exact one of the returned vector.
            let exact = sys.relative_residual(&t, s.radiosity()).unwrap();
            assert!((s.residual() - exact).abs() <= 1e-12 * exact.max(1e-300));
        }
    }

    #[test]
    fn l1_is_summed_over_channels() {
        assert_eq!(l1(DVec3::new(1.0, -2.0, 0.5)), 3.5);
    }
}
