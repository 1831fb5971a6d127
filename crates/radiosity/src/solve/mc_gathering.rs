//! Monte Carlo gathering: stochastic Jacobi iterations in the gathering form (the seed: "samples
//! in the unit circle, lifted onto the hemisphere ... the average of the radiosities discovered
//! by each ray"; Bekaert 1999, ch. 5; Dutre, Bekaert & Bala, *Advanced Global Illumination*,
//! ch. 6), with the first bounce gathered from the emitters directly. No form factor is ever
//! computed or stored.
//!
//! Write `b = e + r`, `r` the reflected radiosity: `r_i = rho_i (h_i + (F r)_i)` with
//! `h_i = (F e)_i` the direct irradiance. One batch (an independent unbiased estimate, combined
//! with the others by [`super::monte_carlo::BatchMean`]):
//!
//! 1. `h_i` by next-event estimation ([`RayTransport::direct_irradiance`]): `k` points on each
//!    element, each joined by a shadow ray to a point on an emitter chosen by power. Cosine
//!    rays would find a small lamp rarely; sampling the lamps gives every element the same
//!    number of direct-light samples whatever the lamp's size.
//! 2. `dr = rho h`, `r = dr`; then increments: `g = gather(dr)` (every element casts cosine rays
//!    and averages `dr` where they land: an unbiased estimate of `F dr`), `dr = rho g`, `r += dr`,
//!    until `dr` carries less than `1e-5` of `r`'s power (the Neumann series' tail: a bias
//!    below that fraction). Rays per element fall with `dr`'s power, never below 1; once `dr`
//!    carries less than [`SHOOT_TAIL`] of the first increment, the rest of the series is shot
//!    instead ([`super::mc_shooting`]: rays in proportion to the power left, where gathering
//!    would cost `n` rays a step however little is left). Tried and dropped: fractions of a ray
//!    per element in the tail (`floor(k + u)` rays weighted `1 / k`): the rare heavy samples
//!    spread through the later steps, 20x the rays for the same error at 10,000 elements.
//!
//! Every element gets `k` rays of its own in each step, so small and dark elements are as well
//! resolved as large bright ones (their error does not depend on how much light they get).
//! The indirect irradiance (for rendering with direct light per pixel) is the sum of the `g`.
//!
//! Parameters: [`MonteCarloParams`]; `k` per batch from the budget (`rays / (2 n)` for the
//! direct and the first gather, fewer later). Cost: about `n k (2 + rho / (1 - rho))` rays a
//! batch; memory about 110 bytes an element.

use glam::DVec3;
use rayon::prelude::*;

use super::mc_shooting::shoot_until_done;
use super::monte_carlo::{scalar, Estimator, McSolver, MonteCarloParams};
use super::{power_norm, System};
use crate::error::Result;
use crate::sampling::mix64;
use crate::transport::stochastic::{Emitters, RayTransport};

/// The increments stop when they carry less than this fraction of the reflected power.
pub const TAIL: f64 = 1e-5;

/// Below this fraction of the first increment's power, the rest of the series is shot
/// ([`super::mc_shooting`]) instead of gathered: gathering costs at least a ray an element a
/// step, shooting rays in proportion to the power left.
pub const SHOOT_TAIL: f64 = 1e-3;

/// Rays (per element, in expectation) the shot tail casts in its first step.
const TAIL_RAYS_PER_ELEMENT: f64 = 1.0;

/// Steps of one batch at most.
const MAX_STEPS: usize = 200;

/// Rays an element needs for a relative error of 1 (the budget's first guess; measured on the
/// Cornell box at 10,000 elements: 2% with 16 M rays).
const RAYS_PER_ELEMENT_GUESS: f64 = 0.6;

/// Monte Carlo gathering: one batch a [`super::Solver::step`].
pub type McGathering<'a> = McSolver<'a, Gathering<'a>>;

/// The batches of [`McGathering`].
pub struct Gathering<'a> {
    system: System<'a>,
    rays: &'a RayTransport<'a>,
    emitters: &'a Emitters,
    seed: u64,
}

impl<'a> McGathering<'a> {
    /// A solver for `system` (areas are the exposed areas the ray transport was built with);
    /// `emitters` from the same mesh.
    pub fn gathering(
        system: System<'a>,
        rays: &'a RayTransport<'a>,
        emitters: &'a Emitters,
        params: &MonteCarloParams,
    ) -> Result<Self> {
        let est = Gathering {
            system,
            rays,
            emitters,
            seed: params.seed,
        };
        McSolver::new(est, system, rays.len(), params)
    }
}

impl Estimator for Gathering<'_> {
    fn name(&self) -> &'static str {
        "mc-gathering"
    }

    fn rays_per_element_guess(&self) -> f64 {
        RAYS_PER_ELEMENT_GUESS
    }

    fn batch(&mut self, index: usize, target: u64) -> (Vec<DVec3>, Vec<DVec3>, u64) {
        let sys = self.system;
        let n = sys.len();
        let before = self.rays.rays_cast();
        let k0 = ((target as f64 / (2.0 * n as f64)).round() as u32).max(1);
        let batch_key = mix64(self.seed ^ mix64(index as u64 + 1));
        let h = self.rays.direct_irradiance(self.emitters, k0, batch_key);
        let mut dr: Vec<DVec3> = (0..n).map(|i| sys.rho[i] * h[i]).collect();
        let mut r = dr.clone();
        let mut indirect = vec![DVec3::ZERO; n];
        let first = power_norm(sys.area, &dr);
        for step in 1..MAX_STEPS {
            let now = power_norm(sys.area, &dr);
            if now <= TAIL * power_norm(sys.area, &r) || first == 0.0 {
                break;
            }
            if now <= SHOOT_TAIL * first {
                // The rest of the series by shooting: rays in proportion to the power left.
                let unshot: Vec<DVec3> = (0..n).map(|i| sys.area[i] * dr[i]).collect();
                let left = scalar(unshot.iter().copied().sum());
                let q = left / (TAIL_RAYS_PER_ELEMENT * n as f64);
                let key = mix64(batch_key ^ 0x7461_696c);
                let shot = shoot_until_done(self.rays, sys, unshot, q, key);
                for i in 0..n {
                    let h = shot.received[i] / sys.area[i];
                    r[i] += sys.rho[i] * h;
                    indirect[i] += h;
                }
                break;
            }
            let k = (k0 as f64 * now / first).round().max(1.0);
            let key = mix64(batch_key ^ (step as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
            let g = self.rays.gather(k, &dr, key);
            dr.par_iter_mut()
                .zip(r.par_iter_mut())
                .zip(indirect.par_iter_mut())
                .zip(g.par_iter().zip(sys.rho.par_iter()))
                .for_each(|(((dr, r), ind), (&g, &rho))| {
                    *dr = rho * g;
                    *r += *dr;
                    *ind += g;
                });
        }
        let b = (0..n).map(|i| sys.emission[i] + r[i]).collect();
        (b, indirect, self.rays.rays_cast() - before)
    }
}
