//! Light tree: picks one emitting surface at a shading point with probability roughly
//! proportional to what it contributes there, in O(log n) per pick.
//!
//! Method (Conty Estevez & Kulla 2018, "Importance sampling of many lights with adaptive tree
//! splitting", without the splitting): a binary tree over the emitting surfaces, split at the
//! median of their centroids along the longest axis. Each node keeps the bounding box of its
//! emitters, their total power `sum A_k mean(E_k)` and a cone bounding their normals (axis `a`,
//! half-angle `theta_o`; emitters are one-sided cosine emitters, so light leaves within
//! `theta_o + pi/2` of `a`). A pick walks from the root: at each node the two children get the
//! importance
//!
//! ```text
//! I = power * cos(max(0, theta_n - theta_b)) * cos(max(0, theta_a - theta_o - theta_b)) / max(d^2, r^2 / 4)
//! ```
//!
//! at the point `x` with normal `n` (`d`: distance to the box centre, `r`: its half diagonal,
//! `theta_b`: the angle the bounding sphere subtends, `theta_n` the angle between `n` and the
//! direction to the centre, `theta_a` between `a` and the direction from the centre to `x`;
//! a cosine factor is 0 when its angle is past `pi/2`), and one child is chosen in proportion;
//! the uniform number is rescaled at each level, so stratified numbers give stratified picks.
//! The probability of the emitter reached is the product of the choices: the estimate
//! `f_k / p_k` is unbiased for `sum_k f_k` as long as every emitter that can light `x` has
//! `p_k > 0`, which holds because each bound is conservative (the angles only ever shrink by the
//! sphere's angle, and `x` inside a bounding sphere gives both cosines 1).
//!
//! Why a tree and not a power CDF: a CDF over power ignores distance and orientation, so in a
//! room with 100 equal ceiling lights it picks the far ones as often as the one overhead; the
//! tree's bounds send most picks to the lights that matter at `x`, for the cost of a few node
//! tests. With one emitter the tree is a single leaf picked with probability 1.
//!
//! Cost: build O(n log^2 n) (sorting at every level), memory 2n nodes of 80 bytes; a pick visits
//! one node pair per level, O(log n). Limits: the importance is a heuristic (visibility is not
//! in it), so occluded lights still get picks.

use glam::DVec3;

/// One emitter as the tree sees it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LightBounds {
    /// Bounding box corners.
    pub lo: DVec3,
    pub hi: DVec3,
    /// Power used for the choice (area times mean emitted radiosity).
    pub power: f64,
    /// Unit normal.
    pub normal: DVec3,
}

const LEAF: u32 = u32::MAX;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    power: f64,
    /// Cone of normals: axis and cosine of its half-angle (-1: every direction).
    axis: DVec3,
    cos_o: f64,
    /// Children (both `LEAF` for a leaf).
    left: u32,
    right: u32,
    /// The emitter of a leaf.
    light: u32,
}

/// The light tree over a list of emitters (indices into that list).
#[derive(Clone, Debug, Default)]
pub struct LightTree {
    nodes: Vec<Node>,
}

impl LightTree {
    /// Builds over `lights` (emitters with zero power are never picked).
    pub(crate) fn build(lights: &[LightBounds]) -> LightTree {
        let mut idx: Vec<u32> = (0..lights.len() as u32)
            .filter(|&k| lights[k as usize].power > 0.0)
            .collect();
        let mut tree = LightTree {
            nodes: Vec::with_capacity(2 * idx.len()),
        };
        if !idx.is_empty() {
            tree.build_node(lights, &mut idx);
        }
        tree
    }

    fn build_node(&mut self, lights: &[LightBounds], idx: &mut [u32]) -> u32 {
        let me = self.nodes.len() as u32;
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        let (mut power, mut axis) = (0.0, DVec3::ZERO);
        for &k in idx.iter() {
            let l = &lights[k as usize];
            lo = lo.min(l.lo);
            hi = hi.max(l.hi);
            power += l.power;
            axis += l.power * l.normal;
        }
        let axis = axis.normalize_or_zero();
        let cos_o = if axis == DVec3::ZERO {
            -1.0
        } else {
            idx.iter()
                .map(|&k| axis.dot(lights[k as usize].normal))
                .fold(1.0f64, f64::min)
        };
        self.nodes.push(Node {
            lo,
            hi,
            power,
            axis,
            cos_o,
            left: LEAF,
            right: LEAF,
            light: idx[0],
        });
        if idx.len() > 1 {
            let (mut clo, mut chi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            for &k in idx.iter() {
                let c = 0.5 * (lights[k as usize].lo + lights[k as usize].hi);
                clo = clo.min(c);
                chi = chi.max(c);
            }
            let ext = chi - clo;
            let ax = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let key = |k: &u32| {
                let l = &lights[*k as usize];
                (l.lo[ax] + l.hi[ax], *k)
            };
            idx.sort_unstable_by(|a, b| {
                key(a)
                    .partial_cmp(&key(b))
                    .unwrap_or(std::cmp::Ordering::Equal)
            });
            let mid = idx.len() / 2;
            let (a, b) = idx.split_at_mut(mid);
            let left = self.build_node(lights, a);
            let right = self.build_node(lights, b);
            self.nodes[me as usize].left = left;
            self.nodes[me as usize].right = right;
        }
        me
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the tree holds no emitter.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Importance of node `i` at `x` with unit normal `n` (see the module header).
    fn importance(&self, i: u32, x: DVec3, n: DVec3) -> f64 {
        let nd = &self.nodes[i as usize];
        let c = 0.5 * (nd.lo + nd.hi);
        let r = 0.5 * (nd.hi - nd.lo).length();
        let d = c - x;
        let d2 = d.length_squared();
        let (cos_i, cos_e) = if d2 <= r * r {
            (1.0, 1.0)
        } else {
            let dist = d2.sqrt();
            let w = d / dist;
            // Half-angle of the bounding sphere seen from x, widened a little so that
            // rounding never excludes an emitter that touches the bounds.
            let theta_b = (r / dist).clamp(0.0, 1.0).asin() + 1e-6;
            let theta_n = n.dot(w).clamp(-1.0, 1.0).acos();
            let cos_i = (theta_n - theta_b).max(0.0).cos();
            let cos_e = if nd.cos_o <= -1.0 {
                1.0
            } else {
                let theta_a = nd.axis.dot(-w).clamp(-1.0, 1.0).acos();
                let theta_o = nd.cos_o.clamp(-1.0, 1.0).acos();
                (theta_a - theta_o - theta_b).max(0.0).cos()
            };
            (cos_i, cos_e)
        };
        if cos_i <= 0.0 || cos_e <= 0.0 {
            return 0.0;
        }
        nd.power * cos_i * cos_e / d2.max(0.25 * r * r).max(f64::MIN_POSITIVE)
    }

    /// Picks an emitter for the point `x` (unit normal `n`) from the uniform number `u` in
    /// [0, 1): its index in the build list and the probability of that pick; `None` when no
    /// emitter can light `x` (every bound is 0).
    pub fn sample(&self, x: DVec3, n: DVec3, mut u: f64) -> Option<(u32, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut i = 0u32;
        let mut p = 1.0;
        loop {
            let nd = &self.nodes[i as usize];
            if nd.left == LEAF {
                return Some((nd.light, p));
            }
            let wl = self.importance(nd.left, x, n);
            let wr = self.importance(nd.right, x, n);
            let sum = wl + wr;
            if sum.is_nan() || sum <= 0.0 {
                return None;
            }
            let pl = wl / sum;
            if u < pl {
                u /= pl;
                p *= pl;
                i = nd.left;
            } else {
                u = (u - pl) / (1.0 - pl);
                p *= 1.0 - pl;
                i = nd.right;
            }
            u = u.clamp(0.0, 1.0 - f64::EPSILON);
        }
    }

    /// The probability that [`Self::sample`] picks emitter `light` at `x` (normal `n`): the
    /// product of the choices on the path to its leaf (0 if it is not in the tree).
    pub fn pmf(&self, x: DVec3, n: DVec3, light: u32) -> f64 {
        fn walk(t: &LightTree, i: u32, x: DVec3, n: DVec3, light: u32, p: f64) -> f64 {
            let nd = &t.nodes[i as usize];
            if nd.left == LEAF {
                return if nd.light == light { p } else { 0.0 };
            }
            let wl = t.importance(nd.left, x, n);
            let wr = t.importance(nd.right, x, n);
            let sum = wl + wr;
            if sum.is_nan() || sum <= 0.0 {
                return 0.0;
            }
            walk(t, nd.left, x, n, light, p * wl / sum)
                + walk(t, nd.right, x, n, light, p * wr / sum)
        }
        if self.nodes.is_empty() {
            0.0
        } else {
            walk(self, 0, x, n, light, 1.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::analytic::point_to_polygon;
    use crate::sampling::Rng;

    /// `count` small square lights facing down at height 3, scattered over [0, 10]^2.
    fn lights(count: usize, seed: u64) -> Vec<Vec<DVec3>> {
        let mut rng = Rng::new(seed);
        (0..count)
            .map(|_| {
                let (cx, cy) = (10.0 * rng.next_f64(), 10.0 * rng.next_f64());
                let h = 0.05 + 0.2 * rng.next_f64();
                vec![
                    DVec3::new(cx - h, cy + h, 3.0),
                    DVec3::new(cx + h, cy + h, 3.0),
                    DVec3::new(cx + h, cy - h, 3.0),
                    DVec3::new(cx - h, cy - h, 3.0),
                ]
            })
            .collect()
    }

    fn bounds(polys: &[Vec<DVec3>], power: impl Fn(usize) -> f64) -> Vec<LightBounds> {
        polys
            .iter()
            .enumerate()
            .map(|(k, p)| LightBounds {
                lo: p
                    .iter()
                    .copied()
                    .fold(DVec3::splat(f64::INFINITY), DVec3::min),
                hi: p
                    .iter()
                    .copied()
                    .fold(DVec3::splat(f64::NEG_INFINITY), DVec3::max),
                power: power(k),
                normal: crate::geometry::normal(p),
            })
            .collect()
    }

    /// Every light that shines at a point has a pick probability > 0 (so the estimate
    /// `f_k / p_k` is unbiased), and the probabilities sum to at most 1. They may sum to less:
    /// a walk can end in a subtree whose bounds all miss the point (a dead end: the pick adds
    /// 0, which keeps the estimate unbiased but wastes the sample); that lost mass is measured
    /// here and bounded.
    #[test]
    fn pick_probabilities_cover_every_light_that_shines() {
        let polys = lights(37, 3);
        let tree = LightTree::build(&bounds(&polys, |k| 1.0 + (k % 5) as f64));
        assert_eq!(tree.len(), 2 * 37 - 1);
        let mut rng = Rng::new(9);
        let (mut lit, mut sum_total, mut min_total) = (0, 0.0, f64::INFINITY);
        for _ in 0..200 {
            // Points on the floor (facing up) and on walls (facing sideways), some above the
            // lights' plane.
            let x = DVec3::new(
                12.0 * rng.next_f64() - 1.0,
                12.0 * rng.next_f64() - 1.0,
                4.0 * rng.next_f64(),
            );
            let n = match (rng.next_f64() * 3.0) as u32 {
                0 => DVec3::Z,
                1 => DVec3::X,
                _ => DVec3::new(-0.3, 0.5, 0.8).normalize(),
            };
            let mut total = 0.0;
            let mut any = false;
            for (k, p) in polys.iter().enumerate() {
                let pk = tree.pmf(x, n, k as u32);
                total += pk;
                let f = point_to_polygon(x, n, p);
                if f > 0.0 {
                    any = true;
                    assert!(
                        pk > 0.0,
                        "light {k} lights {x} (F = {f}) but is never picked"
                    );
                }
            }
            assert!(total <= 1.0 + 1e-12, "{total}");
            if any {
                lit += 1;
                sum_total += total;
                min_total = min_total.min(total);
            }
        }
        // Measured: mean 0.949 over the lit points; the smallest, 0.036, at a point on a wall
        // just under the lights' plane, which sees a few of them at grazing angles.
        let mean = sum_total / lit as f64;
        assert!(mean > 0.9, "mean {mean}, smallest {min_total}");
    }

    #[test]
    fn sampled_picks_follow_the_pmf_and_the_estimate_is_unbiased() {
        let polys = lights(20, 5);
        let tree = LightTree::build(&bounds(&polys, |_| 1.0));
        let (x, n) = (DVec3::new(4.0, 6.0, 0.0), DVec3::Z);
        let want: f64 = polys.iter().map(|p| point_to_polygon(x, n, p)).sum();
        let m = 20_000;
        let mut counts = vec![0usize; polys.len()];
        let (mut mean, mut sq) = (0.0, 0.0);
        for j in 0..m {
            // Stratified numbers: the picks are stratified too.
            let u = (j as f64 + 0.5) / m as f64;
            let (k, p) = tree.sample(x, n, u).unwrap();
            assert!((p - tree.pmf(x, n, k)).abs() <= 1e-12 * p.max(1e-300));
            counts[k as usize] += 1;
            let est = point_to_polygon(x, n, &polys[k as usize]) / p;
            mean += est / m as f64;
            sq += est * est / m as f64;
        }
        for (k, &c) in counts.iter().enumerate() {
            let pk = tree.pmf(x, n, k as u32);
            assert!(
                (c as f64 / m as f64 - pk).abs() <= 1.0 / m as f64 + 1e-12,
                "light {k}: {c} picks, pmf {pk}"
            );
        }
        assert!((mean - want).abs() <= 1e-3 * want, "{mean} vs {want}");
        // Importance sampling pays: the tree's variance is well below uniform picking's.
        let var_tree = sq - mean * mean;
        let nl = polys.len() as f64;
        let var_uniform = polys
            .iter()
            .map(|p| (nl * point_to_polygon(x, n, p)).powi(2) / nl)
            .sum::<f64>()
            - want * want;
        assert!(var_tree < 0.5 * var_uniform, "{var_tree} vs {var_uniform}");
    }

    #[test]
    fn one_light_is_picked_with_probability_one_and_empty_trees_pick_nothing() {
        let polys = lights(1, 1);
        let tree = LightTree::build(&bounds(&polys, |_| 2.0));
        assert_eq!(
            tree.sample(DVec3::new(1.0, 1.0, 0.0), DVec3::Z, 0.7),
            Some((0, 1.0))
        );
        let none = LightTree::build(&bounds(&polys, |_| 0.0));
        assert!(none.is_empty());
        assert_eq!(none.sample(DVec3::ZERO, DVec3::Z, 0.3), None);
    }
}
