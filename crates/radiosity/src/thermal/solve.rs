//! The mixed exchange solve: known temperature, known flux or insulated per surface, with an
//! optional black environment (see [`super`] for the equations).
//!
//! Every row is `J_i - c_i sum_j F_ij J_j = d_i`:
//!
//! | known      | `c_i`       | `d_i`                                                  |
//! |------------|-------------|--------------------------------------------------------|
//! | `T_i`      | `1 - eps_i` | `eps_i sigma T_i^4 + (1 - eps_i) F_i,env sigma T_env^4` |
//! | `q_i`      | `1`         | `q_i + F_i,env sigma T_env^4`                           |
//!
//! Method: up to [`ExchangeParams::dense_max`] surfaces (default 2,000: 32 MiB, 5 Gflop) the
//! matrix `I - diag(c) F` is formed and factored by LU with partial pivoting (faer) — exact to
//! rounding, whatever the mix of conditions. Above it, Gauss-Seidel sweeps on `J` over the
//! stored factors (dense or sparse, never densified): `J_i <- (d_i + c_i sum_{j != i} F_ij
//! J_j) / (1 - c_i F_ii)`, until the largest change is below `tolerance` (default 1e-10)
//! times the largest `J`, or `max_iterations` (default 100,000) sweeps. Gauss-Seidel converges
//! for row sums `<= 1` with at least one known temperature or a leak to the environment (the
//! iteration matrix then has spectral radius `< 1`); a closed enclosure where every surface
//! has a known flux slows it to a crawl: use the dense solve there.
//!
//! Limits: a problem with no known temperature and no environment has no unique answer
//! (temperatures are defined up to the flux balance only) and is refused with
//! [`Error::InvalidArgument`]; so is a singular dense system.
//!
//! Cost: dense `8 n^2` bytes and `2/3 n^3` flops; iterative `O(nnz)` per sweep, memory `O(n)`
//! beyond the factors.

use super::{Condition, Factors};
use crate::error::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::{factor, solve as lu_solve};
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{MatMut, Par};
use rayon::prelude::*;

/// Parameters of [`solve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExchangeParams {
    /// Largest size solved by dense LU (default 2,000).
    pub dense_max: usize,
    /// Gauss-Seidel stops when the largest change of `J` is below this times the largest `J`.
    pub tolerance: f64,
    /// Gauss-Seidel sweep limit.
    pub max_iterations: usize,
}

impl Default for ExchangeParams {
    fn default() -> Self {
        ExchangeParams {
            dense_max: 2000,
            tolerance: 1e-10,
            max_iterations: 100_000,
        }
    }
}

/// The solved exchange, per surface (element or object, as the factors are).
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// Radiosity J, W/m^2.
    pub radiosity: Vec<f64>,
    /// Irradiation H, W/m^2.
    pub irradiation: Vec<f64>,
    /// Net flux q = J - H, W/m^2 (positive = net loss).
    pub heat_flux: Vec<f64>,
    /// Net power Q = q A, W.
    pub power: Vec<f64>,
    /// Temperature, K (given, or from the flux).
    pub temperature: Vec<f64>,
    /// The environment's net loss, W (0 without an environment).
    pub environment_power: f64,
    /// Power that left the scene without an environment to receive it, W.
    pub lost_power: f64,
    /// `"lu"` or `"gauss-seidel"`.
    pub method: &'static str,
    /// Sweeps (1 for LU).
    pub iterations: usize,
    /// Largest |J_i - c_i sum F_ij J_j - d_i| over the largest J, after the solve.
    pub residual: f64,
}

/// Solves the exchange for factors `f`, emissivities and conditions per surface, an optional
/// environment temperature, and `sigma`.
pub fn solve(
    f: &dyn Factors,
    emissivity: &[f64],
    condition: &[Condition],
    environment: Option<f64>,
    sigma: f64,
    params: &ExchangeParams,
) -> Result<Solution> {
    let n = f.len();
    if emissivity.len() != n || condition.len() != n {
        return Err(Error::InvalidArgument(format!(
            "thermal: {n} surfaces but {} emissivities and {} conditions",
            emissivity.len(),
            condition.len()
        )));
    }
    if let Some(k) = emissivity.iter().position(|e| !(*e > 0.0 && *e <= 1.0)) {
        return Err(Error::InvalidArgument(format!(
            "thermal: emissivity of surface {k} is {}, must be in (0, 1]",
            emissivity[k]
        )));
    }
    let row_sum: Vec<f64> = (0..n).into_par_iter().map(|i| f.row_sum(i)).collect();
    let leak: Vec<f64> = row_sum.iter().map(|s| (1.0 - s).max(0.0)).collect();
    let eb_env = environment.map_or(0.0, |t| sigma * t.powi(4));
    let has_t = condition
        .iter()
        .any(|c| matches!(c, Condition::Temperature(_)));
    let has_env = environment.is_some() && leak.iter().any(|l| *l > 1e-12);
    if n > 0 && !has_t && !has_env {
        return Err(Error::InvalidArgument(
            "thermal: no surface has a known temperature and nothing reaches an environment, \
             so the temperatures are not determined; give at least one temperature or an \
             environment"
                .into(),
        ));
    }
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    for i in 0..n {
        let eps = emissivity[i];
        match condition[i] {
            Condition::Temperature(t) => {
                c[i] = 1.0 - eps;
                d[i] = eps * sigma * t.powi(4) + (1.0 - eps) * leak[i] * eb_env;
            }
            Condition::HeatFlux(q) => {
                c[i] = 1.0;
                d[i] = q + leak[i] * eb_env;
            }
            Condition::Insulated => {
                c[i] = 1.0;
                d[i] = leak[i] * eb_env;
            }
        }
    }
    let (j, method, iterations) = if n <= params.dense_max {
        (dense_lu(f, &c, &d)?, "lu", 1)
    } else {
        let (j, it) = gauss_seidel(f, &c, &d, params)?;
        (j, "gauss-seidel", it)
    };
    // Results.
    let h: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut s = 0.0;
            f.for_each(i, &mut |k, x| s += x * j[k]);
            s + leak[i] * eb_env
        })
        .collect();
    let mut residual: f64 = 0.0;
    let mut q = vec![0.0; n];
    let mut power = vec![0.0; n];
    let mut temperature = vec![0.0; n];
    let jmax = j
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()))
        .max(f64::MIN_POSITIVE);
    let mut env_power = 0.0;
    let mut lost = 0.0;
    for i in 0..n {
        let hi_scene = h[i] - leak[i] * eb_env;
        residual = residual.max((j[i] - c[i] * hi_scene - d[i]).abs() / jmax);
        q[i] = j[i] - h[i];
        let a = f.area(i);
        power[i] = q[i] * a;
        temperature[i] = match condition[i] {
            Condition::Temperature(t) => t,
            _ => {
                let eps = emissivity[i];
                let eb = j[i] + q[i] * (1.0 - eps) / eps;
                (eb.max(0.0) / sigma).powf(0.25)
            }
        };
        let out = a * leak[i] * (eb_env - j[i]);
        if environment.is_some() {
            env_power += out;
        } else {
            lost += a * leak[i] * j[i];
        }
    }
    Ok(Solution {
        radiosity: j,
        irradiation: h,
        heat_flux: q,
        power,
        temperature,
        environment_power: env_power,
        lost_power: lost,
        method,
        iterations,
        residual,
    })
}

/// Solves `(I - diag(c) F) J = d` by LU with partial pivoting.
fn dense_lu(f: &dyn Factors, c: &[f64], d: &[f64]) -> Result<Vec<f64>> {
    let n = c.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    // Column-major: m[j * n + i] = M_ij.
    let mut m = vec![0.0f64; n * n];
    for i in 0..n {
        f.for_each(i, &mut |j, x| m[j * n + i] -= c[i] * x);
        m[i * n + i] += 1.0;
    }
    lu_solve_dense(&mut m, n, d.to_vec(), 1)
        .map_err(|e| Error::InvalidArgument(format!("thermal: {e}")))
}

/// Solves `M X = B` for a column-major `n x n` `M` (overwritten by its LU factors) and `k`
/// right-hand sides, column-major in `rhs`; errors if the result is not finite (singular).
pub(crate) fn lu_solve_dense(
    m: &mut [f64],
    n: usize,
    mut rhs: Vec<f64>,
    k: usize,
) -> std::result::Result<Vec<f64>, String> {
    let par = Par::rayon(0);
    let mut mm = MatMut::from_column_major_slice_mut(m, n, n);
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let mut scratch = MemBuffer::try_new(factor::lu_in_place_scratch::<usize, f64>(
        n,
        n,
        par,
        Default::default(),
    ))
    .map_err(|_| "LU scratch allocation failed".to_string())?;
    let (_, p) = factor::lu_in_place(
        mm.rb_mut(),
        &mut perm,
        &mut perm_inv,
        par,
        MemStack::new(&mut scratch),
        Default::default(),
    );
    let mut scratch = MemBuffer::try_new(lu_solve::solve_in_place_scratch::<usize, f64>(n, k, par))
        .map_err(|_| "LU scratch allocation failed".to_string())?;
    let x = MatMut::from_column_major_slice_mut(&mut rhs, n, k);
    lu_solve::solve_in_place(mm.rb(), mm.rb(), p, x, par, MemStack::new(&mut scratch));
    if rhs.iter().any(|v| !v.is_finite()) {
        return Err(
            "the system is singular (factor rows sum above 1, or every surface has a \
                    known flux in a closed enclosure)"
                .into(),
        );
    }
    Ok(rhs)
}

/// Gauss-Seidel sweeps on `J`; returns J and the number of sweeps.
fn gauss_seidel(
    f: &dyn Factors,
    c: &[f64],
    d: &[f64],
    params: &ExchangeParams,
) -> Result<(Vec<f64>, usize)> {
    let n = c.len();
    let mut j = d.to_vec();
    for it in 1..=params.max_iterations {
        let mut change: f64 = 0.0;
        let mut jmax: f64 = 0.0;
        for i in 0..n {
            let mut s = 0.0;
            let mut fii = 0.0;
            f.for_each(i, &mut |k, x| {
                if k == i {
                    fii = x;
                } else {
                    s += x * j[k];
                }
            });
            let new = (d[i] + c[i] * s) / (1.0 - c[i] * fii);
            if !new.is_finite() {
                return Err(Error::InvalidArgument(format!(
                    "thermal: Gauss-Seidel diverged at surface {i} (factor rows above 1?)"
                )));
            }
            change = change.max((new - j[i]).abs());
            jmax = jmax.max(new.abs());
            j[i] = new;
        }
        if change <= params.tolerance * jmax {
            return Ok((j, it));
        }
    }
    Err(Error::InvalidArgument(format!(
        "thermal: Gauss-Seidel did not converge in {} sweeps (a closed enclosure with only \
         known fluxes converges slowly: use fewer surfaces for the dense solve)",
        params.max_iterations
    )))
}

#[cfg(test)]
mod tests {
    use super::super::{Dense, SIGMA};
    use super::*;

    fn plates(gap_leak: f64) -> Dense {
        let f = 1.0 - gap_leak;
        Dense {
            n: 2,
            area: vec![1.0, 1.0],
            data: vec![0.0, f, f, 0.0],
        }
    }

    #[test]
    fn gauss_seidel_agrees_with_lu_on_every_condition() {
        // Three facing surfaces, partly open, one of each condition.
        let f = Dense {
            n: 3,
            area: vec![1.0, 2.0, 1.5],
            data: vec![
                0.0, 0.4, 0.3, //
                0.2, 0.1, 0.3, //
                0.2, 0.4, 0.0,
            ],
        };
        let eps = [0.3, 0.8, 0.6];
        let cond = [
            Condition::Temperature(900.0),
            Condition::HeatFlux(-2000.0),
            Condition::Insulated,
        ];
        let lu = solve(&f, &eps, &cond, Some(280.0), SIGMA, &Default::default()).unwrap();
        let params = ExchangeParams {
            dense_max: 0,
            tolerance: 1e-13,
            ..Default::default()
        };
        let gs = solve(&f, &eps, &cond, Some(280.0), SIGMA, &params).unwrap();
        assert_eq!(gs.method, "gauss-seidel");
        for i in 0..3 {
            assert!((lu.radiosity[i] - gs.radiosity[i]).abs() < 1e-8 * lu.radiosity[i]);
        }
        assert!((lu.heat_flux[1] + 2000.0).abs() < 1e-8);
        assert!(lu.heat_flux[2].abs() < 1e-8);
        let total: f64 = lu.power.iter().sum::<f64>() + lu.environment_power;
        assert!(total.abs() < 1e-8 * lu.power[0].abs(), "{total}");
        assert!(lu.residual < 1e-12);
    }

    #[test]
    fn black_plates_exchange_sigma_dt4() {
        let s = solve(
            &plates(0.0),
            &[1.0, 1.0],
            &[Condition::Temperature(600.0), Condition::Temperature(300.0)],
            None,
            SIGMA,
            &Default::default(),
        )
        .unwrap();
        let want = SIGMA * (600f64.powi(4) - 300f64.powi(4));
        assert!((s.heat_flux[0] - want).abs() < 1e-9 * want);
        assert!((s.heat_flux[1] + want).abs() < 1e-9 * want);
    }

    #[test]
    fn undetermined_problem_is_refused() {
        let e = solve(
            &plates(0.0),
            &[0.5, 0.5],
            &[Condition::Insulated, Condition::HeatFlux(0.0)],
            Some(300.0),
            SIGMA,
            &Default::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("not determined"), "{e}");
    }

    #[test]
    fn insulated_surface_open_to_environment_takes_its_temperature() {
        // Leaky plates, both insulated: in equilibrium with the environment.
        let s = solve(
            &plates(0.3),
            &[0.5, 0.9],
            &[Condition::Insulated, Condition::Insulated],
            Some(310.0),
            SIGMA,
            &Default::default(),
        )
        .unwrap();
        for t in &s.temperature {
            assert!((t - 310.0).abs() < 1e-9, "{t}");
        }
    }
}
