//! Sweeps over the links: gather, push, pull (Jacobi on the hierarchy).
//!
//! - *Pull* (children before parents): a planar node's radiosity is the area mean of its
//!   children's; a cluster's radiant intensity `I(w) = sum_s B_s A_s max(0, n_s . w) / pi` is
//!   the sum of its children's (a planar child adds its cosine lobe, [`super::sh`]).
//! - *Gather* (receivers in parallel, each summing its own sources, [`Plan`]): a link between
//!   `p` and `q` with kernel `V / r^2` and `d` the unit vector from `p`'s centroid to `q`'s
//!   adds `I_p(d) V / r^2 max(0, -n_q . d)` to a planar `q`'s irradiance, or that lobe to a
//!   cluster `q`'s incident harmonics, and the same the other way; an element link with
//!   `G = A_p F_pq` adds `G / A_q B_p` and `G / A_p B_q`.
//! - *Push* (parents before children): a cluster's incident harmonics pass to child clusters and
//!   are evaluated at each planar child's normal; a planar node's irradiance passes down whole;
//!   each element ends with `H` (scaled where its factors sum to more than 1, [`Plan::scale`])
//!   and `B = E + rho H`.

use super::link::{Kernel, Link};
use super::sh::{self, Sh};
use super::tree::{Node, Tree};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::progress::Progress;
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::PI;

/// The solver's arrays.
pub struct State {
    /// Per element, emitted radiosity.
    pub emission: Vec<DVec3>,
    /// Per element, reflectance.
    pub rho: Vec<DVec3>,
    /// Per element, the current radiosity.
    pub b_leaf: Vec<DVec3>,
    /// Per element, the irradiance of the last sweep.
    pub h_leaf: Vec<DVec3>,
    area: Vec<f64>,
}

/// What sources send: per node the area-mean radiosity, per cluster the intensity.
struct Field {
    b: Vec<DVec3>,
    sh: Vec<Sh>,
}

/// What receivers gathered: per node irradiance, per cluster incident harmonics.
struct Gathered {
    h: Vec<DVec3>,
    sh: Vec<Sh>,
}

/// The links of a pass by receiver (both directions of each link), so each receiver sums its
/// own transfers: parallel without locks and the same sums, in the same order, on any number
/// of threads.
pub struct Plan {
    /// `entries[offsets[i]..offsets[i + 1]]` are node `i`'s sources.
    offsets: Vec<u32>,
    entries: Vec<Entry>,
    /// The node of each cluster.
    cluster_node: Vec<u32>,
    /// Per element, `min(1, CONTRACTION / (rho S))` with `rho` its largest reflectance
    /// channel and `S` the sum of its factors through the links (the irradiance a radiosity
    /// of 1 everywhere gives it): the approximate kernels (point, near, harmonics) scatter
    /// about the true sums and can exceed 1 where many near sources meet, which with a
    /// reflectance near 1 would let light grow without bound.
    pub scale: Vec<f64>,
    /// The largest such sum before scaling.
    pub max_factor_sum: f64,
    /// Elements whose factors were scaled.
    pub scaled_elements: usize,
}

/// Largest `rho S` an element keeps (see [`Plan::scale`]).
pub const CONTRACTION: f64 = 0.98;

/// One directed transfer: the source (top bit set for an element link) and its kernel
/// (`V / r^2`, or `G / A_receiver` for an element link).
#[derive(Clone, Copy)]
struct Entry {
    src: u32,
    k: f32,
}

const ELEMENT: u32 = 1 << 31;

/// Bytes of one directed transfer in a [`Plan`].
pub const ENTRY_BYTES: usize = std::mem::size_of::<Entry>();

impl Plan {
    /// The plan of `links` over `tree`.
    pub fn new(tree: &Tree, links: &[Link], rho_max: &[f64]) -> Plan {
        let n = tree.nodes.len();
        let mut offsets = vec![0u32; n + 1];
        for l in links {
            offsets[l.p as usize + 1] += 1;
            offsets[l.q as usize + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut entries = vec![Entry { src: 0, k: 0.0 }; 2 * links.len()];
        let mut put = |rcv: u32, e: Entry| {
            let at = &mut fill[rcv as usize];
            entries[*at as usize] = e;
            *at += 1;
        };
        for l in links {
            let (np, nq) = (&tree.nodes[l.p as usize], &tree.nodes[l.q as usize]);
            match l.kernel {
                Kernel::Form(g) => {
                    let g = g as f64;
                    let over = |a: f64| if a > 0.0 { (g / a) as f32 } else { 0.0 };
                    put(
                        l.q,
                        Entry {
                            src: l.p | ELEMENT,
                            k: over(nq.area),
                        },
                    );
                    put(
                        l.p,
                        Entry {
                            src: l.q | ELEMENT,
                            k: over(np.area),
                        },
                    );
                }
                Kernel::Point(k) | Kernel::Near(k) => {
                    if k > 0.0 {
                        put(l.q, Entry { src: l.p, k });
                        put(l.p, Entry { src: l.q, k });
                    }
                }
            }
        }
        let mut cluster_node = vec![0u32; tree.clusters];
        for (i, node) in tree.nodes.iter().enumerate() {
            if !node.is_planar() {
                cluster_node[node.cluster as usize] = i as u32;
            }
        }
        let mut plan = Plan {
            offsets,
            entries,
            cluster_node,
            scale: Vec::new(),
            max_factor_sum: 0.0,
            scaled_elements: 0,
        };
        let ones = vec![DVec3::ONE; tree.order.len()];
        let g = gather(tree, &plan, &pull(tree, &ones));
        let mut sums = vec![DVec3::ZERO; ones.len()];
        push(tree, &g, &mut sums);
        // Scale only what could stop the sweeps from contracting: rho S above CONTRACTION.
        // (Clipping every sum above 1 biases the solution low: the sums scatter about 1.)
        plan.scale = sums
            .iter()
            .zip(rho_max)
            .map(|(s, &r)| {
                let rs = r * s.x;
                if rs > CONTRACTION {
                    CONTRACTION / rs
                } else {
                    1.0
                }
            })
            .collect();
        plan.max_factor_sum = sums.iter().map(|s| s.x).fold(0.0, f64::max);
        plan.scaled_elements = plan.scale.iter().filter(|s| **s < 1.0).count();
        plan
    }

    fn sources(&self, i: usize) -> &[Entry] {
        &self.entries[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
}

impl State {
    /// Starts at `b = E`, with the mesh's emitted radiosity and reflectance per element.
    pub fn new(mesh: &Mesh, emission: Vec<DVec3>, rho: Vec<DVec3>) -> Self {
        State {
            b_leaf: emission.clone(),
            emission,
            rho,
            h_leaf: vec![DVec3::ZERO; mesh.len()],
            area: mesh.area.clone(),
        }
    }

    /// Sweeps until the relative change of the power norm is at most `tol` (or `max`
    /// sweeps); returns the sweeps run and whether `tol` was reached.
    pub fn iterate(
        &mut self,
        tree: &Tree,
        plan: &Plan,
        tol: f64,
        max: usize,
        progress: &dyn Progress,
    ) -> Result<(usize, bool)> {
        for k in 1..=max {
            crate::progress::check(progress)?;
            let field = pull(tree, &self.b_leaf);
            let g = gather(tree, plan, &field);
            push(tree, &g, &mut self.h_leaf);
            self.h_leaf
                .iter_mut()
                .zip(&plan.scale)
                .for_each(|(h, s)| *h *= *s);
            let (mut change, mut norm) = (0.0, 0.0);
            for e in 0..self.b_leaf.len() {
                let b = self.emission[e] + self.rho[e] * self.h_leaf[e];
                change += self.area[e] * crate::solve::l1(b - self.b_leaf[e]);
                norm += self.area[e] * crate::solve::l1(b);
                self.b_leaf[e] = b;
            }
            if !(change.is_finite() && norm.is_finite()) {
                return Err(Error::InvalidArgument(
                    "hierarchical: the radiosity became non-finite".into(),
                ));
            }
            if change <= tol * norm {
                return Ok((k, true));
            }
        }
        Ok((max, false))
    }

    /// Area-mean radiosity of every node of the current solution.
    pub fn node_radiosity(&self, tree: &Tree) -> Vec<DVec3> {
        pull(tree, &self.b_leaf).b
    }

    /// Per element, the last sweep's irradiance minus the part one gather of the emission
    /// alone gives (clamped at 0): the indirect light.
    pub fn indirect(&self, tree: &Tree, plan: &Plan) -> Vec<DVec3> {
        let field = pull(tree, &self.emission);
        let g = gather(tree, plan, &field);
        let mut direct = vec![DVec3::ZERO; self.h_leaf.len()];
        push(tree, &g, &mut direct);
        self.h_leaf
            .iter()
            .zip(&direct)
            .zip(&plan.scale)
            .map(|((h, d), s)| (*h - *d * *s).max(DVec3::ZERO))
            .collect()
    }
}

fn pull(tree: &Tree, b_leaf: &[DVec3]) -> Field {
    let mut b = vec![DVec3::ZERO; tree.nodes.len()];
    let mut shs = vec![sh::ZERO; tree.clusters];
    for (i, n) in tree.nodes.iter().enumerate() {
        if n.is_leaf() {
            b[i] = b_leaf[n.element as usize];
            continue;
        }
        let [l, r] = n.children;
        let (nl, nr) = (&tree.nodes[l as usize], &tree.nodes[r as usize]);
        b[i] = if n.area > 0.0 {
            (nl.area * b[l as usize] + nr.area * b[r as usize]) / n.area
        } else {
            DVec3::ZERO
        };
        if !n.is_planar() {
            let mut acc = sh::ZERO;
            for (c, nc) in [(l, nl), (r, nr)] {
                if nc.is_planar() {
                    sh::add_lobe(&mut acc, nc.normal, b[c as usize] * (nc.area / PI));
                } else {
                    sh::add(&mut acc, &shs[nc.cluster as usize]);
                }
            }
            shs[n.cluster as usize] = acc;
        }
    }
    Field { b, sh: shs }
}

/// Radiant intensity of node `i` toward the unit direction `d`.
#[inline]
fn intensity(n: &Node, i: u32, f: &Field, d: DVec3) -> DVec3 {
    if n.is_planar() {
        f.b[i as usize] * (n.area * n.normal.dot(d).max(0.0) / PI)
    } else {
        sh::eval(&f.sh[n.cluster as usize], d)
    }
}

fn gather(tree: &Tree, plan: &Plan, f: &Field) -> Gathered {
    // What node `i` receives, as an irradiance (planar) or as incident lobes (cluster).
    let receive = |i: usize, mut lobe: Option<&mut Sh>| -> DVec3 {
        let n = &tree.nodes[i];
        let mut h = DVec3::ZERO;
        for e in plan.sources(i) {
            let s = e.src & !ELEMENT;
            if e.src & ELEMENT != 0 {
                h += f.b[s as usize] * e.k as f64;
                continue;
            }
            let ns = &tree.nodes[s as usize];
            let d = n.centroid - ns.centroid;
            let r = d.length();
            if r <= 0.0 {
                // Only a near link can join two nodes with one centroid (no direction for
                // its cosines): dropped, as a transfer below the threshold.
                continue;
            }
            let d = d / r;
            let w = intensity(ns, s, f, d) * e.k as f64;
            match lobe.as_deref_mut() {
                Some(sh) => sh::add_lobe(sh, -d, w),
                None => h += w * (-n.normal.dot(d)).max(0.0),
            }
        }
        h
    };
    let mut h = vec![DVec3::ZERO; tree.nodes.len()];
    h.par_iter_mut().enumerate().for_each(|(i, h)| {
        if tree.nodes[i].is_planar() {
            *h = receive(i, None);
        }
    });
    let mut shs = vec![sh::ZERO; tree.clusters];
    shs.par_iter_mut()
        .zip(&plan.cluster_node)
        .for_each(|(s, &i)| {
            receive(i as usize, Some(s));
        });
    Gathered { h, sh: shs }
}

fn push(tree: &Tree, g: &Gathered, h_leaf: &mut [DVec3]) {
    let mut down = vec![DVec3::ZERO; tree.nodes.len()];
    let mut down_sh = vec![sh::ZERO; tree.clusters];
    for i in (0..tree.nodes.len()).rev() {
        let n = &tree.nodes[i];
        if n.is_planar() {
            let h = down[i] + g.h[i];
            if n.is_leaf() {
                h_leaf[n.element as usize] = h;
            } else {
                for c in n.children {
                    down[c as usize] = h;
                }
            }
        } else {
            let mut s = down_sh[n.cluster as usize];
            sh::add(&mut s, &g.sh[n.cluster as usize]);
            for c in n.children {
                let nc = &tree.nodes[c as usize];
                if nc.is_planar() {
                    down[c as usize] = sh::eval(&s, nc.normal);
                } else {
                    down_sh[nc.cluster as usize] = s;
                }
            }
        }
    }
}
