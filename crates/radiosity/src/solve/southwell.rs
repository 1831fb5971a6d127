//! Southwell iteration: progressive refinement by shooting, in the power formulation.
//!
//! Method: Cohen, Chen, Wallace & Greenberg 1988, "A progressive refinement approach to fast
//! radiosity image generation" (SIGGRAPH '88). Every element keeps its radiosity `b_i` and its
//! unshot radiosity `db_i` (both start at `e_i`). A shot picks the element `j` with the most
//! unshot power and distributes it to all others through column `j` of `F`:
//!
//! ```text
//! s = w db_j;   db_j -= s;
//! for every i:  d = rho_i f_ij s;   b_i += d;   db_i += d
//! ```
//!
//! which is the power form `A_j f_ji s rho_i / A_i` rewritten with reciprocity
//! `A_i f_ij = A_j f_ji` (the column is [`Transport::column`]; on demand it is a row and
//! reciprocity). `i = j` is included, so a non-zero `f_jj` is handled.
//!
//! Selection: the element with the largest `A_j (|db_j.x| + |db_j.y| + |db_j.z|)`, i.e. unshot
//! power **summed over the three channels** (not luminance-weighted: a blue-only source is shot
//! as early as a green one of equal power). The next choice is found during the previous shot,
//! so a shot costs one column plus `O(n)`.
//!
//! Ambient term (Cohen et al. 1988, section 5), for displaying partial solutions only:
//!
//! ```text
//! rho_avg = sum_i A_i rho_i / sum_i A_i        ambient = (sum_i A_i db_i / sum_i A_i) / (1 - rho_avg)
//! display_i = b_i + rho_i ambient                                        (per channel)
//! ```
//!
//! It assumes a closed scene of uniform-ish reflectance: in the ideal enclosure
//! `f_ij = A_j / A_total` it makes the display exact after any number of shots; in open scenes
//! it overestimates. [`Solver::display_radiosity`] returns it; [`Solver::radiosity`] never
//! includes it.
//!
//! Overrelaxation: with `w > 1` each shot sends `w` times the unshot radiosity, leaving
//! `(1 - w) db_j` (negative: later shots take it back). Off (`w = 1`) by default; a factor
//! somewhat above 1 saves shots (overshooting: Feda & Purgathofer 1992; Shao & Badler 1993).
//! Then the unshot power is no longer monotone, and iterates are no longer lower bounds.
//! Measured on the Cornell box with hemicube columns (res 128, batches of 2) to 1% unshot
//! (`cargo run --release -p radiosity --example southwell_shots -- N 0.01 W...`), shots per
//! element for w = 1 / 1.1 / 1.15 / 1.2 / 1.3 / 1.5: 2,000 elements 2.16 / 1.60 / 1.54 /
//! 1.68 / 2.21 / 3.70; 4,000 elements 2.14 / 1.58 / 1.53 / 1.68 (w = 1.15 saves 28%).
//! The CLI therefore shoots with [`DEFAULT_OVERRELAXATION`] = 1.15 unless told otherwise; the
//! library default ([`SolveParams`]) stays 1 (monotone, lower-bound iterates).
//!
//! Residual: the unshot fraction `||db|| / ||b||` (power norm, see [`super`]), i.e. unshot
//! power over the total power the solution so far carries. `db` is exactly the residual of the
//! shot radiosity `b - db` (`b = e + rho F (b - db)`), and the true residual of `b` is
//! `rho F db`, so for a reciprocal `F` with row sums `<= 1` the reported value is an upper bound
//! of the true relative residual (by the factor `rho_max`). For `w = 1` and non-negative data the
//! unshot power decreases with every shot.
//!
//! Parameters ([`SolveParams`]): `tolerance` (1e-6, on the unshot fraction), `max_iterations`
//! (1000 steps), `shots_per_step` (`n`), `overrelaxation` (1, off). A step stops early when the
//! tolerance is reached mid-batch.
//!
//! Cost: per shot one column (a strided read of a dense matrix, or one form-factor row on
//! demand) and `O(n)` (in batches: one pass over the elements per batch, which applies the
//! batch's columns, sums the powers and keeps the next batch's shooters); memory 2 vectors of `n` and one column. Progressive: a useful image after
//! a few shots, but to full convergence it needs as many column evaluations as Jacobi needs
//! row evaluations, or more.

use std::borrow::Cow;

/// Shots per batch when columns are computed on demand: the batch's columns are computed in
/// parallel, then applied in one pass. Fixed (not one per thread) so the result does not depend
/// on the thread count. Measured on the Cornell box, 10,000 elements, hemicube res 128, to 1%
/// unshot, 2 threads, quiet: batches of 2 / 4 / 8 / 16 / 32 / 64 / 128 / 256 shots took
/// 7.3-7.5 / 7.0 / 6.5-6.7 / 6.4 / 6.0 / 6.1 / 6.1 / 6.3 s (user CPU 12.3 s at 2, 11.7 s at 32:
/// the shot count barely moves, the two threads wait less for each other); object means differ
/// from batches of 2 by at most 0.06% at 32 and 0.25% at 64 (the tolerance is 1% unshot).
pub const ON_DEMAND_BATCH: usize = 32;

/// Overrelaxation the CLI uses for Southwell unless `--overrelaxation` says otherwise: the
/// factor that saved the most shots on the Cornell box (module header).
pub const DEFAULT_OVERRELAXATION: f64 = 1.15;

use glam::DVec3;

use super::{check_finite, l1, ratio, SolveParams, Solver, System};
use crate::error::Result;
use crate::transport::Transport;

/// Southwell (progressive refinement) solver state.
pub struct Southwell<'a> {
    system: System<'a>,
    transport: &'a dyn Transport,
    tolerance: f64,
    w: f64,
    shots_per_step: usize,
    b: Vec<DVec3>,
    unshot: Vec<DVec3>,
    column: Vec<f32>,
    /// Column buffers of a batch, reused.
    columns: Vec<Vec<f32>>,
    /// The elements with the most unshot power, most first, as the last batch left them
    /// (empty: unknown).
    top: Vec<(f64, usize)>,
    total_area: f64,
    rho_avg: DVec3,
    /// Element to shoot next.
    next: usize,
    unshot_power: f64,
    power: f64,
    shots: usize,
    iterations: usize,
}

impl<'a> Southwell<'a> {
    /// Validates the input; `b = db = e`.
    pub fn new(
        system: System<'a>,
        transport: &'a dyn Transport,
        params: &SolveParams,
    ) -> Result<Self> {
        params.validate()?;
        let n = transport.len();
        system.validate(n)?;
        let total_area: f64 = system.area.iter().sum();
        let rho_avg = if n == 0 {
            DVec3::ZERO
        } else {
            system
                .area
                .iter()
                .zip(system.rho)
                .map(|(&a, &r)| a * r)
                .sum::<DVec3>()
                / total_area
        };
        let mut me = Southwell {
            system,
            transport,
            tolerance: params.tolerance,
            w: params.overrelaxation,
            shots_per_step: params.shots_per_step.unwrap_or(n).max(1),
            b: system.emission.to_vec(),
            unshot: system.emission.to_vec(),
            column: vec![0.0; n],
            columns: Vec::new(),
            top: Vec::new(),
            total_area,
            rho_avg,
            next: 0,
            unshot_power: 0.0,
            power: 0.0,
            shots: 0,
            iterations: 0,
        };
        let mut best = -1.0;
        for i in 0..n {
            let p = system.area[i] * l1(me.unshot[i]);
            me.unshot_power += p;
            if p > best {
                best = p;
                me.next = i;
            }
        }
        me.power = me.unshot_power;
        Ok(me)
    }

    /// `k` shots at once: the `k` elements with the most unshot power shoot the unshot
    /// radiosity they hold now; their columns are computed in parallel (what makes shooting
    /// with on-demand hemicubes use every core), then applied together in one pass over the
    /// elements (in parallel chunks), which also sums the powers and picks the next batch. Energy they receive
    /// from each other in the batch stays unshot for later. `k = 1` is [`Self::shoot`].
    pub fn shoot_batch(&mut self, k: usize) -> Result<()> {
        use rayon::prelude::*;
        let n = self.b.len();
        if n == 0 {
            return Ok(());
        }
        if k <= 1 {
            return self.shoot();
        }
        let sys = self.system;
        if self.top.len() < k {
            // Not known from the last batch (first batch, or a larger one): one pass.
            let mut top = Vec::with_capacity(k);
            for i in 0..n {
                push_top(&mut top, k, sys.area[i] * l1(self.unshot[i]), i);
            }
            self.top = top;
        }
        let shooters: Vec<usize> = self.top[..k.min(self.top.len())]
            .iter()
            .filter(|(p, _)| *p > 0.0)
            .map(|(_, i)| *i)
            .collect();
        let k = shooters.len();
        if k == 0 {
            return Ok(());
        }
        if self.columns.len() < k {
            self.columns.resize_with(k, || vec![0.0f32; n]);
        }
        let transport = self.transport;
        self.columns[..k]
            .par_iter_mut()
            .zip(&shooters)
            .for_each(|(c, &j)| transport.column(j, c));
        let shot: Vec<DVec3> = shooters.iter().map(|&j| self.w * self.unshot[j]).collect();
        for (&j, s) in shooters.iter().zip(&shot) {
            self.unshot[j] -= *s;
        }
        let columns = &self.columns[..k];
        let keep = self.top.len().max(k);
        // The pass runs in fixed chunks on the pool (the same sums for any thread count);
        // the chunks' sums and top lists are merged in order.
        let parts: Vec<ChunkSums> = self
            .b
            .par_chunks_mut(APPLY_CHUNK)
            .zip(self.unshot.par_chunks_mut(APPLY_CHUNK))
            .enumerate()
            .map(|(ci, (bc, uc))| {
                let start = ci * APPLY_CHUNK;
                let mut top = Vec::with_capacity(keep);
                let (mut unshot_power, mut power) = (0.0, 0.0);
                for (o, (b, u)) in bc.iter_mut().zip(uc.iter_mut()).enumerate() {
                    let i = start + o;
                    let mut got = DVec3::ZERO;
                    for (c, s) in columns.iter().zip(&shot) {
                        got += c[i] as f64 * *s;
                    }
                    let d = sys.rho[i] * got;
                    *b += d;
                    *u += d;
                    let p = sys.area[i] * l1(*u);
                    unshot_power += p;
                    power += sys.area[i] * l1(*b);
                    push_top(&mut top, keep, p, i);
                }
                (unshot_power, power, top)
            })
            .collect();
        let mut top = std::mem::take(&mut self.top);
        top.clear();
        let (mut unshot_power, mut power) = (0.0, 0.0);
        for (u, p, t) in parts {
            unshot_power += u;
            power += p;
            for (q, i) in t {
                push_top(&mut top, keep, q, i);
            }
        }
        self.next = top[0].1;
        self.top = top;
        self.unshot_power = unshot_power;
        self.power = power;
        self.shots += k;
        check_finite("southwell", self.residual())
    }

    /// One shot from the element with the most unshot power.
    pub fn shoot(&mut self) -> Result<()> {
        let n = self.b.len();
        if n == 0 {
            return Ok(());
        }
        let j = self.next;
        self.top.clear();
        self.transport.column(j, &mut self.column);
        let s = self.w * self.unshot[j];
        self.unshot[j] -= s;
        let sys = &self.system;
        let (mut unshot_power, mut power, mut best, mut next) = (0.0, 0.0, -1.0, 0);
        for i in 0..n {
            let d = sys.rho[i] * (self.column[i] as f64 * s);
            self.b[i] += d;
            self.unshot[i] += d;
            let p = sys.area[i] * l1(self.unshot[i]);
            unshot_power += p;
            power += sys.area[i] * l1(self.b[i]);
            if p > best {
                best = p;
                next = i;
            }
        }
        self.unshot_power = unshot_power;
        self.power = power;
        self.next = next;
        self.shots += 1;
        check_finite("southwell", self.residual())
    }

    /// Total unshot power `sum_i A_i (|db_i.x| + |db_i.y| + |db_i.z|)`.
    pub fn unshot_power(&self) -> f64 {
        self.unshot_power
    }

    /// The unshot radiosity `db`.
    pub fn unshot(&self) -> &[DVec3] {
        &self.unshot
    }

    /// Shots taken.
    pub fn shots(&self) -> usize {
        self.shots
    }

    /// The ambient radiosity of Cohen et al. 1988 (per channel).
    pub fn ambient(&self) -> DVec3 {
        if self.b.is_empty() {
            return DVec3::ZERO;
        }
        let unshot: DVec3 = self
            .system
            .area
            .iter()
            .zip(&self.unshot)
            .map(|(&a, &u)| a * u)
            .sum();
        unshot / self.total_area / (DVec3::ONE - self.rho_avg)
    }
}

/// Elements per task of the batch pass (fixed, so that the sums do not depend on the pool).
const APPLY_CHUNK: usize = 4096;

/// One chunk of the batch pass: unshot power, power, and its top list.
type ChunkSums = (f64, f64, Vec<(f64, usize)>);

/// Keeps `top` the (at most) `k` largest `(p, i)` seen, largest first; ties keep the earlier.
#[inline]
fn push_top(top: &mut Vec<(f64, usize)>, k: usize, p: f64, i: usize) {
    if top.len() == k {
        if p <= top[k - 1].0 {
            return;
        }
        top.pop();
    }
    let at = top.iter().position(|(q, _)| p > *q).unwrap_or(top.len());
    top.insert(at, (p, i));
}

impl Solver for Southwell<'_> {
    fn name(&self) -> &'static str {
        "southwell"
    }

    fn step(&mut self) -> Result<()> {
        // Shots in batches of `ON_DEMAND_BATCH` when the columns are computed on demand (a
        // hemicube each): the batch's columns come in parallel. A stored matrix gives columns
        // cheaply, so it keeps strict one-at-a-time Southwell order.
        let batch = if self.transport.dense().is_some() {
            1
        } else {
            ON_DEMAND_BATCH
        };
        let start = self.shots;
        while self.shots - start < self.shots_per_step {
            if self.converged() {
                break;
            }
            let k = batch.min(self.shots_per_step - (self.shots - start));
            self.shoot_batch(k)?;
        }
        self.iterations += 1;
        Ok(())
    }

    fn residual(&self) -> f64 {
        ratio(self.unshot_power, self.power)
    }

    fn converged(&self) -> bool {
        self.residual() <= self.tolerance
    }

    fn radiosity(&self) -> &[DVec3] {
        &self.b
    }

    fn display_radiosity(&self) -> Cow<'_, [DVec3]> {
        let ambient = self.ambient();
        Cow::Owned(
            self.b
                .iter()
                .zip(self.system.rho)
                .map(|(&b, &r)| b + r * ambient)
                .collect(),
        )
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

    /// In the ideal enclosure with uniform rho and e, the ambient term makes the displayed
    /// radiosity exact, e / (1 - rho), after every shot, while the radiosity itself is still
    /// far below it.
    #[test]
    fn ambient_term_is_exact_in_the_ideal_enclosure() {
        let method = Enclosure::new(vec![1.0, 2.0, 0.5, 3.0, 1.5]).unwrap();
        let t = OnDemand::new(&method);
        let rho = vec![DVec3::new(0.5, 0.7, 0.9); 5];
        let e = vec![DVec3::new(1.0, 2.0, 3.0); 5];
        let exact = e[0] / (DVec3::ONE - rho[0]);
        let sys = System::new(method.areas(), &rho, &e);
        let mut s = Southwell::new(sys, &t, &SolveParams::default()).unwrap();
        for _ in 0..7 {
            for d in s.display_radiosity().iter() {
                assert!((*d - exact).abs().max_element() < 1e-5 * exact.max_element());
            }
            assert!(s.radiosity()[0].z < 0.9 * exact.z);
            s.shoot().unwrap();
        }
    }

    /// The reported unshot fraction bounds the exact residual of b from above, and by rho_max
    /// at most.
    #[test]
    fn unshot_fraction_bounds_the_exact_residual() {
        let method = RandomReciprocal::open(60, 9, 0.5);
        let m = method.matrix(u128::MAX, &NoProgress).unwrap();
        let t = DenseTransport::new(m).unwrap();
        let rho = vec![DVec3::new(0.9, 0.6, 0.3); 60];
        let e: Vec<DVec3> = (0..60)
            .map(|i| {
                if i < 3 {
                    DVec3::splat(10.0)
                } else {
                    DVec3::ZERO
                }
            })
            .collect();
        let sys = System::new(method.areas(), &rho, &e);
        let p = SolveParams {
            shots_per_step: Some(25),
            ..Default::default()
        };
        let mut s = Southwell::new(sys, &t, &p).unwrap();
        for _ in 0..6 {
            s.step().unwrap();
            let exact = sys.relative_residual(&t, s.radiosity()).unwrap();
            assert!(
                exact <= 0.9 * s.residual() * (1.0 + 1e-6),
                "{exact} > {}",
                s.residual()
            );
            assert!(exact > 0.0);
        }
        assert_eq!(s.shots(), 150);
        assert_eq!(s.iterations(), 6);
    }

    /// The element shot is always the one with the most unshot power.
    #[test]
    fn batched_shooting_converges_to_the_same_answer() {
        use crate::transport::synthetic::RandomReciprocal;
        use crate::transport::OnDemand;
        let method = RandomReciprocal::open(40, 9, 0.6);
        let transport = OnDemand::new(&method);
        let area = method.areas().to_vec();
        let rho = vec![DVec3::new(0.5, 0.7, 0.3); 40];
        let e: Vec<DVec3> = (0..40).map(|i| DVec3::splat((i % 3) as f64)).collect();
        let system = System::new(&area, &rho, &e);
        let params = SolveParams {
            tolerance: 1e-10,
            max_iterations: 10_000,
            ..SolveParams::default()
        };
        let mut one = Southwell::new(system, &transport, &params).unwrap();
        let mut many = Southwell::new(system, &transport, &params).unwrap();
        while !one.converged() {
            one.shoot().unwrap();
        }
        let before = many.unshot_power();
        many.shoot_batch(4).unwrap();
        assert_eq!(many.shots(), 4);
        assert!(many.unshot_power() < before);
        while !many.converged() {
            many.shoot_batch(4).unwrap();
        }
        for (a, b) in one.radiosity().iter().zip(many.radiosity()) {
            assert!((*a - *b).abs().max_element() < 1e-8 * (1.0 + a.abs().max_element()));
        }
    }

    #[test]
    fn shoots_the_brightest_first() {
        let method = Enclosure::new(vec![1.0, 1.0, 4.0]).unwrap();
        let t = OnDemand::new(&method);
        let rho = vec![DVec3::splat(0.5); 3];
        // Element 2 has less radiosity but more power (summed over channels): 4 * 0.75 > 2.5.
        let e = vec![DVec3::ZERO, DVec3::new(0.0, 0.0, 2.5), DVec3::splat(0.25)];
        let sys = System::new(method.areas(), &rho, &e);
        let mut s = Southwell::new(sys, &t, &SolveParams::default()).unwrap();
        s.shoot().unwrap();
        // After shooting element 2 its unshot radiosity is only what it received back.
        let back = 0.5 * (4.0 / 6.0) * 0.25;
        assert!((s.unshot()[2] - DVec3::splat(back)).abs().max_element() < 1e-7);
        assert!((s.unshot()[1].z - (2.5 + 0.5 * (4.0 / 6.0) * 0.25)).abs() < 1e-7);
    }
}
