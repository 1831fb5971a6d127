//! `hierarchical`: hierarchical radiosity with clustering (Hanrahan, Salzman & Aupperle 1991;
//! Smits, Arvo & Greenberg 1994; Sillion 1995), deterministic, no stored matrix.
//!
//! The elements of the mesh are the leaves of a binary hierarchy ([`tree`]): planar nodes
//! below each surface, clusters of surfaces above. Light moves along *links* between nodes
//! of any level ([`link`]), made by a refinement oracle on the power a link may carry
//! (B x F x A with the reflectance of the receiver), split further where a link is partly
//! visible; a pass iterates the links to convergence ([`gather`]): every link adds, both ways,
//! the irradiance its source sends to its receiver; a push down the tree hands each node's
//! gathered irradiance to its leaves; `B = E + rho H` at the leaves; a pull up gives every node
//! its area-mean radiosity and every cluster its radiant intensity as order-2 spherical
//! harmonics ([`sh`]), which is what the next sweep's links read.
//!
//! Passes refine with a threshold `epsilon x (emitted power)` that shrinks by
//! `epsilon_ratio` per pass, the oracle reading the previous pass's radiosity (the first pass
//! reads emission plus an ambient estimate, `E + rho (sum E A / sum A) / (1 - rho_mean)`), each
//! pass warm-started from the last. The solve stops when the area-weighted relative RMS change
//! of the element radiosities between two passes is at most `tolerance` (the residual it
//! reports), after `max_passes`, or when a pass would exceed `max_links` (the last complete
//! pass is kept and reported as not converged).
//!
//! Cost: links O(n) for a fixed threshold (see [`link`]), memory O(elements + links) (36 bytes
//! a link, 216 a cluster), each sweep O(links + nodes); shadow rays `rays x links`.
//! Limits: cluster intensities and cluster irradiance are order-2 harmonics (a few percent on a
//! single lobe, see [`sh`]); the refinement keeps bright links off clusters. Partial visibility
//! of a link is a fraction of `rays` segments (noise on dim links, split on bright ones). Near
//! pairs of dim pieces get a softened kernel ([`link::Kernel::Near`]). The kernels' errors
//! scatter about the true factor sums (furnace: worst element 1.2%, mean +0.11%); an element
//! whose `rho x` factor sum would exceed 0.98 is scaled to it so the sweeps contract (the
//! sums are measured with a radiosity of 1 everywhere; the harmonics' small negative lobes make
//! this a near, not a strict, bound; [`gather::Plan::scale`], counted in the stats).
//! Exposure of covered element parts is not modelled (element areas are used whole).

pub mod gather;
pub mod link;
pub mod sh;
pub mod tree;

use crate::error::{Error, Result};
use crate::form_factor::Occluders;
use crate::mesh::Mesh;
use crate::progress::Progress;
use crate::solve::Solution;
use glam::DVec3;
use serde::Serialize;
use std::sync::atomic::Ordering;

/// Bytes of one link with its two gather-plan entries.
pub const LINK_BYTES: usize = std::mem::size_of::<link::Link>() + 2 * gather::ENTRY_BYTES;

/// Parameters of the hierarchical solver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HierarchicalParams {
    /// Stop when the area-weighted relative RMS change between two passes is at most this.
    /// Default 0.01.
    pub tolerance: f64,
    /// First pass's link error threshold, a fraction of the emitted power. Default 1e-4.
    pub epsilon: f64,
    /// The threshold's factor per pass, in (0, 1). Default 0.25.
    pub epsilon_ratio: f64,
    /// Most refinement passes. Default 8.
    pub max_passes: usize,
    /// Partly visible links are split when this times their power is above the threshold.
    /// Default 0.5.
    pub shadow_ratio: f64,
    /// Largest unoccluded factor bound of a point link. Default 0.25.
    pub factor_cap: f64,
    /// Shadow rays per link. Default 4.
    pub rays: usize,
    /// Seed of the shadow-ray samples.
    pub seed: u64,
    /// Most links of a pass (36 bytes each with their gather plan). Default 30 million
    /// (1.1 GB; the refinement holds the last pass's links beside them).
    pub max_links: usize,
    /// A pass's sweeps stop at this relative change of the power norm. Default 1e-5.
    pub sweep_tolerance: f64,
    /// Most sweeps of a pass. Default 1,000.
    pub max_sweeps: usize,
}

impl Default for HierarchicalParams {
    fn default() -> Self {
        HierarchicalParams {
            tolerance: 0.01,
            epsilon: 1e-4,
            epsilon_ratio: 0.25,
            max_passes: 8,
            shadow_ratio: 0.5,
            factor_cap: 0.25,
            rays: 4,
            seed: 0,
            max_links: 30_000_000,
            sweep_tolerance: 1e-5,
            max_sweeps: 1000,
        }
    }
}

impl HierarchicalParams {
    /// Checks the ranges in the field docs.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str| Err(Error::InvalidArgument(what.to_string()));
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return bad("hierarchical tolerance must be finite and >= 0");
        }
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return bad("hierarchical epsilon must be finite and > 0");
        }
        if !(self.epsilon_ratio > 0.0 && self.epsilon_ratio < 1.0) {
            return bad("hierarchical epsilon_ratio must be in (0, 1)");
        }
        if self.max_passes == 0 || self.max_sweeps == 0 || self.rays == 0 {
            return bad("hierarchical max_passes, max_sweeps and rays must be at least 1");
        }
        if self.max_links == 0 || self.max_links > (u32::MAX / 2) as usize {
            return bad("hierarchical max_links must be in 1..=2^31 - 1");
        }
        if !(self.shadow_ratio >= 0.0 && self.factor_cap > 0.0 && self.sweep_tolerance >= 0.0) {
            return bad("hierarchical shadow_ratio, factor_cap, sweep_tolerance out of range");
        }
        Ok(())
    }
}

/// What a hierarchical solve reports besides the radiosity.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HierarchyStats {
    /// Nodes of the hierarchy (elements, planar nodes above them, clusters).
    pub nodes: usize,
    /// Clusters among them.
    pub clusters: usize,
    /// Links of the final pass.
    pub links: usize,
    /// Of which element-to-element links with the closed-form factor.
    pub element_links: usize,
    /// Bytes of the final pass's links and of their gather plan (both directions).
    pub link_bytes: usize,
    /// Refinement passes run.
    pub passes: usize,
    /// Link count per pass.
    pub links_per_pass: Vec<usize>,
    /// Sweeps over the links, all passes.
    pub sweeps: usize,
    /// The last pass's threshold as a fraction of the emitted power.
    pub epsilon: f64,
    /// Whether a pass stopped at `max_links` (its links were dropped).
    pub link_limit_reached: bool,
    /// The largest sum of an element's factors through the final links (1 in a closed scene
    /// with exact factors).
    pub max_factor_sum: f64,
    /// Elements whose factors were scaled so that the sweeps contract
    /// ([`gather::Plan::scale`]).
    pub scaled_elements: usize,
    /// Whether the last pass's sweeps reached their tolerance.
    pub sweeps_converged: bool,
}

/// A hierarchical solve's result.
pub struct Solved {
    /// Radiosity per element, iterations = sweeps, residual = last RMS change between passes.
    pub solution: Solution,
    /// Per element, the irradiance the solution carries minus the part straight from emitters.
    pub indirect: Vec<DVec3>,
    /// Statistics.
    pub stats: HierarchyStats,
    /// Shadow rays cast.
    pub shadow_rays: u64,
}

/// Solves the mesh's radiosity hierarchically (see the module header).
pub fn solve(
    mesh: &Mesh,
    occ: &Occluders,
    params: &HierarchicalParams,
    progress: &dyn Progress,
) -> Result<Solved> {
    params.validate()?;
    if mesh.is_empty() {
        return Err(Error::InvalidArgument("the mesh has no elements".into()));
    }
    let tree = tree::Tree::build(mesh);
    let emission = mesh.emission();
    let rho = mesh.rho();
    let total_area = mesh.total_area();
    let power: f64 = emission
        .iter()
        .zip(&mesh.area)
        .map(|(e, a)| e.max_element() * a)
        .sum();
    let rho_mean = tree.nodes[tree.root as usize].rho.min(0.999);
    let ambient = if total_area > 0.0 {
        power / total_area / (1.0 - rho_mean)
    } else {
        0.0
    };
    let mut b_est: Vec<f64> = tree
        .nodes
        .iter()
        .map(|n| n.emission + n.rho * ambient)
        .collect();
    let rho_max: Vec<f64> = rho.iter().map(|r| r.max_element()).collect();
    let mut state = gather::State::new(mesh, emission, rho);
    let mut prev: Option<Vec<DVec3>> = None;
    let mut history = Vec::new();
    let mut links_per_pass = Vec::new();
    let mut links: Vec<link::Link> = Vec::new();
    let mut plan = gather::Plan::new(&tree, &links, &rho_max);
    let mut sweeps = 0;
    let mut sweeps_converged = true;
    let mut residual = f64::INFINITY;
    let mut converged = false;
    let mut limit = false;
    let mut epsilon = params.epsilon;
    let mut rays_cast = 0;
    progress.start("solve (hierarchical)", params.max_passes as u64);
    for pass in 0..params.max_passes {
        crate::progress::check(progress)?;
        let eps = params.epsilon * params.epsilon_ratio.powi(pass as i32);
        let r = link::Refine {
            tree: &tree,
            mesh,
            occ,
            b_est: &b_est,
            epsilon: eps * power,
            shadow_ratio: params.shadow_ratio,
            factor_cap: params.factor_cap,
            rays: params.rays,
            seed: params.seed,
            max_links: params.max_links,
            count: Default::default(),
            overflow: Default::default(),
            rays_cast: Default::default(),
        };
        let new_links = if pass == 0 {
            r.run()
        } else {
            r.refine_links(&links)
        };
        rays_cast += r.rays_cast.load(Ordering::Relaxed);
        if r.overflow.load(Ordering::Relaxed) {
            limit = true;
            if pass == 0 {
                return Err(Error::TooLarge {
                    what: format!(
                        "the hierarchical links of {} elements at threshold {eps:.1e}",
                        mesh.len()
                    ),
                    // At least the limit: the pass stopped there.
                    needed_mib: (params.max_links * LINK_BYTES) as f64 / (1u64 << 20) as f64,
                    limit_mib: (params.max_links * LINK_BYTES) as f64 / (1u64 << 20) as f64,
                    hint: "ask for fewer elements or a larger first threshold".into(),
                });
            }
            break;
        }
        links = new_links;
        links_per_pass.push(links.len());
        epsilon = eps;
        plan = gather::Plan::new(&tree, &links, &rho_max);
        let (run, done) = state.iterate(
            &tree,
            &plan,
            params.sweep_tolerance,
            params.max_sweeps,
            progress,
        )?;
        sweeps += run;
        sweeps_converged = done;
        let b = state.b_leaf.clone();
        if let Some(old) = &prev {
            residual = rms_change(&mesh.area, old, &b);
            history.push(residual);
        }
        progress.inc(1);
        if prev.is_some() && residual <= params.tolerance {
            converged = true;
            break;
        }
        b_est = state
            .node_radiosity(&tree)
            .iter()
            .map(|b| b.max_element())
            .collect();
        prev = Some(b);
    }
    progress.finish();
    let indirect = state.indirect(&tree, &plan);
    let element_links = links
        .iter()
        .filter(|l| {
            let (p, q) = (&tree.nodes[l.p as usize], &tree.nodes[l.q as usize]);
            p.is_leaf() && q.is_leaf() && matches!(l.kernel, link::Kernel::Form(_))
        })
        .count();
    let stats = HierarchyStats {
        nodes: tree.nodes.len(),
        clusters: tree.clusters,
        links: links.len(),
        element_links,
        link_bytes: links.len() * LINK_BYTES,
        passes: links_per_pass.len(),
        links_per_pass,
        sweeps,
        epsilon,
        link_limit_reached: limit,
        max_factor_sum: plan.max_factor_sum,
        scaled_elements: plan.scaled_elements,
        sweeps_converged,
    };
    Ok(Solved {
        solution: Solution {
            b: state.b_leaf,
            iterations: sweeps,
            residual: if residual.is_finite() { residual } else { 1.0 },
            history,
            solver: "hierarchical".into(),
            converged,
        },
        indirect,
        stats,
        shadow_rays: rays_cast,
    })
}

/// `sqrt(sum A |b - a|^2 / sum A |b|^2)` over the three channels (0 when both are 0).
pub fn rms_change(area: &[f64], a: &[DVec3], b: &[DVec3]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for ((w, x), y) in area.iter().zip(a).zip(b) {
        num += w * (*y - *x).length_squared();
        den += w * y.length_squared();
    }
    if den > 0.0 {
        (num / den).sqrt()
    } else if num > 0.0 {
        1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshParams;
    use crate::pipeline::{self, Quality, SolveOptions};
    use crate::progress::NoProgress;
    use crate::solve::SolverKind;

    fn hierarchical(mesh: &Mesh, params: &HierarchicalParams) -> Solved {
        let occ = Occluders::from_mesh(mesh);
        solve(mesh, &occ, params, &NoProgress).unwrap()
    }

    #[test]
    fn furnace_gives_e_over_one_minus_rho_everywhere() {
        // Closed box, rho 0.5, L_e 1: B = pi / (1 - 0.5) on every element, whatever the
        // links, if the factors of every element sum to 1. Point links and the harmonics are
        // approximations whose errors scatter about the true sums (measured: worst element
        // 1.2% off, area mean +0.11%; clipping every factor sum above 1 gave a mean 3% low, a
        // kernel off by a constant factor is off by tens of percent).
        let scene = crate::testing::closed_box(glam::DVec3::new(1.0, 0.7, 1.3), 0.5, 1.0);
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.1)).unwrap();
        let s = hierarchical(&mesh, &HierarchicalParams::default());
        let want = std::f64::consts::PI / 0.5;
        let worst = s
            .solution
            .b
            .iter()
            .map(|b| ((b.x - want) / want).abs())
            .fold(0.0, f64::max);
        let mean: f64 = s
            .solution
            .b
            .iter()
            .zip(&mesh.area)
            .map(|(b, a)| a * b.x)
            .sum::<f64>()
            / mesh.total_area();
        assert!(worst < 0.03, "worst element off by {worst}");
        assert!((mean / want - 1.0).abs() < 0.005, "mean {mean} vs {want}");
        assert!(s.stats.links > 0 && s.stats.clusters > 0);
        assert!(s.solution.converged);
    }

    /// Exact factors and LU on the same mesh, whole element areas (the hierarchical solver
    /// does not model exposure).
    fn reference(scene: &crate::scene::Scene, mesh: MeshParams) -> pipeline::Solved {
        let mut o = SolveOptions::for_quality(Quality::Default);
        o.mesh = mesh;
        o.solver = SolverKind::Direct;
        o.exposure = false;
        o.settings.exact.rays_per_side = 3;
        pipeline::solve_scene(scene, &o, &NoProgress).unwrap()
    }

    #[test]
    fn cornell_box_agrees_with_exact_factors_and_tightens_with_the_tolerance() {
        let scene = crate::testing::cornell_box();
        let params = MeshParams::Elements(1500);
        let r = reference(&scene, params);
        let mesh = Mesh::subdivide(&scene, params).unwrap();
        let objects = |b: &[DVec3]| pipeline::object_radiosity(&mesh, b);
        let want = objects(&r.solution.b);
        let worst = |b: &[DVec3]| {
            objects(b)
                .iter()
                .zip(&want)
                .filter(|(_, w)| w.name != "light")
                .map(|(g, w)| {
                    (0..3)
                        .map(|k| ((g.radiosity[k] - w.radiosity[k]) / w.radiosity[k]).abs())
                        .fold(0.0, f64::max)
                })
                .fold(0.0, f64::max)
        };
        let coarse = hierarchical(&mesh, &HierarchicalParams::default());
        let fine = hierarchical(
            &mesh,
            &HierarchicalParams {
                tolerance: 0.002,
                ..HierarchicalParams::default()
            },
        );
        let (wc, wf) = (worst(&coarse.solution.b), worst(&fine.solution.b));
        // Measured: 1.4% and 0.56% worst object channel (reflected power -0.04%).
        assert!(wc < 0.03, "default tolerance: worst object {wc}");
        assert!(wf < 0.015, "tolerance 0.002: worst object {wf}");
        assert!(wf < wc, "{wf} vs {wc}");
        assert!(fine.stats.links > coarse.stats.links);
        // Total reflected power.
        let power = |b: &[DVec3]| -> f64 {
            b.iter()
                .zip(&mesh.area)
                .zip(&mesh.emission())
                .map(|((b, a), e)| a * crate::solve::l1(*b - *e))
                .sum()
        };
        let (pr, pf) = (power(&r.solution.b), power(&fine.solution.b));
        assert!(
            (pf / pr - 1.0).abs() < 0.005,
            "reflected power {pf} vs {pr}"
        );
    }

    #[test]
    fn indirect_light_is_the_solution_less_the_direct_part() {
        // A box lit from its ceiling: the indirect irradiance is below the total everywhere,
        // positive on the floor (light comes back from the walls), and B = E + rho H holds
        // with H = direct + indirect.
        let scene = crate::testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(600)).unwrap();
        let s = hierarchical(&mesh, &HierarchicalParams::default());
        let rho = mesh.rho();
        let e = mesh.emission();
        let mut some = false;
        for i in 0..mesh.len() {
            let h = (s.solution.b[i] - e[i]) / rho[i].max(DVec3::splat(1e-12));
            if rho[i].min_element() > 0.0 {
                assert!(s.indirect[i].cmple(h + DVec3::splat(1e-9)).all());
                some |= s.indirect[i].min_element() > 0.0;
            }
        }
        assert!(some);
    }

    #[test]
    fn a_link_limit_keeps_the_last_complete_pass_or_refuses() {
        let scene = crate::testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(600)).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let tiny = HierarchicalParams {
            max_links: 10,
            ..HierarchicalParams::default()
        };
        assert!(matches!(
            solve(&mesh, &occ, &tiny, &NoProgress),
            Err(Error::TooLarge { .. })
        ));
        let first = hierarchical(&mesh, &HierarchicalParams::default());
        let limit = HierarchicalParams {
            max_links: first.stats.links_per_pass[0] + 1,
            tolerance: 0.0,
            ..HierarchicalParams::default()
        };
        let s = hierarchical(&mesh, &limit);
        assert!(s.stats.link_limit_reached && !s.solution.converged);
        assert_eq!(s.stats.links, first.stats.links_per_pass[0]);
    }
}
