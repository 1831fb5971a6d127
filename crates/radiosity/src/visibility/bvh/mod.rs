//! The BVH behind [`super::Visibility`]: an 8-wide BVH built with obvhs (PLOC, Meister &
//! Bittner 2018, plus parallel reinsertion, Meister & Bittner 2017, collapsed to 8 wide by the
//! CWBVH cost model of Ylitie, Karras & Laine 2017), stored in our own node layout ([`Node`],
//! exact f32 child boxes, see `node.rs`) and traversed by our own loop.
//!
//! - Build: triangle boxes padded by `4e-6 x` the scene's coordinate scale, PLOC with search
//!   radius "medium", reinsertion ratio 0.25 (raised from 0.05: 5% fewer traversal
//!   instructions, Cornell shadow rays +9%, about +25% build time), up to 3 triangles per leaf;
//!   parallel where obvhs is. Each CWBVH node is stored again with its children's exact boxes
//!   (obvhs's `exact_node_aabbs` for internal children, the union of the padded triangle boxes
//!   for leaves); each node's leaf triangles are stored together in whole blocks of eight (see
//!   "Triangle test"), with their ids and build-input indices in lanes alongside.
//! - Node test: all 8 children at once, Ize's robust slab test ("Robust BVH Ray Traversal",
//!   JCGT 2013: `(plane - o) * inv`, the far distance scaled by `1 + 2 gamma(3)`, so it never
//!   culls a box the ray touches). With AVX2 + FMA (detected at run time; the `avx2,fma`
//!   wrappers pass `SIMD = true`) it is written in `std::arch` intrinsics (`node_test_avx2`),
//!   the same operations in the same order as the portable 8-lane loop (`node_test`), the
//!   fallback and the reference in a unit test; it also ORs the hit leaf children's triangle
//!   bits across lanes, without a branch per lane. Against the quantised CWBVH node it
//!   replaced (icosphere 82k triangles, 1M random rays, one thread, callgrind and best of 3
//!   alternating runs): any hit 797 -> 465 instructions a ray, 6.7 -> 8.9 Mrays/s; closest hit
//!   722 -> 638, 5.7 -> 5.9-6.5.
//! - Closest hit (`traverse_closest`): near-to-far. The node test also returns the 8 entry
//!   distances; the hit leaf triangles are tested at once, then the hit internal children
//!   (those entered beyond a hit just found dropped) are visited: one child directly, several
//!   sorted on (distance, node) keys packed in a u64, the nearest next and the others pushed
//!   far first, each culled on pop when a later hit lies in front of it. No id loads when
//!   nothing is ignored (in the any-hit loop too). Any hit (`traverse`): leaves first, then
//!   the internal children in slot order.
//! - Triangle test: watertight (see `tri.rs`), specialised on the ray's dominant axis. Each
//!   node's leaf triangles are stored in whole blocks of eight (structure of arrays, 1.25x the
//!   lanes of triangles on an icosphere), and a node's hit leaves are tested eight at a time in
//!   AVX2 (`intersect8_avx2`, bit for bit the scalar test). On one thread, 1M rays: Cornell
//!   shadow rays +27% occluded and +25% closest, Monte Carlo rays +16% / +8%, icosphere +5-10%
//!   (answers identical on those rays). Closest-hit ties (the same `t` to the bit, as on a
//!   shared edge) go to the lowest leaf-order triangle of a node's blocks, and in [`Flat`]
//!   scenes to the lowest of all: either triangle is a right answer.
//! - Prefetch: the four cache lines of every child pushed on the stack are asked for when it
//!   is pushed (the child visited next is loaded at once anyway).
//! - No allocation per ray: the traversal stack lives on the machine stack (32 entries, deeper
//!   trees spill to a `Vec` that only allocates when used).
//! - Triangles with a non-finite f32 coordinate are left out of the tree (never hit, never
//!   reported).

#[cfg(target_arch = "x86_64")]
use super::tri::intersect8_avx2;
use super::tri::{intersect_k, pack, PreparedRay, TriBlock};
use glam::{DVec3, DVec4, Vec3};
use obvhs::{
    aabb::Aabb,
    bvh2::reinsertion::ReinsertionOptimizer,
    cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh,
    ploc::{PlocBuilder, PlocSearchDistance, SortPrecision},
};
use rayon::prelude::*;

mod node;
use node::{node_test, Node, NodeHits};
#[cfg(target_arch = "x86_64")]
use node::{node_test_avx2, NodeRay};

/// `by_axis!(kz, K => expr)`: `expr` with the const `K` set to the ray's projection axis `kz`
/// (0, 1 or 2), so the traversals are compiled once per axis.
macro_rules! by_axis {
    ($kz:expr, $k:ident => $e:expr) => {
        match $kz {
            0 => {
                const $k: usize = 0;
                $e
            }
            1 => {
                const $k: usize = 1;
                $e
            }
            _ => {
                const $k: usize = 2;
                $e
            }
        }
    };
}

/// `1 + 2 gamma(3)` rounded up (Ize, "Robust BVH Ray Traversal", JCGT 2013).
const ROBUST: f32 = 1.0 + 4.0 * f32::EPSILON;

/// 8-wide BVH ([`Node`]s, exact f32 child boxes) with leaf-ordered triangles.
#[derive(Clone, Debug, Default)]
pub(crate) struct Bvh {
    nodes: Vec<Node>,
    /// Triangles in leaf order, eight to a block; each node's leaf triangles start a block
    /// (its [`Node::base`] is a multiple of 8), unused lanes are [`TriBlock::EMPTY`].
    blocks: Vec<TriBlock>,
    /// Ids in leaf order (`NO_ID` in unused lanes).
    ids: Vec<u32>,
    /// Leaf order -> build-input index (`u32::MAX` in unused lanes).
    orig: Vec<u32>,
    /// The input triangles (build-input order), for the exact convex-region test.
    tris64: Vec<[DVec3; 3]>,
    /// Whether the AVX2 + FMA code path is used.
    simd: bool,
    /// All triangles in dense blocks when there are at most [`FLAT_MAX`]: rays test them all
    /// and skip the tree.
    flat: Option<Flat>,
}

/// Scenes of at most this many triangles are traced without the tree ([`Flat`]). Measured on
/// one thread, 1M rays, flat against tree: the Cornell box's 38 surface triangles, shadow rays
/// occluded 11.9 vs 10.8 Mrays/s, closest 7.5 vs 7.1, Monte Carlo rays 19.7 vs 13.5 and 10.6
/// vs 9.4; icosphere, random rays (most miss, so the tree culls them at the root): 20
/// triangles 17.7 vs 15.9 and 14.5 vs 13.4, 80 triangles 9.4 vs 9.6 and 7.6 vs 8.5.
const FLAT_MAX: usize = 48;

/// Every triangle of a small scene, eight to a block, in leaf order.
#[derive(Clone, Debug, Default)]
struct Flat {
    blocks: Vec<TriBlock>,
    /// Lane -> leaf-order index (`u32::MAX` in unused lanes).
    prim: Vec<u32>,
    /// Lane -> id (`NO_ID` in unused lanes).
    ids: Vec<u32>,
    /// Per block, the lanes in use.
    active: Vec<u8>,
}

/// Closest-hit record in leaf order.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LeafHit {
    pub prim: u32,
    pub t: f32,
    pub u: f32,
    pub v: f32,
}

impl Bvh {
    /// Builds over `triangles` with `ids` (same length; a missing id reads as `u32::MAX`).
    pub fn build(triangles: &[[DVec3; 3]], ids: &[u32]) -> Bvh {
        let simd = detect_simd();
        let tris64 = triangles.to_vec();
        let packed: Vec<[f32; 9]> = triangles.par_iter().map(pack).collect();
        let keep: Vec<u32> = (0..packed.len() as u32)
            .filter(|&k| packed[k as usize].iter().all(|c| c.is_finite()))
            .collect();
        if keep.is_empty() {
            return Bvh {
                tris64,
                simd,
                ..Default::default()
            };
        }
        let mut scale = 0.0f32;
        for &k in &keep {
            for c in packed[k as usize] {
                scale = scale.max(c.abs());
            }
        }
        let pad = scale * 4e-6 + f32::MIN_POSITIVE;
        let aabbs: Vec<Aabb> = keep
            .par_iter()
            .map(|&k| {
                let t = &packed[k as usize];
                let a = glam::Vec3A::new(t[0], t[1], t[2]);
                let b = glam::Vec3A::new(t[3], t[4], t[5]);
                let c = glam::Vec3A::new(t[6], t[7], t[8]);
                Aabb::new(a.min(b).min(c) - pad, a.max(b).max(c) + pad)
            })
            .collect();
        let mut bvh2 = PlocBuilder::with_capacity(aabbs.len()).build(
            PlocSearchDistance::Medium,
            &aabbs,
            (0..aabbs.len() as u32).collect(),
            SortPrecision::U64,
            3,
        );
        ReinsertionOptimizer::default().run(&mut bvh2, 0.25, None);
        let cw = bvh2_to_cwbvh(&bvh2, 3, true, true);
        let exact = cw
            .exact_node_aabbs
            .as_ref()
            .expect("asked for the exact node boxes");
        // Each CWBVH node again with exact f32 child boxes (see `node.rs`), its leaf triangles
        // (offsets below 24) moved to whole blocks of their own.
        let mut nodes = vec![Node::EMPTY; cw.nodes.len()];
        let (mut blocks, mut leaf_ids, mut orig) = (Vec::new(), Vec::new(), Vec::new());
        for (cn, node) in cw.nodes.iter().zip(&mut nodes) {
            let old = cn.primitive_base_idx;
            let mut span = 0;
            for ch in 0..8 {
                if cn.is_child_empty(ch) {
                    continue;
                }
                if !cn.is_leaf(ch) {
                    let idx = cn.child_node_index(ch);
                    let b = &exact[idx as usize];
                    node.set(ch, b.min.to_array(), b.max.to_array(), idx);
                    node.imask |= 1 << ch;
                    continue;
                }
                let meta = cn.child_meta[ch] as u32;
                let (off, count) = (meta & 31, (meta >> 5).count_ones());
                let mut b = Aabb::INVALID;
                for k in off..off + count {
                    b = b.union(&aabbs[cw.primitive_indices[(old + k) as usize] as usize]);
                }
                node.set(ch, b.min.to_array(), b.max.to_array(), (meta >> 5) << off);
                span = span.max(off + count);
            }
            if span == 0 {
                continue;
            }
            node.base = (blocks.len() * 8) as u32;
            for k in 0..span.div_ceil(8) * 8 {
                if k % 8 == 0 {
                    blocks.push(TriBlock::EMPTY);
                }
                let (id, o) = match cw.primitive_indices.get((old + k) as usize) {
                    Some(&p) if k < span => {
                        let o = keep[p as usize];
                        let last = blocks.len() - 1;
                        blocks[last].set(k as usize % 8, &packed[o as usize]);
                        (ids.get(o as usize).copied().unwrap_or(u32::MAX), o)
                    }
                    _ => (super::NO_ID, u32::MAX),
                };
                leaf_ids.push(id);
                orig.push(o);
            }
        }
        let used: Vec<u32> = (0..orig.len() as u32)
            .filter(|&p| orig[p as usize] != u32::MAX)
            .collect();
        let flat = (used.len() <= FLAT_MAX).then(|| {
            let mut f = Flat::default();
            for (k, &p) in used.iter().enumerate() {
                if k % 8 == 0 {
                    f.blocks.push(TriBlock::EMPTY);
                    f.active.push(0);
                }
                let (b, j) = (k / 8, k % 8);
                f.blocks[b].set(j, &blocks[p as usize / 8].get(p as usize % 8));
                f.active[b] |= 1 << j;
                f.prim.push(p);
                f.ids.push(leaf_ids[p as usize]);
            }
            f.prim.resize(f.blocks.len() * 8, u32::MAX);
            f.ids.resize(f.blocks.len() * 8, super::NO_ID);
            f
        });
        Bvh {
            nodes,
            blocks,
            ids: leaf_ids,
            orig,
            tris64,
            simd,
            flat,
        }
    }

    /// Build-input index of leaf-order primitive `p`.
    #[inline]
    pub fn orig(&self, p: u32) -> u32 {
        self.orig[p as usize]
    }

    /// Id of leaf-order primitive `p`.
    #[inline]
    pub fn id(&self, p: u32) -> u32 {
        self.ids[p as usize]
    }

    // ---- ray queries -------------------------------------------------------------------------

    /// `SIMD`: use the AVX2 node test; only true inside the `avx2,fma` wrappers below.
    #[inline(always)]
    fn occluded_inline<const SIMD: bool>(&self, r: &PreparedRay, ignore: [u32; 2]) -> bool {
        match &self.flat {
            Some(f) => by_axis!(r.kz, K => self.flat_any::<K, SIMD>(f, r, ignore)),
            None if self.nodes.is_empty() => false,
            None => by_axis!(r.kz, K => self.traverse::<K, SIMD>(r, ignore)),
        }
    }

    /// `SIMD`: use the AVX2 node test; only true inside the `avx2,fma` wrappers below.
    #[inline(always)]
    fn closest_inline<const SIMD: bool>(&self, r: &PreparedRay, ignore: u32) -> Option<LeafHit> {
        match &self.flat {
            Some(f) => by_axis!(r.kz, K => self.flat_closest::<K, SIMD>(f, r, ignore)),
            None if self.nodes.is_empty() => None,
            None => by_axis!(r.kz, K => self.traverse_closest::<K, SIMD>(r, ignore)),
        }
    }

    /// The node test, in AVX2 when `SIMD`.
    #[inline(always)]
    fn test_node<const SIMD: bool>(
        node: &Node,
        r: &PreparedRay,
        #[cfg(target_arch = "x86_64")] nr: &NodeRay,
        tmax: f32,
    ) -> NodeHits {
        #[cfg(target_arch = "x86_64")]
        if SIMD {
            // SAFETY: `SIMD` is true only inside the `avx2,fma` wrappers, which run only when
            // AVX2 and FMA were detected at run time.
            #[allow(unsafe_code)]
            return unsafe { node_test_avx2(node, nr, tmax) };
        }
        node_test(node, r, tmax)
    }

    /// Closest hit along `r`, skipping triangles with id `ignore`: near-to-far order. At each
    /// node the hit leaf triangles are tested at once (shrinking `tmax`), then the hit internal
    /// children still in range are sorted on their entry distance; the nearest is visited next,
    /// the others are pushed far first with their entry distance and culled on pop when a hit
    /// found since lies in front of them.
    #[inline(always)]
    fn traverse_closest<const KZ: usize, const SIMD: bool>(
        &self,
        r: &PreparedRay,
        ignore: u32,
    ) -> Option<LeafHit> {
        #[cfg(target_arch = "x86_64")]
        let nr = NodeRay::new(r);
        let mut stack: Stack<u64> = Stack::new();
        let mut best_p = u32::MAX;
        let (mut best_u, mut best_v) = (0.0f32, 0.0f32);
        let mut tmax = r.tmax;
        let mut cur = 0u32;
        'nodes: loop {
            let node = &self.nodes[cur as usize];
            let h = Self::test_node::<SIMD>(
                node,
                r,
                #[cfg(target_arch = "x86_64")]
                &nr,
                tmax,
            );
            let mut inner = h.hits & node.imask;
            if h.tris != 0 {
                let best =
                    self.closest_in::<KZ, SIMD>(r, node.base, h.tris, [ignore, super::NO_ID], tmax);
                if let Some(b) = best {
                    (best_p, tmax, best_u, best_v) = (b.prim, b.t, b.u, b.v);
                    // Children entered beyond the new hit are dropped (the node test used the
                    // old `tmax`).
                    let cut = tmax * ROBUST;
                    let mut m = inner;
                    while m != 0 {
                        let i = m.trailing_zeros() as usize;
                        m &= m - 1;
                        if h.tn[i] > cut {
                            inner &= !(1 << i);
                        }
                    }
                }
            }
            if inner != 0 && inner & (inner - 1) == 0 {
                // One child: no sorting.
                cur = node.child[inner.trailing_zeros() as usize];
                continue;
            }
            if inner != 0 {
                // As (entry distance bits << 32 | node index), sorted descending (insertion
                // sort of 2-8 keys): distances are >= +0 and not NaN, so the u64 order is the
                // distance order.
                let mut keys = [0u64; 8];
                let mut k = 0usize;
                while inner != 0 {
                    let i = inner.trailing_zeros() as usize;
                    inner &= inner - 1;
                    let x = ((h.tn[i].to_bits() as u64) << 32) | node.child[i] as u64;
                    let mut b = k;
                    while b > 0 && keys[b - 1] < x {
                        keys[b] = keys[b - 1];
                        b -= 1;
                    }
                    keys[b] = x;
                    k += 1;
                }
                for &key in &keys[..k - 1] {
                    self.prefetch(key as u32);
                    stack.push(key);
                }
                cur = keys[k - 1] as u32;
                continue;
            }
            while let Some(key) = stack.pop() {
                if f32::from_bits((key >> 32) as u32) <= tmax * ROBUST {
                    cur = key as u32;
                    continue 'nodes;
                }
            }
            break;
        }
        (best_p != u32::MAX).then_some(LeafHit {
            prim: best_p,
            t: tmax,
            u: best_u,
            v: best_v,
        })
    }

    /// Asks for the four cache lines of node `idx` (a hint: reads nothing).
    #[inline(always)]
    fn prefetch(&self, idx: u32) {
        #[cfg(target_arch = "x86_64")]
        {
            let p = self.nodes.as_ptr().wrapping_add(idx as usize).cast::<i8>();
            for line in 0..4 {
                // SAFETY: a prefetch hint reads nothing and cannot fault.
                #[allow(unsafe_code)]
                unsafe {
                    use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
                    _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(64 * line));
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = idx;
    }

    /// Whether anything is hit along `r`, skipping triangles whose id is in `ignore`: at each
    /// node the hit leaf triangles first, then the hit internal children in slot order.
    #[inline(always)]
    fn traverse<const KZ: usize, const SIMD: bool>(
        &self,
        r: &PreparedRay,
        ignore: [u32; 2],
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        let nr = NodeRay::new(r);
        let mut stack: Stack<u32> = Stack::new();
        let tmax = r.tmax;
        let mut cur = 0u32;
        loop {
            let node = &self.nodes[cur as usize];
            let h = Self::test_node::<SIMD>(
                node,
                r,
                #[cfg(target_arch = "x86_64")]
                &nr,
                tmax,
            );
            if h.tris != 0 && self.any_in::<KZ, SIMD>(r, node.base, h.tris, ignore, tmax) {
                return true;
            }
            let mut inner = h.hits & node.imask;
            if inner != 0 {
                let first = inner.trailing_zeros() as usize;
                inner &= inner - 1;
                while inner != 0 {
                    let c = node.child[inner.trailing_zeros() as usize];
                    inner &= inner - 1;
                    self.prefetch(c);
                    stack.push(c);
                }
                cur = node.child[first];
                continue;
            }
            match stack.pop() {
                Some(c) => cur = c,
                None => return false,
            }
        }
    }

    /// The lanes of `ids` (8) whose id is in `ignore` (and not `NO_ID`). With nothing
    /// ignored, no id loads at all.
    #[inline(always)]
    fn ignored8<const SIMD: bool>(ids: &[u32], ignore: [u32; 2]) -> u32 {
        if ignore[0] == super::NO_ID && ignore[1] == super::NO_ID {
            return 0;
        }
        let ids = &ids[..8];
        #[cfg(target_arch = "x86_64")]
        if SIMD {
            // SAFETY: `SIMD` is true only inside the `avx2,fma` wrappers (AVX2 detected at run
            // time).
            #[allow(unsafe_code)]
            return unsafe { ignored8_avx2(ids.try_into().expect("8 ids"), ignore) };
        }
        let mut m = 0u32;
        for (j, &id) in ids.iter().enumerate() {
            m |= (((id == ignore[0] || id == ignore[1]) && id != super::NO_ID) as u32) << j;
        }
        m
    }

    /// The nearest hit in `(0, tmax)` among the `active` lanes of `b`, lowest lane on ties:
    /// `(lane, u, v)`, with `tmax` lowered to its parameter. With `SIMD`, eight at a time by
    /// [`intersect8_avx2`] (the same bits as the scalar test).
    #[inline(always)]
    fn closest_block<const KZ: usize, const SIMD: bool>(
        r: &PreparedRay,
        b: &TriBlock,
        mut active: u32,
        tmax: &mut f32,
    ) -> Option<(u32, f32, f32)> {
        let mut best = None;
        #[cfg(target_arch = "x86_64")]
        if SIMD {
            // SAFETY: `SIMD` is true only inside the `avx2,fma` wrappers, which run only when
            // AVX2 and FMA were detected at run time.
            #[allow(unsafe_code)]
            let h = unsafe { intersect8_avx2::<KZ>(r, b, active, *tmax) };
            let mut cand = h.hit | h.exact;
            while cand != 0 {
                let j = cand.trailing_zeros();
                cand &= cand - 1;
                let (t, u, v) = if h.exact >> j & 1 == 1 {
                    match intersect_k::<KZ>(r, &b.get(j as usize), *tmax) {
                        Some(x) => x,
                        None => continue,
                    }
                } else {
                    (h.t[j as usize], h.u[j as usize], h.v[j as usize])
                };
                if t < *tmax {
                    *tmax = t;
                    best = Some((j, u, v));
                }
            }
            return best;
        }
        while active != 0 {
            let j = active.trailing_zeros();
            active &= active - 1;
            if let Some((t, u, v)) = intersect_k::<KZ>(r, &b.get(j as usize), *tmax) {
                *tmax = t;
                best = Some((j, u, v));
            }
        }
        best
    }

    /// Whether any `active` lane of `b` is hit in `(0, tmax)`.
    #[inline(always)]
    fn any_block<const KZ: usize, const SIMD: bool>(
        r: &PreparedRay,
        b: &TriBlock,
        mut active: u32,
        tmax: f32,
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        if SIMD {
            // SAFETY: as in `closest_block`.
            #[allow(unsafe_code)]
            let h = unsafe { intersect8_avx2::<KZ>(r, b, active, tmax) };
            if h.hit != 0 {
                return true;
            }
            active = h.exact;
        }
        while active != 0 {
            let j = active.trailing_zeros();
            active &= active - 1;
            if intersect_k::<KZ>(r, &b.get(j as usize), tmax).is_some() {
                return true;
            }
        }
        false
    }

    /// The nearest hit in `(0, tmax)` among the triangles `base + k` for the bits `k` of `tris`
    /// (`base` a multiple of 8), ids in `ignore` skipped; ties go to the lowest index.
    #[inline(always)]
    fn closest_in<const KZ: usize, const SIMD: bool>(
        &self,
        r: &PreparedRay,
        base: u32,
        tris: u32,
        ignore: [u32; 2],
        mut tmax: f32,
    ) -> Option<LeafHit> {
        let mut best = None;
        for (blk, lanes) in node_blocks(base, tris) {
            let active = lanes & !Self::ignored8::<SIMD>(&self.ids[blk * 8..], ignore);
            if let Some((j, u, v)) =
                Self::closest_block::<KZ, SIMD>(r, &self.blocks[blk], active, &mut tmax)
            {
                best = Some(LeafHit {
                    prim: blk as u32 * 8 + j,
                    t: tmax,
                    u,
                    v,
                });
            }
        }
        best
    }

    /// Whether any of the triangles `base + k` for the bits `k` of `tris` (`base` a multiple of
    /// 8), ids in `ignore` skipped, is hit in `(0, tmax)`.
    #[inline(always)]
    fn any_in<const KZ: usize, const SIMD: bool>(
        &self,
        r: &PreparedRay,
        base: u32,
        tris: u32,
        ignore: [u32; 2],
        tmax: f32,
    ) -> bool {
        // A loop, not `any`: a closure would not inherit the caller's target features.
        for (blk, lanes) in node_blocks(base, tris) {
            let active = lanes & !Self::ignored8::<SIMD>(&self.ids[blk * 8..], ignore);
            if Self::any_block::<KZ, SIMD>(r, &self.blocks[blk], active, tmax) {
                return true;
            }
        }
        false
    }

    /// [`Bvh::closest_in`] over every triangle of a small scene ([`Flat`]), no tree. Written out
    /// beside `closest_in` (and `flat_any` beside `any_in`) on purpose: one shared walk over
    /// `(block, lanes)` pairs gave identical answers but measured slower (500k rays, one thread,
    /// paired medians of 6 alternating runs: icosphere any hit 0.89-0.95, Cornell and Monte
    /// Carlo rays 0.97-0.99).
    #[inline(always)]
    fn flat_closest<const KZ: usize, const SIMD: bool>(
        &self,
        f: &Flat,
        r: &PreparedRay,
        ignore: u32,
    ) -> Option<LeafHit> {
        let mut tmax = r.tmax;
        let mut best = None;
        for (k, b) in f.blocks.iter().enumerate() {
            let ids = &f.ids[k * 8..];
            let active = f.active[k] as u32 & !Self::ignored8::<SIMD>(ids, [ignore, super::NO_ID]);
            if let Some((j, u, v)) = Self::closest_block::<KZ, SIMD>(r, b, active, &mut tmax) {
                best = Some(LeafHit {
                    prim: f.prim[k * 8 + j as usize],
                    t: tmax,
                    u,
                    v,
                });
            }
        }
        best
    }

    /// [`Bvh::any_in`] over every triangle of a small scene ([`Flat`]), no tree.
    #[inline(always)]
    fn flat_any<const KZ: usize, const SIMD: bool>(
        &self,
        f: &Flat,
        r: &PreparedRay,
        ignore: [u32; 2],
    ) -> bool {
        for (k, b) in f.blocks.iter().enumerate() {
            let active = f.active[k] as u32 & !Self::ignored8::<SIMD>(&f.ids[k * 8..], ignore);
            if Self::any_block::<KZ, SIMD>(r, b, active, r.tmax) {
                return true;
            }
        }
        false
    }

    pub fn occluded(&self, r: &PreparedRay, ignore: [u32; 2]) -> bool {
        #[cfg(target_arch = "x86_64")]
        if self.simd {
            // SAFETY: `simd` is true only when AVX2 and FMA were detected at run time.
            #[allow(unsafe_code)]
            return unsafe { occluded_avx2(self, r, ignore) };
        }
        self.occluded_inline::<false>(r, ignore)
    }

    #[inline(always)]
    pub fn closest(&self, r: &PreparedRay, ignore: u32) -> Option<LeafHit> {
        #[cfg(target_arch = "x86_64")]
        if self.simd {
            // SAFETY: `simd` is true only when AVX2 and FMA were detected at run time.
            #[allow(unsafe_code)]
            return unsafe { closest_avx2(self, r, ignore) };
        }
        self.closest_inline::<false>(r, ignore)
    }

    /// Occlusion for a run of rays (one call per rayon task).
    pub fn occluded_chunk(&self, rays: &[super::Ray], ignore: &[[u32; 2]], out: &mut [bool]) {
        #[cfg(target_arch = "x86_64")]
        if self.simd {
            // SAFETY: `simd` is true only when AVX2 and FMA were detected at run time.
            #[allow(unsafe_code)]
            return unsafe { occluded_chunk_avx2(self, rays, ignore, out) };
        }
        occluded_chunk_inline::<false>(self, rays, ignore, out)
    }

    /// Closest hits for a run of rays (one call per rayon task).
    pub fn closest_chunk(&self, rays: &[super::Ray], ignore: &[u32], out: &mut [Option<LeafHit>]) {
        #[cfg(target_arch = "x86_64")]
        if self.simd {
            // SAFETY: `simd` is true only when AVX2 and FMA were detected at run time.
            #[allow(unsafe_code)]
            return unsafe { closest_chunk_avx2(self, rays, ignore, out) };
        }
        closest_chunk_inline::<false>(self, rays, ignore, out)
    }

    // ---- convex-region query -----------------------------------------------------------------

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
                    let id = self.ids[prim];
                    if (id == ignore[0] || id == ignore[1]) && id != super::NO_ID {
                        continue;
                    }
                    let k = self.orig[prim];
                    if !triangle_outside(&self.tris64[k as usize], planes) && visit(k) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// The blocks of a node's triangles `base + k` for the bits `k` of `tris` (`base` a multiple of
/// 8): `(block index, lanes)` for each block with a bit set.
#[inline(always)]
fn node_blocks(base: u32, mut tris: u32) -> impl Iterator<Item = (usize, u32)> {
    std::iter::from_fn(move || {
        if tris == 0 {
            return None;
        }
        let c = tris.trailing_zeros() / 8;
        let lanes = (tris >> (8 * c)) & 0xff;
        tris &= !(0xffu32 << (8 * c));
        Some(((base / 8 + c) as usize, lanes))
    })
}

/// [`Bvh::ignored8`] in AVX2.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
fn ignored8_avx2(ids: &[u32; 8], ignore: [u32; 2]) -> u32 {
    use std::arch::x86_64::*;
    // SAFETY: `ids` holds 8 u32s; unaligned load.
    #[allow(unsafe_code)]
    let v = unsafe { _mm256_loadu_si256(ids.as_ptr().cast::<__m256i>()) };
    let hit = _mm256_andnot_si256(
        _mm256_cmpeq_epi32(v, _mm256_set1_epi32(super::NO_ID as i32)),
        _mm256_or_si256(
            _mm256_cmpeq_epi32(v, _mm256_set1_epi32(ignore[0] as i32)),
            _mm256_cmpeq_epi32(v, _mm256_set1_epi32(ignore[1] as i32)),
        ),
    );
    _mm256_movemask_ps(_mm256_castsi256_ps(hit)) as u32
}

/// Whether all three vertices are strictly outside one plane (`n.x + d < 0`).
#[inline]
pub(crate) fn triangle_outside(t: &[DVec3; 3], planes: &[DVec4]) -> bool {
    planes.iter().any(|pl| {
        let n = pl.truncate();
        t.iter().all(|v| n.dot(*v) + pl.w < 0.0)
    })
}

#[inline(always)]
fn occluded_chunk_inline<const SIMD: bool>(
    bvh: &Bvh,
    rays: &[super::Ray],
    ignore: &[[u32; 2]],
    out: &mut [bool],
) {
    for ((o, r), ig) in out.iter_mut().zip(rays).zip(ignore) {
        let pr = PreparedRay::new(r.origin, r.dir, r.tmax);
        *o = bvh.occluded_inline::<SIMD>(&pr, *ig);
    }
}

#[inline(always)]
fn closest_chunk_inline<const SIMD: bool>(
    bvh: &Bvh,
    rays: &[super::Ray],
    ignore: &[u32],
    out: &mut [Option<LeafHit>],
) {
    for ((o, r), ig) in out.iter_mut().zip(rays).zip(ignore) {
        let pr = PreparedRay::new(r.origin, r.dir, r.tmax);
        *o = bvh.closest_inline::<SIMD>(&pr, *ig);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn occluded_avx2(bvh: &Bvh, r: &PreparedRay, ignore: [u32; 2]) -> bool {
    bvh.occluded_inline::<true>(r, ignore)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn closest_avx2(bvh: &Bvh, r: &PreparedRay, ignore: u32) -> Option<LeafHit> {
    bvh.closest_inline::<true>(r, ignore)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn occluded_chunk_avx2(bvh: &Bvh, rays: &[super::Ray], ignore: &[[u32; 2]], out: &mut [bool]) {
    occluded_chunk_inline::<true>(bvh, rays, ignore, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn closest_chunk_avx2(bvh: &Bvh, rays: &[super::Ray], ignore: &[u32], out: &mut [Option<LeafHit>]) {
    closest_chunk_inline::<true>(bvh, rays, ignore, out)
}

fn detect_simd() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Traversal stack: 32 entries inline (left uninitialised), spilling to a heap `Vec` (allocated
/// only when used). `n` counts all entries; entries `32..` live in `spill`.
struct Stack<T: Copy = (u32, u32)> {
    a: [std::mem::MaybeUninit<T>; 32],
    n: usize,
    spill: Vec<T>,
}

impl<T: Copy> Stack<T> {
    #[inline(always)]
    fn new() -> Self {
        Stack {
            a: [const { std::mem::MaybeUninit::uninit() }; 32],
            n: 0,
            spill: Vec::new(),
        }
    }

    #[inline(always)]
    fn push(&mut self, v: T) {
        if self.n < 32 {
            self.a[self.n] = std::mem::MaybeUninit::new(v);
        } else {
            self.spill.push(v);
        }
        self.n += 1;
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<T> {
        if self.n == 0 {
            return None;
        }
        self.n -= 1;
        if self.n < 32 {
            // SAFETY: entries `0..n` below 32 were written by `push` before `n` passed them.
            #[allow(unsafe_code)]
            Some(unsafe { self.a[self.n].assume_init() })
        } else {
            self.spill.pop()
        }
    }
}

#[cfg(test)]
mod tests;
