//! Monte Carlo shooting: stochastic relaxation radiosity in the power formulation (Neumann,
//! Feda, Kopp & Purgathofer 1995, "A new stochastic radiosity method for highly complex
//! scenes"; Bekaert 1999, ch. 5 "incremental stochastic Jacobi"; Dutre, Bekaert & Bala,
//! *Advanced Global Illumination*, ch. 6). No form factor is ever computed or stored.
//!
//! One batch (an independent unbiased estimate, combined with the others by
//! [`super::monte_carlo::BatchMean`]):
//!
//! 1. The emitters' shot, `a_j E_j` spread over the scene, by next-event estimation
//!    ([`RayTransport::direct_irradiance`]: every element joins points of its own to points on
//!    the emitters by shadow rays): the power each element receives straight from the lamps,
//!    `a_i h_i`. Its unshot power is then `dP_i = rho_i a_i h_i`. (Shooting the emitters'
//!    power by cosine rays instead, as the later steps do, hands the lamp's power out to
//!    whatever its rays happen to hit: measured on the Cornell box at 10,000 elements with
//!    `--tolerance 0.02`, 49.5 M rays and 7.80 s for 2.35% against the exact solution; with this
//!    first step 19.5 M rays and 3.80 s for 2.24%.)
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
//! Then `b_i = e_i + rho_i (h_i + received_i / a_i)`, and the indirect irradiance (for
//! rendering with direct light per pixel) is `received_i / a_i`.
//!
//! Parameters: [`MonteCarloParams`]; a batch of `N` rays spends [`DIRECT_SHARE`] of them on the
//! direct light and the rest on shooting (the quantum is corrected batch by batch from the rays
//! the last one cast). Cost: about `N` rays a batch, O(n) work per step besides; memory about
//! 130 bytes an element. Error: the indirect light is not aimed at receivers, so small or dark
//! elements get few hits of it and show more noise than large bright ones (relative error of
//! their indirect light about `1 / sqrt(hits)`); [`super::mc_gathering`] gives every element
//! its own rays for every bounce.

use glam::DVec3;
use rayon::prelude::*;

use super::monte_carlo::{scalar, Estimator, McSolver, MonteCarloParams};
use super::System;
use crate::error::Result;
use crate::sampling::{mix64, Rng};
use crate::transport::stochastic::{Emitters, RayTransport};

/// Steps of one batch at most (a batch ends long before: power falls by `rho` a step).
const MAX_STEPS: usize = 100_000;

/// Elements per chunk of the ray-count pass (fixed, so counts do not depend on threads).
const COUNT_CHUNK: usize = 1 << 14;

/// Rays an element needs for a relative error of 1 (the budget's first guess; measured on the
/// Cornell box at 10,000 elements: an estimated 2.49% with 12 M rays, so 2% with about 19 M).
const RAYS_PER_ELEMENT_GUESS: f64 = 0.75;

/// The fraction of a batch's rays spent on the direct light (step 1). Measured on the Cornell
/// box at 10,000 elements, 12 M rays, error against the exact solution: 0.08 -> 2.91%,
/// 0.15 -> 2.82%, 0.25 -> 2.99%, 0.6 -> 3.97% (the direct light's control variate leaves little
/// noise; the shot indirect light needs the rays).
pub const DIRECT_SHARE: f64 = 0.15;

/// Monte Carlo shooting: one batch a [`super::Solver::step`].
pub type McShooting<'a> = McSolver<'a, Shooting<'a>>;

/// The batches of [`McShooting`].
pub struct Shooting<'a> {
    system: System<'a>,
    rays: &'a RayTransport<'a>,
    emitters: &'a Emitters,
    seed: u64,
    /// Rays per unit of scalar unshot power the last batch's shooting cast (to size the next
    /// quantum).
    rays_per_power: f64,
}

impl<'a> McShooting<'a> {
    /// A solver for `system` (areas are the exposed areas the ray transport was built with);
    /// `emitters` from the same mesh.
    pub fn shooting(
        system: System<'a>,
        rays: &'a RayTransport<'a>,
        emitters: &'a Emitters,
        params: &MonteCarloParams,
    ) -> Result<Self> {
        // A first guess of rays per unit of reflected power: the mean reflectance r makes the
        // total shot power about reflected / (1 - r).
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
            emitters,
            seed: params.seed,
            rays_per_power: 1.0 / (1.0 - mean_rho).max(0.05),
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
        let before = self.rays.rays_cast();
        let batch_key = mix64(self.seed ^ mix64(index as u64 + 1));
        // Step 1: the emitters' shot by next-event estimation.
        let k = ((DIRECT_SHARE * target as f64 / n as f64).round() as u32).max(1);
        let h = self.rays.direct_irradiance(self.emitters, k, batch_key);
        let direct_rays = self.rays.rays_cast() - before;
        let unshot: Vec<DVec3> = (0..n).map(|i| sys.area[i] * sys.rho[i] * h[i]).collect();
        let reflected = scalar(unshot.iter().copied().sum());
        let mut b: Vec<DVec3> = (0..n)
            .map(|i| sys.emission[i] + sys.rho[i] * h[i])
            .collect();
        let mut indirect = vec![DVec3::ZERO; n];
        let left = target.saturating_sub(direct_rays).max(1);
        if reflected > 0.0 {
            let q = reflected * self.rays_per_power / left as f64;
            let key = mix64(batch_key ^ 0x0073_686f_6f74);
            let shot = shoot_until_done(self.rays, sys, unshot, q, key);
            for i in 0..n {
                let g = shot.received[i] / sys.area[i];
                b[i] += sys.rho[i] * g;
                indirect[i] = g;
            }
            // Correct the quantum for the next batch from what this one cast.
            if shot.rays > 0 {
                self.rays_per_power = shot.rays as f64 * q / reflected;
            }
        }
        (b, indirect, self.rays.rays_cast() - before)
    }
}

/// What [`shoot_until_done`] returns.
pub(crate) struct Shot {
    /// Power received by every element over all steps (before its reflectance).
    pub received: Vec<DVec3>,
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
    let mut counts = vec![0u32; n];
    let mut carry = vec![DVec3::ZERO; n];
    let mut cast = 0u64;
    for step in 0..MAX_STEPS {
        let step_key = mix64(key ^ (step as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        // Systematic sampling of ray counts, in fixed chunks (the same for any thread count):
        // each chunk's expected rays in parallel, their running sum in order, then every
        // chunk's counts from its starting offset in parallel. (Serial, these O(n) passes were
        // 5% of a million-element run with one core idle.)
        let offset = Rng::new(step_key).next_f64();
        let expected: Vec<f64> = unshot
            .par_chunks(COUNT_CHUNK)
            .map(|c| c.iter().map(|&u| scalar(u).max(0.0) / q).sum())
            .collect();
        let mut starts = Vec::with_capacity(expected.len());
        let mut acc = 0.0f64;
        for e in &expected {
            starts.push(acc);
            acc += e;
        }
        let any: u64 = counts
            .par_chunks_mut(COUNT_CHUNK)
            .zip(carry.par_chunks_mut(COUNT_CHUNK))
            .zip(unshot.par_chunks(COUNT_CHUNK))
            .zip(starts.par_iter())
            .map(|(((counts, carry), unshot), &start)| {
                let mut acc = start;
                let mut any = 0u64;
                for ((count, carry), &u) in counts.iter_mut().zip(carry).zip(unshot) {
                    let s = scalar(u);
                    // A NaN power gives no rays, as in the pass above.
                    if s.is_nan() || s <= 0.0 {
                        *count = 0;
                        continue;
                    }
                    // acc + offset >= 0: truncation is floor.
                    let before = (acc + offset) as u64;
                    acc += s / q;
                    let c = ((acc + offset) as u64 - before).min(u32::MAX as u64) as u32;
                    *count = c;
                    if c > 0 {
                        *carry = u * (q / s);
                        any += c as u64;
                    }
                }
                any
            })
            .sum();
        if any == 0 {
            break;
        }
        let received = rays.shoot(&counts, &carry, step_key);
        cast += any;
        unshot
            .par_iter_mut()
            .zip(received_total.par_iter_mut())
            .zip(received.par_iter().zip(sys.rho.par_iter()))
            .for_each(|((u, total), (&r, &rho))| {
                *u = rho * r;
                *total += r;
            });
    }
    Shot {
        received: received_total,
        rays: cast,
    }
}
