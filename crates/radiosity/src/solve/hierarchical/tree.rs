//! The hierarchy the links are made on: a binary tree whose leaves are the mesh's elements.
//! Below each surface, *planar* nodes split its elements in two by the median of their
//! centroids along the longest axis of their bounds (every planar node lies in one plane, has
//! one normal and one reflectance); above the surfaces, *clusters* split the surfaces the
//! same way (by the centroids of the surfaces), so a cluster is a compact group of surfaces of
//! any orientation (Smits, Arvo & Greenberg 1994; Sillion 1995). Depth O(log n), 2n - 1 nodes.
//!
//! A depth-first build gives every node a contiguous range of [`Tree::order`] (its elements),
//! with area prefix sums for sampling points by area.

use crate::ids::{ElementId, SurfaceId};
use crate::mesh::Mesh;
use glam::DVec3;

/// No node / element / cluster slot.
pub const NONE: u32 = u32::MAX;

/// One node of the hierarchy.
#[derive(Clone, Debug)]
pub struct Node {
    /// Area-weighted centroid.
    pub centroid: DVec3,
    /// Unit normal of a planar node; zero for a cluster.
    pub normal: DVec3,
    /// Total area.
    pub area: f64,
    /// Radius of a sphere about the centroid that holds the node.
    pub radius: f64,
    /// The two children, or `[NONE, NONE]` for a leaf.
    pub children: [u32; 2],
    /// Its elements: `order[lo..hi]`.
    pub lo: u32,
    /// End of the range.
    pub hi: u32,
    /// Occluder id (surface, shared by two-sided twins) of a planar node; `NONE` for clusters.
    pub occluder: u32,
    /// The element of a leaf, else `NONE`.
    pub element: u32,
    /// Index into the per-cluster arrays, `NONE` for planar nodes.
    pub cluster: u32,
    /// Area-mean emitted radiosity, largest channel.
    pub emission: f64,
    /// Area-mean reflectance, largest channel.
    pub rho: f64,
}

impl Node {
    /// Whether the node has no children.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.children[0] == NONE
    }

    /// Whether the node is planar (one surface).
    #[inline]
    pub fn is_planar(&self) -> bool {
        self.cluster == NONE
    }
}

/// The hierarchy over one mesh.
pub struct Tree {
    /// Nodes; children come before their parents, the root is last.
    pub nodes: Vec<Node>,
    /// The root.
    pub root: u32,
    /// Elements in depth-first order.
    pub order: Vec<u32>,
    /// `cum[k]` = area of `order[..k]` (length `n + 1`).
    pub cum: Vec<f64>,
    /// Number of clusters.
    pub clusters: usize,
}

struct Builder<'a> {
    mesh: &'a Mesh,
    rho: Vec<f64>,
    emission: Vec<f64>,
    nodes: Vec<Node>,
    order: Vec<u32>,
    clusters: usize,
}

impl Tree {
    /// Builds the hierarchy of `mesh` (at least one element).
    pub fn build(mesh: &Mesh) -> Tree {
        let mut b = Builder {
            mesh,
            rho: mesh.rho().iter().map(|r| r.max_element()).collect(),
            emission: mesh.emission().iter().map(|e| e.max_element()).collect(),
            nodes: Vec::with_capacity(2 * mesh.len()),
            order: Vec::with_capacity(mesh.len()),
            clusters: 0,
        };
        // Surfaces with elements, with their area-weighted centroids.
        let mut surfs: Vec<(u32, DVec3)> = mesh
            .surface_elements
            .iter()
            .enumerate()
            .filter(|(_, r)| !r.is_empty())
            .map(|(s, r)| {
                let (mut a, mut c) = (0.0, DVec3::ZERO);
                for e in r.clone() {
                    a += mesh.area[e as usize];
                    c += mesh.area[e as usize] * mesh.centroid[e as usize];
                }
                (s as u32, if a > 0.0 { c / a } else { c })
            })
            .collect();
        let root = b.clusters_over(&mut surfs);
        let mut cum = Vec::with_capacity(b.order.len() + 1);
        let mut acc = 0.0;
        cum.push(0.0);
        for &e in &b.order {
            acc += mesh.area[e as usize];
            cum.push(acc);
        }
        Tree {
            nodes: b.nodes,
            root,
            order: b.order,
            cum,
            clusters: b.clusters,
        }
    }

    /// The element of `node` at area fraction `u` in `[0, 1)` of it.
    pub fn element_at(&self, node: &Node, u: f64) -> u32 {
        let (lo, hi) = (node.lo as usize, node.hi as usize);
        let target = self.cum[lo] + u * (self.cum[hi] - self.cum[lo]);
        // First k in lo..hi with cum[k + 1] > target.
        let k = self.cum[lo + 1..=hi].partition_point(|&c| c <= target);
        self.order[(lo + k).min(hi - 1)]
    }
}

/// Index of the longest axis of the bounds of `pts`.
fn longest_axis(pts: impl Iterator<Item = DVec3>) -> usize {
    let (lo, hi) = pts.fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(p), hi.max(p)),
    );
    let e = hi - lo;
    if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    }
}

impl Builder<'_> {
    fn clusters_over(&mut self, surfs: &mut [(u32, DVec3)]) -> u32 {
        if surfs.len() == 1 {
            let s = surfs[0].0;
            let r = self.mesh.surface_elements[s as usize].clone();
            let mut els: Vec<(u32, DVec3)> =
                r.map(|e| (e, self.mesh.centroid[e as usize])).collect();
            return self.planar(&mut els, SurfaceId(s));
        }
        let axis = longest_axis(surfs.iter().map(|s| s.1));
        let mid = surfs.len() / 2;
        surfs.select_nth_unstable_by(mid, |a, b| a.1[axis].total_cmp(&b.1[axis]));
        let (a, b) = surfs.split_at_mut(mid);
        let l = self.clusters_over(a);
        let r = self.clusters_over(b);
        self.join(l, r, None)
    }

    fn planar(&mut self, els: &mut [(u32, DVec3)], s: SurfaceId) -> u32 {
        if els.len() == 1 {
            return self.leaf(els[0].0, s);
        }
        let axis = longest_axis(els.iter().map(|e| e.1));
        let mid = els.len() / 2;
        els.select_nth_unstable_by(mid, |a, b| a.1[axis].total_cmp(&b.1[axis]));
        let (a, b) = els.split_at_mut(mid);
        let l = self.planar(a, s);
        let r = self.planar(b, s);
        self.join(l, r, Some(s))
    }

    fn leaf(&mut self, e: u32, s: SurfaceId) -> u32 {
        let m = self.mesh;
        let c = m.centroid[e as usize];
        let poly = m.polygon(ElementId(e));
        let radius = poly
            .vertices()
            .iter()
            .map(|v| (*v - c).length())
            .fold(0.0, f64::max);
        let at = self.order.len() as u32;
        self.order.push(e);
        self.nodes.push(Node {
            centroid: c,
            normal: m.normal[e as usize],
            area: m.area[e as usize],
            radius,
            children: [NONE; 2],
            lo: at,
            hi: at + 1,
            occluder: m.surface_occluder(s),
            element: e,
            cluster: NONE,
            emission: self.emission[e as usize],
            rho: self.rho[e as usize],
        });
        self.nodes.len() as u32 - 1
    }

    fn join(&mut self, l: u32, r: u32, planar: Option<SurfaceId>) -> u32 {
        let (a, b) = (&self.nodes[l as usize], &self.nodes[r as usize]);
        let area = a.area + b.area;
        let centroid = if area > 0.0 {
            (a.area * a.centroid + b.area * b.centroid) / area
        } else {
            0.5 * (a.centroid + b.centroid)
        };
        let radius = ((a.centroid - centroid).length() + a.radius)
            .max((b.centroid - centroid).length() + b.radius);
        let mean = |x: f64, y: f64| {
            if area > 0.0 {
                (a.area * x + b.area * y) / area
            } else {
                0.5 * (x + y)
            }
        };
        let (normal, occluder, cluster) = match planar {
            Some(_) => (a.normal, a.occluder, NONE),
            None => {
                self.clusters += 1;
                (DVec3::ZERO, NONE, self.clusters as u32 - 1)
            }
        };
        let node = Node {
            centroid,
            normal,
            area,
            radius,
            children: [l, r],
            lo: a.lo.min(b.lo),
            hi: a.hi.max(b.hi),
            occluder,
            element: NONE,
            cluster,
            emission: mean(a.emission, b.emission),
            rho: mean(a.rho, b.rho),
        };
        self.nodes.push(node);
        self.nodes.len() as u32 - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshParams;

    #[test]
    fn every_node_covers_its_elements_and_holds_them_in_its_sphere() {
        let scene = crate::testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(300)).unwrap();
        let t = Tree::build(&mesh);
        assert_eq!(t.nodes.len(), 2 * mesh.len() - 1);
        let root = &t.nodes[t.root as usize];
        assert_eq!((root.lo, root.hi), (0, mesh.len() as u32));
        assert!((root.area - mesh.total_area()).abs() < 1e-9 * root.area);
        let mut seen = vec![false; mesh.len()];
        for &e in &t.order {
            assert!(!std::mem::replace(&mut seen[e as usize], true));
        }
        for n in &t.nodes {
            let els = &t.order[n.lo as usize..n.hi as usize];
            let a: f64 = els.iter().map(|&e| mesh.area[e as usize]).sum();
            assert!((a - n.area).abs() <= 1e-9 * a);
            for &e in els {
                for v in mesh.polygon(ElementId(e)).vertices() {
                    assert!((*v - n.centroid).length() <= n.radius * (1.0 + 1e-9) + 1e-9);
                }
                if n.is_planar() {
                    assert_eq!(mesh.occluder(ElementId(e)), n.occluder);
                }
            }
            if !n.is_leaf() {
                let [l, r] = n.children;
                assert_eq!(t.nodes[l as usize].hi, t.nodes[r as usize].lo);
            }
        }
        // Sampling by area: fractions land in the right element.
        let e = t.element_at(root, 0.0);
        assert_eq!(e, t.order[0]);
        let last = t.element_at(root, 1.0 - 1e-12);
        assert_eq!(last, *t.order.last().unwrap());
    }
}
