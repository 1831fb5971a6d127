//! Solvers of the discrete radiosity equation
//!
//! ```text
//! b_i = e_i + rho_i sum_j f_ij b_j        (per colour channel, all three at once as DVec3)
//! ```
//!
//! where `b` is radiosity (W/m^2), `e` emitted radiosity (`pi L_e`), `rho` diffuse reflectance
//! and `f_ij` form factors, given by a [`Transport`] operator. One file per solver, chosen by
//! name with [`SolverKind`]:
//!
//! | name           | method                                   | cost per step            |
//! |----------------|------------------------------------------|--------------------------|
//! | `direct`       | LU of `I - rho F` ([`direct`])           | `2/3 n^3` flops, once    |
//! | `jacobi`       | synchronous gathering ([`jacobi`])       | one `apply` (parallel)   |
//! | `gauss-seidel` | gathering with new values ([`gauss_seidel`]) | `n` rows, sequential updates |
//! | `southwell`    | progressive shooting ([`southwell`])     | a batch of columns       |
//! | `mc-shooting`  | Monte Carlo shooting ([`mc_shooting`])   | a batch of rays          |
//! | `mc-gathering` | Monte Carlo gathering ([`mc_gathering`]) | a batch of rays          |
//! | `hierarchical` | hierarchical radiosity with clusters ([`hierarchical`]) | a refinement pass |
//!
//! The Monte Carlo solvers take the mesh's rays ([`crate::transport::stochastic`]), not a
//! [`Transport`]; their residual is an estimated relative RMS error ([`monte_carlo`]). The
//! hierarchical solver makes its own links between nodes of a hierarchy over the mesh (no
//! element-to-element matrix); its residual is the area-weighted RMS change between two
//! refinement passes.
//!
//! # Residual and stopping
//!
//! All solvers measure error with the same norm, the **power norm**
//! `||v|| = sum_i A_i (|v_i.x| + |v_i.y| + |v_i.z|)` (area-weighted L1, summed over channels: the
//! total power a radiosity vector carries). The relative residual is
//!
//! ```text
//! residual(b) = ||e + rho F b - b|| / ||b||         (0 when both are 0)
//! ```
//!
//! For a reciprocal `F` with row sums `<= 1`, `F` does not increase this norm, so the error
//! satisfies `||b - b*|| <= residual ||b|| / (1 - rho_max)`. Iterative solvers stop when the
//! residual is `<= tolerance` or after `max_iterations` steps; what each reports as its
//! residual (exact, or a one-step-old or an upper estimate) is said in its file. Stopping early
//! always leaves a valid, physically plausible estimate (non-negative, below the solution for
//! non-negative `F` and `e`, for Jacobi, Gauss-Seidel and Southwell without overrelaxation).
//!
//! [`System::relative_residual`] evaluates the exact residual of any vector (one `apply`).
//!
//! # Validation
//!
//! Lengths of area, rho and emission must equal the transport's `len`; areas finite and
//! `> 0`; every rho channel finite in `[0, 1)`; emission finite and `>= 0`. Violations are
//! [`Error::InvalidArgument`]. A solver whose iterate becomes non-finite (a transport with row
//! sums far above 1) stops with [`Error::InvalidArgument`].

pub mod direct;
pub mod gauss_seidel;
pub mod hierarchical;
pub mod jacobi;
pub mod mc_gathering;
pub mod mc_shooting;
pub mod monte_carlo;
pub mod southwell;

use std::borrow::Cow;
use std::fmt;
use std::str::FromStr;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::transport::Transport;

/// Which solver to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SolverKind {
    /// LU factorisation (exact, `O(n^3)`, `8 n^2` bytes).
    Direct,
    /// Jacobi gathering sweeps.
    Jacobi,
    /// Gauss-Seidel gathering sweeps.
    GaussSeidel,
    /// Southwell progressive refinement (shooting).
    Southwell,
    /// Monte Carlo shooting (stochastic relaxation, power formulation): no form factors,
    /// rays cast from the scene's geometry ([`mc_shooting`]).
    McShooting,
    /// Monte Carlo gathering (stochastic Jacobi): no form factors ([`mc_gathering`]).
    McGathering,
    /// Hierarchical radiosity with clustering: links between nodes of a hierarchy over the
    /// mesh, refined by power ([`hierarchical`]).
    Hierarchical,
}

impl SolverKind {
    /// Every solver that iterates a [`Transport`] (form factors), in the order of the table
    /// above: what [`new_solver`] and [`solve`] accept.
    pub const ALL: [SolverKind; 4] = [
        SolverKind::Direct,
        SolverKind::Jacobi,
        SolverKind::GaussSeidel,
        SolverKind::Southwell,
    ];

    /// The Monte Carlo solvers: they need the mesh and its rays, not a [`Transport`], and run
    /// through [`crate::pipeline`].
    pub const MONTE_CARLO: [SolverKind; 2] = [SolverKind::McShooting, SolverKind::McGathering];

    /// Every solver name, form-factor solvers first, then Monte Carlo, then hierarchical (the
    /// one table the CLI and Python use).
    pub fn names() -> Vec<&'static str> {
        Self::ALL
            .iter()
            .chain(Self::MONTE_CARLO.iter())
            .chain([SolverKind::Hierarchical].iter())
            .map(|k| k.name())
            .collect()
    }

    /// Whether the solver samples the transport by rays instead of using form factors.
    pub fn is_monte_carlo(self) -> bool {
        Self::MONTE_CARLO.contains(&self)
    }

    /// The solver's name, as accepted by [`FromStr`].
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Direct => "direct",
            SolverKind::Jacobi => "jacobi",
            SolverKind::GaussSeidel => "gauss-seidel",
            SolverKind::Southwell => "southwell",
            SolverKind::McShooting => "mc-shooting",
            SolverKind::McGathering => "mc-gathering",
            SolverKind::Hierarchical => "hierarchical",
        }
    }
}

impl fmt::Display for SolverKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SolverKind {
    type Err = Error;

    /// Case-insensitive; `gauss_seidel` and `gs` are accepted for `gauss-seidel`, and
    /// `progressive` for `southwell`.
    fn from_str(s: &str) -> Result<Self> {
        let lower = s.trim().to_ascii_lowercase();
        let kind = match lower.as_str() {
            "direct" | "lu" => SolverKind::Direct,
            "jacobi" => SolverKind::Jacobi,
            "gauss-seidel" | "gauss_seidel" | "gs" => SolverKind::GaussSeidel,
            "southwell" | "progressive" => SolverKind::Southwell,
            "mc-shooting" | "mc_shooting" => SolverKind::McShooting,
            "mc-gathering" | "mc_gathering" => SolverKind::McGathering,
            "hierarchical" | "hr" => SolverKind::Hierarchical,
            _ => {
                return Err(Error::UnknownName {
                    kind: "solver",
                    name: s.to_string(),
                    valid: SolverKind::names().join(", "),
                })
            }
        };
        Ok(kind)
    }
}

/// Default memory limit of the direct solver's matrix: 4 GiB.
pub const DEFAULT_DIRECT_MEMORY_LIMIT: u128 = 4 << 30;

/// Default largest `n` the direct solver accepts (see [`direct`] for the time it takes).
pub const DEFAULT_DIRECT_MAX_ELEMENTS: usize = 20_000;

/// Parameters shared by the solvers; each ignores what it does not use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveParams {
    /// Stop when the relative residual (or Southwell's unshot fraction) is at most this.
    /// Default `1e-6`. `0` runs to `max_iterations`.
    pub tolerance: f64,
    /// Most steps (sweeps, or Southwell batches); at least 1. Default 1000.
    pub max_iterations: usize,
    /// Relaxation factor `w` in `(0, 2)`; `1` (the default) is off. Jacobi: weighted Jacobi
    /// `b += w r`; Gauss-Seidel: SOR; Southwell: each shot sends `w` times the unshot
    /// radiosity (Feda & Purgathofer 1992 style overshooting).
    pub overrelaxation: f64,
    /// Southwell: shots per step; `None` (the default) means `n`, so a step costs about one
    /// gathering sweep.
    pub shots_per_step: Option<usize>,
    /// Direct: most bytes for its `n x n` `f64` matrix. Default 4 GiB.
    pub memory_limit_bytes: u128,
    /// Direct: largest `n` (a time bound). Default 20 000.
    pub direct_max_elements: usize,
}

impl Default for SolveParams {
    fn default() -> Self {
        SolveParams {
            tolerance: 1e-6,
            max_iterations: 1000,
            overrelaxation: 1.0,
            shots_per_step: None,
            memory_limit_bytes: DEFAULT_DIRECT_MEMORY_LIMIT,
            direct_max_elements: DEFAULT_DIRECT_MAX_ELEMENTS,
        }
    }
}

impl SolveParams {
    /// Checks the ranges given in the field docs.
    pub fn validate(&self) -> Result<()> {
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(Error::InvalidArgument(format!(
                "tolerance {} must be finite and >= 0",
                self.tolerance
            )));
        }
        if self.max_iterations == 0 {
            return Err(Error::InvalidArgument(
                "max_iterations must be at least 1".into(),
            ));
        }
        if !(self.overrelaxation > 0.0 && self.overrelaxation < 2.0) {
            return Err(Error::InvalidArgument(format!(
                "overrelaxation {} must be in (0, 2); 1 is off",
                self.overrelaxation
            )));
        }
        if self.shots_per_step == Some(0) {
            return Err(Error::InvalidArgument(
                "shots_per_step must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// The radiosity system of one mesh: per-element area, reflectance and emitted radiosity.
#[derive(Clone, Copy, Debug)]
pub struct System<'a> {
    /// Element areas `A_i`.
    pub area: &'a [f64],
    /// Diffuse reflectance `rho_i`, each channel in `[0, 1)`.
    pub rho: &'a [DVec3],
    /// Emitted radiosity `e_i = pi L_e` (what `Mesh::emission` gives).
    pub emission: &'a [DVec3],
}

impl<'a> System<'a> {
    /// A system from its three arrays (checked by the solvers, or by [`System::validate`]).
    pub fn new(area: &'a [f64], rho: &'a [DVec3], emission: &'a [DVec3]) -> Self {
        System {
            area,
            rho,
            emission,
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.area.len()
    }

    /// Whether there are no elements.
    pub fn is_empty(&self) -> bool {
        self.area.is_empty()
    }

    /// Checks lengths against `n` and the value ranges (see the module docs).
    pub fn validate(&self, n: usize) -> Result<()> {
        for (what, len) in [
            ("area", self.area.len()),
            ("rho", self.rho.len()),
            ("emission", self.emission.len()),
        ] {
            if len != n {
                return Err(Error::InvalidArgument(format!(
                    "{what} has {len} entries but the transport has {n} elements"
                )));
            }
        }
        if let Some(i) = self.area.iter().position(|a| !(a.is_finite() && *a > 0.0)) {
            return Err(Error::InvalidArgument(format!(
                "area of element {i} is {}, must be finite and > 0",
                self.area[i]
            )));
        }
        if let Some(i) = self
            .rho
            .iter()
            .position(|r| !(r.is_finite() && r.min_element() >= 0.0 && r.max_element() < 1.0))
        {
            return Err(Error::InvalidArgument(format!(
                "reflectance of element {i} is {}, each channel must be in [0, 1)",
                self.rho[i]
            )));
        }
        if let Some(i) = self
            .emission
            .iter()
            .position(|e| !(e.is_finite() && e.min_element() >= 0.0))
        {
            return Err(Error::InvalidArgument(format!(
                "emission of element {i} is {}, must be finite and >= 0",
                self.emission[i]
            )));
        }
        Ok(())
    }

    /// `||v||`: the power norm `sum_i A_i (|v.x| + |v.y| + |v.z|)`.
    pub fn power_norm(&self, v: &[DVec3]) -> f64 {
        power_norm(self.area, v)
    }

    /// Total emitted power per channel, `sum_i A_i e_i`.
    pub fn emitted_power(&self) -> DVec3 {
        self.area
            .iter()
            .zip(self.emission)
            .map(|(&a, &e)| a * e)
            .sum()
    }

    /// The exact relative residual `||e + rho F b - b|| / ||b||` of `b` (one `apply`).
    pub fn relative_residual(&self, transport: &dyn Transport, b: &[DVec3]) -> Result<f64> {
        self.validate(transport.len())?;
        if b.len() != transport.len() {
            return Err(Error::InvalidArgument(format!(
                "radiosity has {} entries but the transport has {} elements",
                b.len(),
                transport.len()
            )));
        }
        let mut fb = vec![DVec3::ZERO; b.len()];
        transport.apply(b, &mut fb);
        let mut num = 0.0;
        for i in 0..b.len() {
            let r = self.emission[i] + self.rho[i] * fb[i] - b[i];
            num += self.area[i] * l1(r);
        }
        Ok(ratio(num, self.power_norm(b)))
    }
}

/// `|x| + |y| + |z|`.
#[inline]
pub(crate) fn l1(v: DVec3) -> f64 {
    v.x.abs() + v.y.abs() + v.z.abs()
}

pub(crate) fn power_norm(area: &[f64], v: &[DVec3]) -> f64 {
    area.iter().zip(v).map(|(&a, &x)| a * l1(x)).sum()
}

/// `num / den`, with `0 / 0 = 0`.
pub(crate) fn ratio(num: f64, den: f64) -> f64 {
    if num == 0.0 {
        0.0
    } else {
        num / den
    }
}

/// Fails when a residual has become non-finite (the iteration diverged).
pub(crate) fn check_finite(solver: &str, residual: f64) -> Result<()> {
    if residual.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidArgument(format!(
            "{solver} diverged (residual {residual}); the form factors' row sums are probably \
             well above 1"
        )))
    }
}

/// A solver in progress: step it until [`Solver::converged`], reading the radiosity at any
/// time.
pub trait Solver {
    /// The solver's name (as [`SolverKind`] gives it).
    fn name(&self) -> &'static str;
    /// One step: a sweep, a factorisation, or a batch of shots.
    fn step(&mut self) -> Result<()>;
    /// The solver's current relative residual (its file says exactly what it measures).
    fn residual(&self) -> f64;
    /// Whether the residual is at most the tolerance (the direct solver: after its step).
    fn converged(&self) -> bool;
    /// The current radiosity estimate.
    fn radiosity(&self) -> &[DVec3];
    /// The radiosity to display a partial solution: by default [`Solver::radiosity`];
    /// Southwell adds the ambient term.
    fn display_radiosity(&self) -> Cow<'_, [DVec3]> {
        Cow::Borrowed(self.radiosity())
    }
    /// Steps taken.
    fn iterations(&self) -> usize;
}

/// A new solver of `kind` for `system` with operator `transport` (validates everything).
pub fn new_solver<'a>(
    kind: SolverKind,
    system: System<'a>,
    transport: &'a dyn Transport,
    params: &SolveParams,
) -> Result<Box<dyn Solver + 'a>> {
    Ok(match kind {
        SolverKind::Direct => Box::new(direct::Direct::new(system, transport, params)?),
        SolverKind::Jacobi => Box::new(jacobi::Jacobi::new(system, transport, params)?),
        SolverKind::GaussSeidel => {
            Box::new(gauss_seidel::GaussSeidel::new(system, transport, params)?)
        }
        SolverKind::Southwell => Box::new(southwell::Southwell::new(system, transport, params)?),
        SolverKind::McShooting | SolverKind::McGathering => {
            return Err(Error::InvalidArgument(format!(
                "{kind} samples the scene by rays and takes no form factors: run it through \
                 pipeline::solve_mesh"
            )))
        }
        SolverKind::Hierarchical => {
            return Err(Error::InvalidArgument(
                "hierarchical makes its own links over the mesh and takes no form factors: run \
                 it through pipeline::solve_mesh"
                    .into(),
            ))
        }
    })
}

/// The result of [`solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// Radiosity per element (W/m^2 per channel).
    pub b: Vec<DVec3>,
    /// Steps taken.
    pub iterations: usize,
    /// The final residual (as the solver measures it).
    pub residual: f64,
    /// The residual after each step.
    pub history: Vec<f64>,
    /// The solver's name.
    pub solver: String,
    /// Whether the tolerance was reached (false: stopped by `max_iterations`).
    pub converged: bool,
}

/// Solves `system` with `kind`, stepping until converged or `max_iterations`; one progress
/// unit per step.
pub fn solve(
    kind: SolverKind,
    system: &System,
    transport: &dyn Transport,
    params: &SolveParams,
    progress: &dyn Progress,
) -> Result<Solution> {
    let mut solver = new_solver(kind, *system, transport, params)?;
    let mut history = Vec::new();
    progress.start(&format!("solve ({kind})"), params.max_iterations as u64);
    while !solver.converged() && solver.iterations() < params.max_iterations {
        crate::progress::check(progress)?;
        solver.step()?;
        history.push(solver.residual());
        progress.inc(1);
    }
    progress.finish();
    Ok(Solution {
        b: solver.radiosity().to_vec(),
        iterations: solver.iterations(),
        residual: solver.residual(),
        history,
        solver: kind.to_string(),
        converged: solver.converged(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::FormFactorMatrix;
    use crate::progress::NoProgress;
    use crate::transport::DenseTransport;

    #[test]
    fn names_round_trip() {
        for k in SolverKind::ALL
            .into_iter()
            .chain(SolverKind::MONTE_CARLO)
            .chain([SolverKind::Hierarchical])
        {
            assert_eq!(k.to_string().parse::<SolverKind>().unwrap(), k);
        }
        assert_eq!(
            "Gauss_Seidel".parse::<SolverKind>().unwrap(),
            SolverKind::GaussSeidel
        );
        match "newton".parse::<SolverKind>() {
            Err(Error::UnknownName { kind, name, valid }) => {
                assert_eq!(kind, "solver");
                assert_eq!(name, "newton");
                assert_eq!(
                    valid,
                    "direct, jacobi, gauss-seidel, southwell, mc-shooting, mc-gathering, hierarchical"
                );
            }
            other => panic!("expected UnknownName, got {other:?}"),
        }
    }

    fn two_patch() -> (FormFactorMatrix, Vec<f64>) {
        (
            FormFactorMatrix {
                n: 2,
                data: vec![0.0, 0.5, 0.5, 0.0],
            },
            vec![1.0, 1.0],
        )
    }

    #[test]
    fn invalid_systems_are_refused_by_every_solver() {
        let (m, area) = two_patch();
        let t = DenseTransport::borrowed(&m).unwrap();
        let ok_rho = vec![DVec3::splat(0.5); 2];
        let e = vec![DVec3::ONE, DVec3::ZERO];
        let bad_rho = vec![DVec3::new(0.5, 1.0, 0.5), DVec3::splat(0.5)];
        let neg_e = vec![DVec3::new(0.0, -1.0, 0.0), DVec3::ZERO];
        let short = vec![1.0];
        let zero_area = vec![1.0, 0.0];
        let p = SolveParams::default();
        for kind in SolverKind::ALL {
            for sys in [
                System::new(&area, &bad_rho, &e),
                System::new(&area, &ok_rho, &neg_e),
                System::new(&short, &ok_rho, &e),
                System::new(&zero_area, &ok_rho, &e),
            ] {
                let r = solve(kind, &sys, &t, &p, &NoProgress);
                assert!(matches!(r, Err(Error::InvalidArgument(_))), "{kind}: {r:?}");
            }
            let sys = System::new(&area, &ok_rho, &e);
            for bad in [
                SolveParams {
                    tolerance: -1.0,
                    ..p
                },
                SolveParams {
                    max_iterations: 0,
                    ..p
                },
                SolveParams {
                    overrelaxation: 2.0,
                    ..p
                },
                SolveParams {
                    shots_per_step: Some(0),
                    ..p
                },
            ] {
                let r = solve(kind, &sys, &t, &bad, &NoProgress);
                assert!(matches!(r, Err(Error::InvalidArgument(_))), "{kind}: {r:?}");
            }
        }
    }

    /// Two facing patches, F_12 = F_21 = 1/2, rho = 1/2, e = (1, 0):
    /// b1 = 1 + b2/4, b2 = b1/4  =>  b1 = 16/15, b2 = 4/15.
    #[test]
    fn two_patches_analytic() {
        let (m, area) = two_patch();
        let t = DenseTransport::borrowed(&m).unwrap();
        let rho = vec![DVec3::splat(0.5); 2];
        let e = vec![DVec3::ONE, DVec3::ZERO];
        let sys = System::new(&area, &rho, &e);
        let p = SolveParams {
            tolerance: 1e-12,
            ..Default::default()
        };
        for kind in SolverKind::ALL {
            let s = solve(kind, &sys, &t, &p, &NoProgress).unwrap();
            assert!(s.converged, "{kind}");
            assert_eq!(s.history.len(), s.iterations);
            assert!((s.b[0] - DVec3::splat(16.0 / 15.0)).abs().max_element() < 1e-10);
            assert!((s.b[1] - DVec3::splat(4.0 / 15.0)).abs().max_element() < 1e-10);
            let r = sys.relative_residual(&t, &s.b).unwrap();
            assert!(r < 1e-10, "{kind}: exact residual {r}");
        }
    }

    /// No emission: the answer is zero, reached at once, with a zero residual.
    #[test]
    fn dark_scene_is_zero() {
        let (m, area) = two_patch();
        let t = DenseTransport::borrowed(&m).unwrap();
        let rho = vec![DVec3::splat(0.5); 2];
        let e = vec![DVec3::ZERO; 2];
        let sys = System::new(&area, &rho, &e);
        for kind in SolverKind::ALL {
            let s = solve(kind, &sys, &t, &SolveParams::default(), &NoProgress).unwrap();
            assert!(s.converged);
            assert_eq!(s.residual, 0.0);
            assert!(s.b.iter().all(|b| *b == DVec3::ZERO), "{kind}");
        }
    }

    #[test]
    fn empty_system() {
        let m = FormFactorMatrix { n: 0, data: vec![] };
        let t = DenseTransport::borrowed(&m).unwrap();
        let sys = System::new(&[], &[], &[]);
        for kind in SolverKind::ALL {
            let s = solve(kind, &sys, &t, &SolveParams::default(), &NoProgress).unwrap();
            assert!(s.b.is_empty() && s.converged, "{kind}");
        }
    }
}
