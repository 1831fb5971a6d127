//! The conservative convex-region query over the BVH (shaft culling and the exact method's
//! blocker lists), in f64 on the input triangles.

use super::Bvh;
use crate::visibility::NO_ID;
use glam::{DVec3, DVec4, Vec3};

impl Bvh {
    /// Calls `visit(build_index)` for every kept triangle not ignored and not entirely outside one
    /// plane, until `visit` returns `true` (stop). Returns whether it stopped.
    pub fn convex(
        &self,
        planes: &[DVec4],
        ignore: [u32; 2],
        mut visit: impl FnMut(u32) -> bool,
    ) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let outside_box = |lo: DVec3, hi: DVec3| {
            planes.iter().any(|pl| {
                let n = pl.truncate();
                let x = DVec3::select(n.cmpge(DVec3::ZERO), hi, lo);
                n.dot(x) + pl.w < 0.0
            })
        };
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(ni) = stack.pop() {
            let node = &self.nodes[ni as usize];
            for ch in 0..8 {
                let (lo, hi) = node.bounds(ch);
                let (lo, hi) = (Vec3::from(lo).as_dvec3(), Vec3::from(hi).as_dvec3());
                // Empty slots (lo > hi) and boxes entirely outside one plane.
                if lo.cmpgt(hi).any() || outside_box(lo, hi) {
                    continue;
                }
                if node.imask >> ch & 1 == 1 {
                    stack.push(node.child[ch]);
                    continue;
                }
                let mut bits = node.child[ch];
                while bits != 0 {
                    let prim = (node.base + bits.trailing_zeros()) as usize;
                    bits &= bits - 1;
                    let id = self.id(prim as u32);
                    if (id == ignore[0] || id == ignore[1]) && id != NO_ID {
                        continue;
                    }
                    let k = self.orig(prim as u32);
                    if !triangle_outside(&self.tris64[k as usize], planes) && visit(k) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Whether all three vertices are strictly outside one plane (`n.x + d < 0`).
#[inline]
pub(crate) fn triangle_outside(t: &[DVec3; 3], planes: &[DVec4]) -> bool {
    planes.iter().any(|pl| {
        let n = pl.truncate();
        t.iter().all(|v| n.dot(*v) + pl.w < 0.0)
    })
}
