//! Monte Carlo shooting: stochastic relaxation radiosity in the power formulation (Neumann,
//! Feda, Kopp & Purgathofer 1995, "A new stochastic radiosity method for highly complex
//! scenes"; Bekaert 1999, ch. 5 "incremental stochastic Jacobi"; Dutre, Bekaert & Bala,
//! *Advanced Global Illumination*, ch. 6). No form factor is ever computed or stored.
//!
//! One batch (an independent unbiased estimate, combined with the others by
//! [`super::monte_carlo::BatchMean`]):
//!
//! 1. Unshot power `dP_j = a_j E_j` (exposed area times emitted radiosity).
//! 2. Every element gets rays in proportion to its unshot power: with a power quantum `q`,
//!    `dP_j / q` rays in expectation, rounded by systematic sampling (one uniform offset for all
//!    elements, so the total is exact to one ray and the rounding is unbiased). Each ray carries
//!    `dP_j` divided by that expectation, an equal share `q` in the scalar measure (mean of the
//!    channels) and `dP_j`'s colour.
//! 3. Rays leave from uniform points with cosine-distributed directions
//!    ([`RayTransport::shoot`]); the element a ray lands on (front side) receives its power.
//!    Received power is the new unshot power times `rho`, and adds to the element's total.
//! 4. Repeat until a step casts no ray. Because the rounding is unbiased, stopping there loses
//!    no energy in expectation: the estimate is unbiased for the full Neumann series, with
//!    no residual to add back.
//!
//! Then `b_i = e_i + rho_i (received_i / a_i)`, and the indirect irradiance (for rendering with
//! direct light per pixel) is everything received after the first step, `/ a_i`.
//!
//! Parameters: [`MonteCarloParams`]; the quantum is chosen so that a batch casts about the rays
//! the budget asks for (the batch's total is measured and the next quantum corrected).
//! Cost: about `P_total / q` rays a batch, O(n) work per step besides; memory about 130 bytes an
//! element. Error: receivers are not chosen, so small or dark elements get few hits and show
//! more noise than large bright ones (their relative error is about `1 / sqrt(hits)`);
//! [`super::mc_gathering`] gives every element its own rays.

use glam::DVec3;

use super::monte_carlo::{scalar, Estimator, McSolver, MonteCarloParams};
use super::System;
use crate::error::Result;
use crate::sampling::{mix64, Rng};
use crate::transport::stochastic::RayTransport;

/// Steps of one batch at most (a batch ends long before: power falls by `rho` a step).
const MAX_STEPS: usize = 100_000;

/// Rays an element needs for a relative error of 1 (the budget's first guess; measured on the
/// Cornell box at 10,000 elements: 2% with 38 M rays).
const RAYS_PER_ELEMENT_GUESS: f64 = 1.5;

/// Monte Carlo shooting: one batch a [`super::Solver::step`].
pub type McShooting<'a> = McSolver<'a, Shooting<'a>>;

/// The batches of [`McShooting`].
pub struct Shooting<'a> {
    system: System<'a>,
    rays: &'a RayTransport<'a>,
    seed: u64,
    /// Rays per unit of scalar power the last batch cast (to size the next quantum).
    rays_per_power: f64,
    emitted: f64,
}

impl<'a> McShooting<'a> {
    /// A solver for `system` (areas are the exposed areas the ray transport was built with).
    pub fn shooting(
        system: System<'a>,
        rays: &'a RayTransport<'a>,
        params: &MonteCarloParams,
    ) -> Result<Self> {
        let emitted = scalar(system.emitted_power());
        // A first guess of rays per unit of emitted power: the mean reflectance r makes the
        // total shot power about emitted / (1 - r).
        let total_area: f64 = system.area.iter().sum();
        let mean_rho = if total_area > 0.0 {
            system
                .area
                .iter()
                .zip(system.rho)
                .map(|(a, r)| a * scalar(*r))
                .sum::<f64>()
                / total_area
        } else {
            0.0
        };
        let est = Shooting {
            system,
            rays,
            seed: params.seed,
            rays_per_power: 1.0 / (1.0 - mean_rho).max(0.05),
            emitted,
        };
        McSolver::new(est, system, rays.len(), params)
    }
}

impl Estimator for Shooting<'_> {
    fn name(&self) -> &'static str {
        "mc-shooting"
    }

    fn rays_per_element_guess(&self) -> f64 {
        RAYS_PER_ELEMENT_GUESS
    }

    fn batch(&mut self, index: usize, target: u64) -> (Vec<DVec3>, Vec<DVec3>, u64) {
        let sys = self.system;
        let n = sys.len();
        let q = self.emitted * self.rays_per_power / target as f64;
        let unshot: Vec<DVec3> = (0..n).map(|i| sys.area[i] * sys.emission[i]).collect();
        let batch_key = mix64(self.seed ^ mix64(index as u64 + 1));
        let shot = shoot_until_done(self.rays, sys, unshot, q, batch_key);
        let b: Vec<DVec3> = (0..n)
            .map(|i| sys.emission[i] + sys.rho[i] * shot.received[i] / sys.area[i])
            .collect();
        let indirect: Vec<DVec3> = (0..n)
            .map(|i| ((shot.received[i] - shot.first[i]) / sys.area[i]).max(DVec3::ZERO))
            .collect();
        // Correct the quantum for the next batch from what this one cast.
        if shot.rays > 0 {
            self.rays_per_power = shot.rays as f64 * q / self.emitted;
        }
        (b, indirect, shot.rays)
    }
}

/// What [`shoot_until_done`] returns.
pub(crate) struct Shot {
    /// Power received by every element over all steps (before its reflectance).
    pub received: Vec<DVec3>,
    /// Power received in the first step.
    pub first: Vec<DVec3>,
    /// Rays cast.
    pub rays: u64,
}

/// Steps 2-4 of the module docs: shoots `unshot` power (per element) with quantum `q`,
/// reflecting what arrives, until a step casts no ray.
pub(crate) fn shoot_until_done(
    rays: &RayTransport,
    sys: System,
    mut unshot: Vec<DVec3>,
    q: f64,
    key: u64,
) -> Shot {
    let n = sys.len();
    let mut received_total = vec![DVec3::ZERO; n];
    let mut first = vec![DVec3::ZERO; n];
    let mut counts = vec![0u32; n];
    let mut carry = vec![DVec3::ZERO; n];
    let mut cast = 0u64;
    for step in 0..MAX_STEPS {
        let step_key = mix64(key ^ (step as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        // Systematic sampling of ray counts.
        let offset = Rng::new(step_key).next_f64();
        let mut acc = 0.0f64;
        let mut any = 0u64;
        for j in 0..n {
            let s = scalar(unshot[j]);
            if s <= 0.0 {
                counts[j] = 0;
                continue;
            }
            let before = (acc + offset).floor();
            acc += s / q;
            let c = ((acc + offset).floor() - before).min(u32::MAX as f64) as u32;
            counts[j] = c;
            if c > 0 {
                carry[j] = unshot[j] * (q / s);
                any += c as u64;
            }
        }
        if any == 0 {
            break;
        }
        let received = rays.shoot(&counts, &carry, step_key);
        cast += any;
        for i in 0..n {
            let r = received[i];
            unshot[i] = sys.rho[i] * r;
            received_total[i] += r;
            if step == 0 {
                first[i] = r;
            }
        }
    }
    Shot {
        received: received_total,
        first,
        rays: cast,
    }
}
