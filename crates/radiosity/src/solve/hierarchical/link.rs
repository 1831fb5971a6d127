//! Links between nodes and the refinement that makes them (Hanrahan, Salzman & Aupperle 1991,
//! with clusters as in Smits, Arvo & Greenberg 1994).
//!
//! A link couples two nodes both ways. Starting from the root's interaction with itself, a
//! pair `(p, q)` is linked when
//!
//! - their bounding spheres are apart (so the centroid-to-centroid kernel stands for the pair),
//! - the unoccluded factor bound `max(A_p cos_p, A_q cos_q) / (pi r^2)` is at most
//!   [`Refine::factor_cap`] (the point kernel is a fair estimate), and
//! - the error bound of the transfer is at most `epsilon`: the power the link may carry,
//!   `G max(B_p rho_q, B_q rho_p)` with `G = A_p A_q cos_p cos_q / (pi r^2)` an upper bound
//!   (cosines widened by the spheres; 1 for a cluster), times the relative error of the
//!   point kernel over the pair, `((R_p + R_q) / r)^2`, and at least [`CLUSTER_ERROR`] for a
//!   cluster (a B x F x A oracle weighted by the kernel's variation, after Hanrahan et al. and
//!   Holzschuch & Sillion: refinement goes where light goes and where splitting helps; the
//!   reflectance counts because a black receiver's error never shows);
//!
//! otherwise, when the whole power bound is below `epsilon` (near pairs of small, dim pieces),
//! the pair is linked with a softened kernel ([`Kernel::Near`]); otherwise the node with the
//! larger sphere is split. Visibility of an accepted pair is the
//! fraction of `rays` shadow rays between points sampled by area on the two nodes (pairs seeded
//! by their node ids, so runs are reproducible for any thread count); a partly visible pair
//! with `shadow_ratio x power` above `epsilon` is split first (shadow boundaries refine).
//! Two elements that still fail the tests get the closed-form unoccluded factor of the two
//! polygons ([`analytic::polygon_to_polygon`]) times the visible fraction of `rays` segments. Planar nodes of one surface (or its two
//! sides) never exchange light; pairs that face away from each other are culled.
//!
//! Cost: O(links) kernel evaluations and `rays x links` shadow rays; the number of links grows
//! with the light's complexity and as O(n) in the elements for a fixed epsilon (each node's
//! links are to nodes of about its size at a distance, a bounded number per level).

use super::tree::{Node, Tree, NONE};
use crate::form_factor::{analytic, Occluders};
use crate::ids::ElementId;
use crate::mesh::Mesh;
use crate::sampling::{mix64, point_on_polygon, Rng};
use crate::visibility::Ray;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

/// How a link transfers light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kernel {
    /// Two nodes apart: the mean of `v_k / r_k^2` over the shadow-ray segments (`v_k` = 1
    /// when the segment is clear); cosines and directional intensities are taken at transfer
    /// time from the nodes (planar normals, cluster harmonics) along the centroids'
    /// direction. (Sampling the cosines too, `A_p A_q mean_k(v_k cos_p cos_q / (pi r_k^2))`,
    /// is unbiased but left per-element factor sums 10-20% apart with 4 rays; the centroid
    /// cosines are smooth, biased by at most about `((R_p + R_q) / r)^2`, which the oracle
    /// bounds.)
    Point(f32),
    /// A pair too close for the point kernel whose whole transfer is below the threshold:
    /// `V / (r^2 + (A_p + A_q) / pi)`, used as [`Kernel::Point`] (the softened distance
    /// keeps every factor below 1).
    Near(f32),
    /// Two elements: the symmetric `G = A_p F_pq`, closed-form times the visible fraction.
    Form(f32),
}

/// One link (used both ways).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    /// One node.
    pub p: u32,
    /// The other.
    pub q: u32,
    /// Its kernel.
    pub kernel: Kernel,
    /// Visible fraction of its shadow rays.
    pub vis: f32,
}

/// What the shadow rays of a pair measured.
#[derive(Clone, Copy, Debug)]
struct Sampled {
    /// Visible fraction.
    v: f64,
    /// Mean of `v_k / r_k^2`.
    inv_r2: f64,
}

/// Settings of one refinement pass.
pub struct Refine<'a> {
    /// The hierarchy.
    pub tree: &'a Tree,
    /// The mesh it is over.
    pub mesh: &'a Mesh,
    /// Occluders for the shadow rays.
    pub occ: &'a Occluders,
    /// Estimated radiosity of every node (largest channel) for the oracle.
    pub b_est: &'a [f64],
    /// Power threshold of a link.
    pub epsilon: f64,
    /// Partly visible links are refined above `shadow_ratio x epsilon`.
    pub shadow_ratio: f64,
    /// Largest factor bound a point link may have.
    pub factor_cap: f64,
    /// Shadow rays per link.
    pub rays: usize,
    /// Seed of the ray samples.
    pub seed: u64,
    /// Most links; past it the pass stops (`overflow`).
    pub max_links: usize,
    /// Links made so far (all threads).
    pub count: AtomicUsize,
    /// Set when `max_links` was reached.
    pub overflow: AtomicBool,
    /// Shadow rays cast.
    pub rays_cast: AtomicU64,
}

/// The oracle's figures for one pair.
#[derive(Clone, Copy, Debug)]
struct Estimate {
    /// Whether the two bounding spheres are apart.
    apart: bool,
    /// Unoccluded factor bound, `max(A_p cos_p, A_q cos_q) / (pi r^2)`.
    factor: f64,
    /// Power bound, `G max(B_p rho_q, B_q rho_p)`.
    power: f64,
    /// Error bound of the unoccluded transfer: `power` times the relative error of the
    /// kernel, `((R_p + R_q) / r)^2` (how much `cos cos / r^2` can vary over two spheres of
    /// those radii `r` apart), at least [`CLUSTER_ERROR`] when a cluster is involved.
    error: f64,
    /// Whether one of the two nodes can be split.
    refinable: bool,
}

/// Relative error charged to a transfer from or to a cluster: its directional distribution
/// is an order-2 harmonic (a few percent on one lobe, see [`super::sh`]).
pub const CLUSTER_ERROR: f64 = 0.1;

impl Estimate {
    /// Whether the pair may be linked before its visibility is known.
    fn fits(&self, r: &Refine) -> bool {
        self.apart && self.error <= r.epsilon && self.factor <= r.factor_cap
    }

    /// Whether a link with visible fraction `v` may stay at this level: it fits, and if it
    /// is partly visible, `shadow_ratio` times its power (the error a wrong visible fraction
    /// may make) is at most the threshold, or it cannot be split.
    fn keeps(&self, v: f64, r: &Refine) -> bool {
        let partly = v > 0.0 && v < 1.0;
        self.fits(r) && !(partly && self.power * r.shadow_ratio > r.epsilon && self.refinable)
    }
}

/// Below this many leaves a pair is refined on one thread.
const SERIAL_LEAVES: u64 = 4096;

impl Refine<'_> {
    /// All links of the root's interaction with itself.
    pub fn run(&self) -> Vec<Link> {
        let mut out = Vec::new();
        self.within(self.tree.root, &mut out);
        out
    }

    fn node(&self, i: u32) -> &Node {
        &self.tree.nodes[i as usize]
    }

    fn leaves(&self, i: u32) -> u64 {
        let n = self.node(i);
        (n.hi - n.lo) as u64
    }

    /// The links inside one node (its children's interactions).
    fn within(&self, i: u32, out: &mut Vec<Link>) {
        let n = self.node(i);
        if n.is_planar() || n.is_leaf() {
            return; // one plane sees nothing of itself
        }
        let [a, b] = n.children;
        if self.leaves(i) > SERIAL_LEAVES {
            let ((mut x, mut y), mut z) = rayon::join(
                || {
                    rayon::join(
                        || self.collect(|o| self.within(a, o)),
                        || self.collect(|o| self.within(b, o)),
                    )
                },
                || self.collect(|o| self.pair(a, b, o)),
            );
            out.append(&mut x);
            out.append(&mut y);
            out.append(&mut z);
        } else {
            self.within(a, out);
            self.within(b, out);
            self.pair(a, b, out);
        }
    }

    fn collect(&self, f: impl FnOnce(&mut Vec<Link>)) -> Vec<Link> {
        let mut v = Vec::new();
        f(&mut v);
        v
    }

    /// The links of the next pass from those of the last: a link that still meets the
    /// oracle (with this pass's threshold and radiosity) is kept as it is, rays and all; the
    /// others are refined from their two nodes down.
    pub fn refine_links(&self, links: &[Link]) -> Vec<Link> {
        links
            .par_chunks(1024)
            .map(|chunk| {
                let mut out = Vec::new();
                for l in chunk {
                    match l.kernel {
                        Kernel::Near(_) => {
                            if self.estimate(l.p, l.q).power <= self.epsilon {
                                self.push(&mut out, *l);
                            } else {
                                self.pair(l.p, l.q, &mut out)
                            }
                        }
                        // Two elements with the closed-form factor: nothing finer exists.
                        Kernel::Form(_) => self.push(&mut out, *l),
                        Kernel::Point(_) => {
                            if self.estimate(l.p, l.q).keeps(l.vis as f64, self) {
                                self.push(&mut out, *l);
                            } else {
                                self.pair(l.p, l.q, &mut out)
                            }
                        }
                    }
                }
                out
            })
            .reduce(Vec::new, |mut a, mut b| {
                a.append(&mut b);
                a
            })
    }

    /// The oracle's figures for a pair.
    fn estimate(&self, p: u32, q: u32) -> Estimate {
        let (np, nq) = (self.node(p), self.node(q));
        let d = nq.centroid - np.centroid;
        let r = d.length().max(f64::MIN_POSITIVE);
        let apart = r > np.radius + nq.radius;
        let spread = (np.radius + nq.radius) / r;
        let cos = |n: &Node, dir: f64| {
            if n.is_planar() {
                (dir / r + spread).clamp(0.0, 1.0)
            } else {
                1.0
            }
        };
        let (cp, cq) = (cos(np, np.normal.dot(d)), cos(nq, -nq.normal.dot(d)));
        let k = 1.0 / (PI * r * r);
        let factor = (np.area * cp).max(nq.area * cq) * k;
        let g = (np.area * cp * nq.area * cq * k).min(np.area.min(nq.area));
        let power = g * (self.b_est[p as usize] * nq.rho).max(self.b_est[q as usize] * np.rho);
        let mut rel = (spread * spread).min(1.0);
        if !(np.is_planar() && nq.is_planar()) {
            rel = rel.max(CLUSTER_ERROR);
        }
        Estimate {
            apart,
            factor,
            power,
            error: power * rel,
            refinable: !(np.is_leaf() && nq.is_leaf()),
        }
    }

    /// The links between two disjoint nodes.
    fn pair(&self, p: u32, q: u32, out: &mut Vec<Link>) {
        if self.overflow.load(Ordering::Relaxed) {
            return;
        }
        let (np, nq) = (self.node(p), self.node(q));
        if np.is_planar() && nq.is_planar() && np.occluder == nq.occluder {
            return;
        }
        let d = nq.centroid - np.centroid;
        // Cull pairs where one planar node faces away from all of the other.
        if np.is_planar() && np.normal.dot(d) + nq.radius <= 0.0 {
            return;
        }
        if nq.is_planar() && -nq.normal.dot(d) + np.radius <= 0.0 {
            return;
        }
        let e = self.estimate(p, q);
        let r2 = d.length_squared();
        if e.fits(self) {
            let s = self.visibility(p, q);
            if e.keeps(s.v, self) {
                // Kept even when nothing is seen: a later pass may refine it.
                let kernel = Kernel::Point(s.inv_r2 as f32);
                self.push(
                    out,
                    Link {
                        p,
                        q,
                        kernel,
                        vis: s.v as f32,
                    },
                );
                return;
            }
        } else if e.power <= self.epsilon {
            // Too little light to matter, however rough the kernel: near pairs of small
            // pieces (tessellated furniture) stop here instead of at their elements.
            let v = self.visibility(p, q).v;
            let soft = r2 + (np.area + nq.area) / PI;
            let kernel = Kernel::Near((v / soft) as f32);
            self.push(
                out,
                Link {
                    p,
                    q,
                    kernel,
                    vis: v as f32,
                },
            );
            return;
        }
        if np.is_leaf() && nq.is_leaf() {
            self.element_link(p, q, out);
            return;
        }
        // Split the larger (a leaf cannot be split).
        let split_p = !np.is_leaf() && (nq.is_leaf() || np.radius >= nq.radius);
        let big = self.leaves(p) * self.leaves(q) > SERIAL_LEAVES * SERIAL_LEAVES;
        let (c, other) = if split_p {
            (np.children, q)
        } else {
            (nq.children, p)
        };
        let (a, b) = (c[0], c[1]);
        if big {
            let (mut x, mut y) = rayon::join(
                || self.collect(|o| self.pair(a, other, o)),
                || self.collect(|o| self.pair(b, other, o)),
            );
            out.append(&mut x);
            out.append(&mut y);
        } else {
            self.pair(a, other, out);
            self.pair(b, other, out);
        }
    }

    /// Two elements the oracle would split further: the closed-form factor of the two polygons
    /// ([`analytic::polygon_to_polygon`]: cubature apart, the contour integral when touching,
    /// where the kernel is singular along a shared edge) times the visible fraction.
    fn element_link(&self, p: u32, q: u32, out: &mut Vec<Link>) {
        let (np, nq) = (self.node(p), self.node(q));
        let (pp, pq) = (
            self.mesh.polygon(ElementId(np.element)),
            self.mesh.polygon(ElementId(nq.element)),
        );
        let g = analytic::polygon_to_polygon(pp.vertices(), pq.vertices());
        if g > 0.0 {
            let v = self.visibility(p, q).v;
            if v > 0.0 {
                let kernel = Kernel::Form((g * v) as f32);
                self.push(
                    out,
                    Link {
                        p,
                        q,
                        kernel,
                        vis: v as f32,
                    },
                );
            }
        }
    }

    fn push(&self, out: &mut Vec<Link>, link: Link) {
        if self.count.fetch_add(1, Ordering::Relaxed) >= self.max_links {
            self.overflow.store(true, Ordering::Relaxed);
            return;
        }
        out.push(link);
    }

    /// Fraction of `rays` segments between area-sampled points of `p` and `q` that nothing
    /// blocks (stratified in the element choice on both sides).
    fn visibility(&self, p: u32, q: u32) -> Sampled {
        let (np, nq) = (self.node(p), self.node(q));
        let mut rng = Rng::new(mix64(((p as u64) << 32 | q as u64) ^ mix64(self.seed)));
        let n = self.rays.max(1);
        let (mut seen, mut inv_r2) = (0usize, 0.0);
        for k in 0..n {
            let (x, ox) = self.sample(np, (k as f64 + rng.next_f64()) / n as f64, &mut rng);
            let (y, oy) = self.sample(nq, (k as f64 + rng.next_f64()) / n as f64, &mut rng);
            let d = y - x;
            let r2 = d.length_squared();
            if r2 <= 0.0 || self.occ.vis.occluded(&Ray::segment(x, y), [ox, oy]) {
                continue;
            }
            seen += 1;
            inv_r2 += 1.0 / r2;
        }
        self.rays_cast.fetch_add(n as u64, Ordering::Relaxed);
        let n = n as f64;
        Sampled {
            v: seen as f64 / n,
            inv_r2: inv_r2 / n,
        }
    }

    /// A point of `node` (area fraction `u` picks the element) and its occluder id.
    fn sample(&self, node: &Node, u: f64, rng: &mut Rng) -> (glam::DVec3, u32) {
        let e = if node.element != NONE {
            node.element
        } else {
            self.tree.element_at(node, u)
        };
        let poly = self.mesh.polygon(ElementId(e));
        let x = point_on_polygon(poly.vertices(), rng.next_f64(), rng.next_f64());
        (x, self.mesh.occluder(ElementId(e)))
    }
}
