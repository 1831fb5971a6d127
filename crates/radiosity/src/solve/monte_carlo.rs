//! What the two Monte Carlo solvers share: their parameters, the ray budget, and how
//! independent batches are combined into one answer with an error estimate.
//!
//! # Batches
//!
//! A Monte Carlo solver ([`super::mc_shooting`], [`super::mc_gathering`]) runs *batches*: each is
//! a complete, independent, unbiased estimate `x_b` of the solution from its own random points
//! (its key is a hash of the seed and the batch number), costing about `w_b` rays, planned before it runs
//! (the rays it ends up casting follow its own outcome; weighting by them would bias the mean).
//! The answer is the
//! ray-weighted mean `m_i = sum_b w_b x_ib / sum_b w_b`, so the error keeps falling as
//! `1 / sqrt(rays)` however many batches are run. (Bekaert 1999 combines the *iterations* of one
//! run by ray count; independent batches cost the same rays for the same variance and, being
//! independent, give an honest error estimate and results identical for any thread count.)
//!
//! # Error estimate
//!
//! The error measure is the **relative RMS error** of the element radiosities, the image
//! metric `sqrt(mean((a - b)^2)) / mean(b)` with elements (weighted by area) for pixels:
//!
//! ```text
//! err(b, b*) = sqrt( sum_i A_i |b_i - b*_i|^2 / (3 sum_i A_i) )  /  ( sum_i A_i |b*_i|_1 / (3 sum_i A_i) )
//! ```
//!
//! (`|.|^2` and `|.|_1` over the three channels), over the elements that do not emit: an
//! emitter's radiosity is mostly its exact emission, and a bright lamp would otherwise shrink
//! the relative error of everything else.
//!
//! Each batch's `x_ib` has variance `s_i^2 / w_b`; `s_i^2` is estimated from the spread of the
//! batches, `sum_b w_b |x_ib - m_i|^2 / (B - 1)`, so the expected squared error of the mean is
//! `M = sum_i A_i s_i^2 / sum_b w_b` (over `3 sum_i A_i`, relative to the mean squared). Both the
//! true squared error and this estimate fluctuate, by a relative `sqrt(2 / n_eff)` and
//! `sqrt(2 / ((B - 1) n_eff))` (`n_eff = (sum_i v_i)^2 / sum_i v_i^2` with `v_i` the terms of
//! `M`: the number of elements that carry the error). Noise is correlated between elements
//! (neighbours see the same lamp samples, everything gathers the same noisy light), so `n_eff`
//! is also measured between batches: the squared differences of consecutive batches,
//! `d_b = |x_b - x_(b-1)|^2 w_b w_(b-1) / (w_b + w_(b-1))`, have `n_eff = 2 mean(d)^2 / var(d)`
//! for Gaussian noise; the smaller of the two is used. The reported value is the
//! normal-approximation 90% upper bound `sqrt(M (1 + 1.28 sqrt(2 / n_eff + 2 / ((B - 1)
//! n_eff))))` (relative), times [`CALIBRATION`]. It measures noise only: discretisation error (constant elements) and
//! the bias of the exposure correction are not in it. At least two batches are needed; before
//! that the estimate is infinite.
//!
//! # Budget
//!
//! `--rays N` fixes the total (split over [`MonteCarloParams::batches`] batches). Otherwise
//! `tolerance` is the error wanted: the first batch is sized from the mesh (a guess: an element's
//! relative error is about `1 / sqrt(its rays)`, so `n / tolerance^2` rays in all, over the
//! planned batches), and batches run until the estimate is at most the tolerance, each new one
//! sized from the estimate so far (`rays_needed = rays_so_far (err / tolerance)^2`), never
//! fewer than `min_batches`.

use glam::DVec3;

use super::{Solver, System};
use crate::error::{Error, Result};
use crate::sampling::Sampler;

/// Safety factor on the error bound, measured: without it the bound is close to the mean RMS
/// error and covers it in only 55-70% of seeds on the Cornell box at 600 elements (test
/// `estimate_covers_the_error_in_most_seeds`: 20 seeds against a 16x run); noise the batch
/// spread does not see (measured: about 10% of the squared error) is not yet explained.
pub const CALIBRATION: f64 = 1.1;

/// Parameters of the Monte Carlo solvers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MonteCarloParams {
    /// Relative RMS error wanted (see the module docs). Default 0.02.
    pub tolerance: f64,
    /// A fixed total of rays instead of a tolerance. Default `None`.
    pub rays: Option<u64>,
    /// Batches of a fixed-ray run, and the number the first batch is sized for. Default 8.
    pub batches: usize,
    /// Fewest batches before stopping on the tolerance (at least 2). Default 4.
    pub min_batches: usize,
    /// Most batches. Default 1000.
    pub max_batches: usize,
    /// Points: Owen-scrambled Sobol (default) or independent random.
    pub sampler: Sampler,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for MonteCarloParams {
    fn default() -> Self {
        MonteCarloParams {
            tolerance: 0.02,
            rays: None,
            batches: 8,
            min_batches: 4,
            max_batches: 1000,
            sampler: Sampler::Sobol,
            seed: 0,
        }
    }
}

impl MonteCarloParams {
    /// Checks the ranges given in the field docs.
    pub fn validate(&self) -> Result<()> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::InvalidArgument(format!(
                "Monte Carlo tolerance {} must be a relative error > 0",
                self.tolerance
            )));
        }
        if self.rays == Some(0) {
            return Err(Error::InvalidArgument("--rays must be at least 1".into()));
        }
        if self.batches < 2 || self.min_batches < 2 {
            return Err(Error::InvalidArgument(
                "Monte Carlo solvers need at least 2 batches for an error estimate".into(),
            ));
        }
        if self.max_batches < self.min_batches {
            return Err(Error::InvalidArgument(format!(
                "max_batches {} is below min_batches {}",
                self.max_batches, self.min_batches
            )));
        }
        Ok(())
    }
}

/// Plans batch sizes (see "Budget" in the module docs).
#[derive(Clone, Copy, Debug)]
pub struct Budget {
    params: MonteCarloParams,
    first: u64,
}

impl Budget {
    /// The plan for `n` elements; `rays_per_element_guess` says how many rays an element needs
    /// for a relative error of 1 (the solver's guess of its own constant).
    pub fn new(params: MonteCarloParams, n: usize, rays_per_element_guess: f64) -> Budget {
        let first = match params.rays {
            Some(r) => r.div_ceil(params.batches as u64),
            None => {
                let total =
                    n as f64 * rays_per_element_guess / (params.tolerance * params.tolerance);
                (total / params.batches as f64).ceil().max(1.0) as u64
            }
        };
        Budget {
            params,
            first: first.max(1),
        }
    }

    /// Rays for the next batch, or `None` when done. `done` batches cost `rays` so far and
    /// give the estimate `error`.
    pub fn next(&self, done: usize, rays: u64, error: f64) -> Option<u64> {
        let p = &self.params;
        if let Some(total) = p.rays {
            return (done < p.batches && rays < total)
                .then(|| self.first.min(total - rays.min(total)).max(1));
        }
        if done >= p.max_batches {
            return None;
        }
        if done < 2 {
            return Some(self.first);
        }
        if error <= p.tolerance && done >= p.min_batches {
            return None;
        }
        if done < p.min_batches && error <= p.tolerance {
            return Some(self.first);
        }
        // Rays still needed, spread over (at least) two more batches; the estimate from a few
        // batches is rough, so a batch grows at most 4x the rays so far.
        let need = rays as f64 * ((error / p.tolerance).powi(2) - 1.0);
        let size = (need / 2.0).clamp(self.first as f64 / 2.0, 4.0 * rays as f64);
        Some(size.ceil() as u64)
    }

    /// The first batch's rays.
    pub fn first(&self) -> u64 {
        self.first
    }
}

/// The ray-weighted mean of batch estimates and its error (module docs).
#[derive(Clone, Debug)]
pub struct BatchMean {
    area: Vec<f64>,
    weight: f64,
    sum: Vec<DVec3>,
    sum_sq: Vec<f64>,
    sum_extra: Vec<DVec3>,
    batches: usize,
    /// The last batch and its weight.
    prev: Option<(Vec<DVec3>, f64)>,
    /// Weighted squared differences of consecutive batches.
    diffs: Vec<f64>,
}

impl BatchMean {
    /// Empty, for elements of the given areas (the weights of the error measure: 0 leaves an
    /// element out of it).
    pub fn new(area: &[f64]) -> BatchMean {
        let n = area.len();
        BatchMean {
            area: area.to_vec(),
            weight: 0.0,
            sum: vec![DVec3::ZERO; n],
            sum_sq: vec![0.0; n],
            sum_extra: vec![DVec3::ZERO; n],
            batches: 0,
            prev: None,
            diffs: Vec::new(),
        }
    }

    /// Adds batch estimate `x` of weight `w` (its rays), with `extra` (a second per-element
    /// quantity averaged the same way, e.g. indirect irradiance; no error kept for it).
    pub fn add(&mut self, x: &[DVec3], extra: &[DVec3], w: f64) {
        self.weight += w;
        for i in 0..x.len() {
            self.sum[i] += w * x[i];
            self.sum_sq[i] += w * x[i].length_squared();
            self.sum_extra[i] += w * extra[i];
        }
        self.batches += 1;
        if let Some((p, wp)) = &self.prev {
            let d: f64 = (0..x.len())
                .map(|i| self.area[i] * (x[i] - p[i]).length_squared())
                .sum();
            self.diffs.push(d * w * wp / (w + wp));
        }
        self.prev = Some((x.to_vec(), w));
    }

    /// Batches added.
    pub fn batches(&self) -> usize {
        self.batches
    }

    /// The mean.
    pub fn mean(&self) -> Vec<DVec3> {
        let w = self.weight;
        if w <= 0.0 {
            return vec![DVec3::ZERO; self.sum.len()];
        }
        self.sum.iter().map(|s| *s / w).collect()
    }

    /// The mean of the extra quantity.
    pub fn extra(&self) -> Vec<DVec3> {
        let w = self.weight;
        if w <= 0.0 {
            return vec![DVec3::ZERO; self.sum.len()];
        }
        self.sum_extra.iter().map(|s| *s / w).collect()
    }

    /// The 90% upper bound of the relative RMS error of the mean (infinite below 2 batches;
    /// 0 when every batch agreed exactly).
    pub fn relative_error(&self) -> f64 {
        if self.batches < 2 || self.weight <= 0.0 {
            return f64::INFINITY;
        }
        let w = self.weight;
        let (mut var, mut var_sq, mut area, mut mean) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..self.sum.len() {
            let a = self.area[i];
            if a == 0.0 {
                continue;
            }
            let m = self.sum[i] / w;
            let spread = (self.sum_sq[i] - w * m.length_squared()).max(0.0);
            // A_i s_i^2 / sum w, with s_i^2 = spread / (B - 1).
            let v = a * spread / (self.batches as f64 - 1.0) / w;
            var += v;
            var_sq += v * v;
            area += a;
            mean += a * (m.x.abs() + m.y.abs() + m.z.abs());
        }
        if var == 0.0 {
            return 0.0;
        }
        if mean == 0.0 {
            return f64::INFINITY;
        }
        let mut n_eff = var * var / var_sq;
        if self.diffs.len() >= 2 {
            let k = self.diffs.len() as f64;
            let mean_d = self.diffs.iter().sum::<f64>() / k;
            let var_d = self.diffs.iter().map(|d| (d - mean_d).powi(2)).sum::<f64>() / (k - 1.0);
            if var_d > 0.0 {
                n_eff = n_eff.min(2.0 * mean_d * mean_d / var_d).max(1.0);
            }
        }
        let rel = 2.0 / n_eff + 2.0 / ((self.batches as f64 - 1.0) * n_eff);
        let rms = CALIBRATION * (var * (1.0 + 1.28 * rel.sqrt()) / (3.0 * area)).sqrt();
        rms / (mean / (3.0 * area))
    }
}

/// One kind of batch: a complete independent estimate of the solution.
pub trait Estimator {
    /// The solver's name.
    fn name(&self) -> &'static str;
    /// Rays an element needs for a relative error of 1 (the budget's first guess).
    fn rays_per_element_guess(&self) -> f64;
    /// Batch number `index` of about `target` rays: per element the radiosity and the indirect
    /// irradiance, and the rays it cast.
    fn batch(&mut self, index: usize, target: u64) -> (Vec<DVec3>, Vec<DVec3>, u64);
}

/// A Monte Carlo solver: batches of an [`Estimator`], one per [`Solver::step`], until the
/// budget says stop.
pub struct McSolver<'a, E> {
    estimator: E,
    system: System<'a>,
    params: MonteCarloParams,
    budget: Budget,
    acc: BatchMean,
    b: Vec<DVec3>,
    error: f64,
    rays_used: u64,
    done: bool,
}

impl<'a, E: Estimator> McSolver<'a, E> {
    /// Runs `estimator` for `system` (validated against `n` elements); `dark` when nothing
    /// emits (the answer is `e` at once, with no error).
    pub fn new(
        estimator: E,
        system: System<'a>,
        n: usize,
        params: &MonteCarloParams,
    ) -> Result<Self> {
        system.validate(n)?;
        params.validate()?;
        let dark = system.emitted_power().max_element() <= 0.0;
        let guess = estimator.rays_per_element_guess();
        Ok(McSolver {
            estimator,
            system,
            params: *params,
            budget: Budget::new(*params, n, guess),
            acc: BatchMean::new(&error_weights(system.area, system.emission)),
            b: system.emission.to_vec(),
            error: if dark { 0.0 } else { f64::INFINITY },
            rays_used: 0,
            done: dark || n == 0,
        })
    }

    /// Rays cast so far.
    pub fn rays(&self) -> u64 {
        self.rays_used
    }

    /// The estimated relative RMS error (90% bound, module docs).
    pub fn estimated_error(&self) -> f64 {
        self.error
    }

    /// Per element, the mean indirect irradiance (all but the light straight from emitters).
    pub fn indirect_irradiance(&self) -> Vec<DVec3> {
        if self.acc.batches() == 0 {
            return vec![DVec3::ZERO; self.system.len()];
        }
        self.acc.extra()
    }

    /// Whether the budget is spent (the error reached, the fixed rays cast, or the most
    /// batches run).
    pub fn finished(&self) -> bool {
        self.done
    }
}

impl<E: Estimator> Solver for McSolver<'_, E> {
    fn name(&self) -> &'static str {
        self.estimator.name()
    }

    fn step(&mut self) -> Result<()> {
        if self.done {
            return Ok(());
        }
        let next = self
            .budget
            .next(self.acc.batches(), self.rays_used, self.error);
        let Some(target) = next else {
            self.done = true;
            return Ok(());
        };
        let (b, extra, cast) = self.estimator.batch(self.acc.batches(), target);
        if b.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "{} produced a non-finite radiosity",
                self.estimator.name()
            )));
        }
        // Weights are the rays *planned*: the rays a batch ends up casting follow its own
        // outcome (more power found, more rays shot), and weighting by them would bias the mean.
        self.acc.add(&b, &extra, target as f64);
        self.rays_used += cast;
        self.b = self.acc.mean();
        self.error = self.acc.relative_error();
        let more = self
            .budget
            .next(self.acc.batches(), self.rays_used, self.error);
        self.done = more.is_none();
        Ok(())
    }

    /// The estimated relative RMS error.
    fn residual(&self) -> f64 {
        self.error
    }

    /// The error is at most the tolerance (a fixed-ray run: all its rays are cast).
    fn converged(&self) -> bool {
        match self.params.rays {
            Some(_) => self.done,
            None => self.error <= self.params.tolerance,
        }
    }

    fn radiosity(&self) -> &[DVec3] {
        &self.b
    }

    fn iterations(&self) -> usize {
        self.acc.batches()
    }
}

/// The relative RMS error of `b` against `reference` (module docs), over the elements whose
/// `weight` (area, or 0 to leave an element out) is not 0.
pub fn relative_rms_error(weight: &[f64], b: &[DVec3], reference: &[DVec3]) -> f64 {
    let (mut num, mut area, mut mean) = (0.0, 0.0, 0.0);
    for i in 0..weight.len() {
        let a = weight[i];
        num += a * (b[i] - reference[i]).length_squared();
        area += a;
        let r = reference[i];
        mean += a * (r.x.abs() + r.y.abs() + r.z.abs());
    }
    if num == 0.0 {
        0.0
    } else {
        (num / (3.0 * area)).sqrt() / (mean / (3.0 * area))
    }
}

/// The weights of the error measure: element areas, 0 for emitters (all areas when every
/// element emits, as in a furnace).
pub fn error_weights(area: &[f64], emission: &[DVec3]) -> Vec<f64> {
    let w: Vec<f64> = area
        .iter()
        .zip(emission)
        .map(|(&a, e)| if e.max_element() > 0.0 { 0.0 } else { a })
        .collect();
    if w.iter().all(|&x| x == 0.0) {
        area.to_vec()
    } else {
        w
    }
}

/// The scalar measure of a colour power that ray counts follow: the mean of the channels.
#[inline]
pub(crate) fn scalar(v: DVec3) -> f64 {
    (v.x + v.y + v.z) / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::Rng;

    /// Batches of known variance: the estimate tracks the true error of the mean, and the
    /// 90% bound covers it in most trials.
    #[test]
    fn error_estimate_tracks_and_covers_the_true_error() {
        let n = 500;
        let area: Vec<f64> = (0..n).map(|i| 1.0 + (i % 7) as f64).collect();
        let truth: Vec<DVec3> = (0..n).map(|i| DVec3::splat(1.0 + (i % 3) as f64)).collect();
        let mut covered = 0;
        let trials = 100;
        let mut ratio_sum = 0.0;
        for t in 0..trials {
            let mut acc = BatchMean::new(&area);
            let mut rng = Rng::new(t);
            for b in 0..6 {
                let w = 100.0 * (1 + b % 2) as f64;
                let x: Vec<DVec3> = truth
                    .iter()
                    .map(|v| {
                        // Uniform noise of sd 0.3 / sqrt(w / 100) per channel.
                        let s = 0.3 * (12.0f64).sqrt() / (w / 100.0).sqrt();
                        *v + DVec3::new(
                            s * (rng.next_f64() - 0.5),
                            s * (rng.next_f64() - 0.5),
                            s * (rng.next_f64() - 0.5),
                        )
                    })
                    .collect();
                acc.add(&x, &x, w);
            }
            let est = acc.relative_error();
            let actual = relative_rms_error(&area, &acc.mean(), &truth);
            ratio_sum += est / actual;
            if actual <= est {
                covered += 1;
            }
        }
        assert!(covered >= 90, "covered {covered} of {trials}");
        let ratio = ratio_sum / trials as f64;
        assert!((1.0..1.3).contains(&ratio), "estimate / true = {ratio}");
    }

    #[test]
    fn budget_fixed_rays_and_tolerance() {
        let p = MonteCarloParams {
            rays: Some(1000),
            ..Default::default()
        };
        let b = Budget::new(p, 10, 1.0);
        assert_eq!(b.next(0, 0, f64::INFINITY), Some(125));
        assert_eq!(b.next(7, 875, 0.1), Some(125));
        assert_eq!(b.next(8, 1000, 0.1), None);
        let p = MonteCarloParams::default();
        let b = Budget::new(p, 100, 1.0);
        // 100 / 0.02^2 = 250,000 rays over 8 batches.
        assert_eq!(b.first(), 31_250);
        assert_eq!(b.next(1, 31_250, f64::INFINITY), Some(31_250));
        assert_eq!(b.next(4, 125_000, 0.01), None);
        // Twice the error wanted: 3x the rays so far still needed, over two batches.
        assert_eq!(b.next(4, 125_000, 0.04), Some(187_500));
        // Far off: at most 4x the rays so far in one batch.
        assert_eq!(b.next(4, 125_000, 0.4), Some(500_000));
        assert!(MonteCarloParams {
            min_batches: 1,
            ..p
        }
        .validate()
        .is_err());
    }
}
