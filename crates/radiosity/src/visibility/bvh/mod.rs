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
//!   "Triangle test"), with their ids and build-input indices in the lines after them
//!   (`LeafBlock`). Building is `build.rs`; the convex-region query is `convex.rs`.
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
//! - Closest hit (`closest_step`, one node per call): near-to-far. The node test also returns the 8 entry
//!   distances; the hit leaf triangles are tested at once, then the hit internal children
//!   (those entered beyond a hit just found dropped) are visited: one child directly, two by
//!   one comparison, more sorted on (distance, node) keys packed in a u64 (the same order as
//!   the two-child comparison), the nearest next and the others pushed
//!   far first, each culled on pop when a later hit lies in front of it. No id loads when
//!   nothing is ignored (in the any-hit loop too). Any hit (`any_step`): leaves first, then
//!   the internal children in slot order.
//! - Interleaving: the chunked queries (`closest_chunk`, `occluded_chunk`: the batch queries,
//!   and what the Monte Carlo solvers and the renderer use for most of their rays) trace two
//!   rays at once, one node of each in turn, each lane taking the next ray of the chunk when its own is done (Kocberber et al.'s
//!   "asynchronous memory access chaining", 2015). A scattered ray on a large scene waits on
//!   memory at every node (the icosphere's 8.3k nodes and 13k blocks, 6.7 MB, are past L2):
//!   the node visited next is asked for before the step returns, and the other lane's step
//!   runs while it arrives. Every ray's walk is the one-ray walk, so answers are the same to
//!   the bit (unit test). Closest hits of a run whose origins lie close together (`coherent`:
//!   a sending element, a camera) are traced one at a time instead: the branch predictor
//!   learns their common walk, which interleaving hides (Monte Carlo rays in the generated
//!   interior: 3.6-3.7 against 4.5 Mrays/s). Any hit gains either way. What it bought is in
//!   BENCHMARKS.md ("Interleaved rays", "Fewer branches a node").
//! - Triangle test: watertight (see `tri.rs`) on the ray's dominant axis. In the tree the AVX2
//!   test reads the axis from the ray and picks the rows it loads (no dispatch per node;
//!   against a test compiled per axis, icosphere any hit +7-12%, closest +1-5%); the flat path
//!   and the scalar test are compiled per axis (one dispatch a ray, or per node's blocks; on
//!   the AVX2 tree path the scalar fallback dispatches once per exact lane; a traversal
//!   compiled per axis measured no faster). Each
//!   node's leaf triangles are stored in whole blocks of eight (structure of arrays, 1.25x the
//!   lanes of triangles on an icosphere), and a node's hit leaves are tested eight at a time in
//!   AVX2 (`intersect8_avx2`, bit for bit the scalar test). On one thread, 1M rays: Cornell
//!   shadow rays +27% occluded and +25% closest, Monte Carlo rays +16% / +8%, icosphere +5-10%
//!   (answers identical on those rays). Closest-hit ties (the same `t` to the bit, as on a
//!   shared edge) go to the lowest leaf-order triangle of a node's blocks, and in [`Flat`]
//!   scenes to the lowest of all: either triangle is a right answer.
//! - Prefetch: the four cache lines of every child pushed on the stack are asked for when it
//!   is pushed, and the node visited next with its first leaf block when it is chosen: the
//!   block's first five lines (its triangles, and its ids on even blocks), without a branch
//!   (a node without leaf children asks for block 0, which stays cached). Against asking for
//!   all six lines behind a branch on "has leaves" (icosphere, paired medians of 6-8 runs):
//!   closest hit +5-6% and any hit +6% from the branch, +2-3% more from five lines; four
//!   lines measured 0.96-1.00.
//! - No allocation per ray: each lane's traversal stack lives on the machine stack (32
//!   entries, deeper trees spill to a `Vec` that only allocates when used).
//! - Triangles with a non-finite f32 coordinate are left out of the tree (never hit, never
//!   reported).

#[cfg(target_arch = "x86_64")]
use super::tri::intersect8_avx2;
use super::tri::{intersect_axis, PreparedRay, TriBlock, AXIS_FROM_RAY};
use glam::DVec3;

mod build;
mod convex;
mod node;
pub(crate) use convex::triangle_outside;
use node::{node_test, Node, NodeHits};
#[cfg(target_arch = "x86_64")]
use node::{node_test_avx2, NodeRay};

/// `by_axis!(kz, K => expr)`: `expr` with the const `K` set to the ray's projection axis `kz`
/// (0, 1 or 2), so the scalar triangle tests are compiled once per axis.
/// `by_axis!(SIMD, kz, K => expr)`: the same when `!SIMD`; with `SIMD`, `expr` once with
/// `K = AXIS_FROM_RAY` and no dispatch (the AVX2 triangle test reads the axis from the ray;
/// only its rare exact fallback dispatches).
macro_rules! by_axis {
    ($simd:ident, $kz:expr, $k:ident => $e:expr) => {
        if $simd {
            const $k: usize = AXIS_FROM_RAY;
            $e
        } else {
            by_axis!($kz, $k => $e)
        }
    };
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
    /// Triangles in leaf order, eight to a block with their ids and build-input indices;
    /// each node's leaf triangles start a block (its [`Node::base`] is a multiple of 8).
    blocks: Vec<LeafBlock>,
    /// Per node, its first triangle block (0 when it has no leaf children), so the block can
    /// be asked for together with the node.
    first_block: Vec<u32>,
    /// The input triangles (build-input order), for the exact convex-region test.
    tris64: Vec<[DVec3; 3]>,
    /// Whether the AVX2 + FMA code path is used.
    simd: bool,
    /// All triangles in dense blocks when there are at most [`FLAT_MAX`]: rays test them all
    /// and skip the tree.
    flat: Option<Flat>,
    /// The largest side of the scene's bounding box.
    extent: f32,
}

/// Eight leaf-order triangles and, in the lines after them, their ids (`NO_ID` in unused
/// lanes, whose triangles are [`TriBlock::EMPTY`]) and build-input indices (`u32::MAX` in
/// unused lanes): the ids a ray ignores and the hit's id and index are read from the lines
/// the triangle test has just loaded, not from arrays of their own (one cache miss a hit
/// less: 7% of the icosphere closest-hit profile was that load).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
struct LeafBlock {
    tri: TriBlock,
    ids: [u32; 8],
    orig: [u32; 8],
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
    /// Build-input index of leaf-order primitive `p`.
    #[inline]
    pub fn orig(&self, p: u32) -> u32 {
        self.blocks[p as usize / 8].orig[p as usize % 8]
    }

    /// Id of leaf-order primitive `p`.
    #[inline]
    pub fn id(&self, p: u32) -> u32 {
        self.blocks[p as usize / 8].ids[p as usize % 8]
    }

    // ---- ray queries -------------------------------------------------------------------------

    /// `SIMD`: use the AVX2 node test; only true inside the `avx2,fma` wrappers below.
    #[inline(always)]
    fn occluded_inline<const SIMD: bool>(&self, r: &PreparedRay, ignore: [u32; 2]) -> bool {
        match &self.flat {
            Some(f) => by_axis!(r.kz, K => self.flat_any::<K, SIMD>(f, r, ignore)),
            None if self.nodes.is_empty() => false,
            None => self.walk::<AnyState, SIMD>(r, ignore),
        }
    }

    /// `SIMD`: use the AVX2 node test; only true inside the `avx2,fma` wrappers below.
    #[inline(always)]
    fn closest_inline<const SIMD: bool>(&self, r: &PreparedRay, ignore: u32) -> Option<LeafHit> {
        match &self.flat {
            Some(f) => by_axis!(r.kz, K => self.flat_closest::<K, SIMD>(f, r, ignore)),
            None if self.nodes.is_empty() => None,
            None => self.walk::<ClosestState, SIMD>(r, ignore),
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

    /// The answer for one ray `r` (skipping triangles whose id is in `ignore`): `W`'s steps
    /// until the ray is done.
    #[inline(always)]
    fn walk<W: Walk, const SIMD: bool>(&self, r: &PreparedRay, ignore: W::Ignore) -> W::Out {
        finish::<W, SIMD>(self, &mut W::new(r, ignore))
    }

    /// One node of the closest-hit traversal of `s` (near-to-far); returns whether the ray is
    /// done. At the node the hit leaf triangles are tested at once (shrinking `tmax`), then the
    /// hit internal children still in range are sorted on their entry distance; the nearest is
    /// visited next, the others are pushed far first with their entry distance and culled on
    /// pop when a hit found since lies in front of them. The node visited next is asked for
    /// (its cache lines and its first triangle block) before returning, so that a caller
    /// interleaving several rays finds it loaded.
    #[inline(always)]
    fn closest_step<const SIMD: bool>(&self, s: &mut ClosestState) -> bool {
        let node = &self.nodes[s.cur as usize];
        let h = Self::test_node::<SIMD>(
            node,
            &s.r,
            #[cfg(target_arch = "x86_64")]
            &s.nr,
            s.tmax,
        );
        let mut inner = h.hits & node.imask;
        if h.tris != 0 {
            let ignore = [s.ignore, super::NO_ID];
            let best = by_axis!(SIMD, s.r.kz, K => self.closest_in::<K, SIMD>(&s.r, node.base, h.tris, ignore, s.tmax));
            if let Some(b) = best {
                (s.best_p, s.tmax, s.best_u, s.best_v) = (b.prim, b.t, b.u, b.v);
                // Children entered beyond the new hit are dropped (the node test used the
                // old `tmax`).
                let cut = s.tmax * ROBUST;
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
            s.cur = node.child[inner.trailing_zeros() as usize];
            self.prefetch_next(s.cur);
            return false;
        }
        // As (entry distance bits << 32 | node index): distances are >= +0 and not NaN, so
        // the u64 order is the distance order (ties to the lower node index).
        let key = |i: usize| ((h.tn[i].to_bits() as u64) << 32) | node.child[i] as u64;
        let rest = inner & inner.wrapping_sub(1);
        if rest != 0 && rest & (rest - 1) == 0 {
            // Two children (the common case of several): one comparison.
            let (a, b) = (
                key(inner.trailing_zeros() as usize),
                key(rest.trailing_zeros() as usize),
            );
            let (near, far) = if a < b { (a, b) } else { (b, a) };
            self.prefetch(far as u32);
            s.stack.push(far);
            s.cur = near as u32;
            self.prefetch_next(s.cur);
            return false;
        }
        if inner != 0 {
            // Three to eight: sorted descending by insertion.
            let mut keys = [0u64; 8];
            let mut k = 0usize;
            while inner != 0 {
                let i = inner.trailing_zeros() as usize;
                inner &= inner - 1;
                let x = key(i);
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
                s.stack.push(key);
            }
            s.cur = keys[k - 1] as u32;
            self.prefetch_next(s.cur);
            return false;
        }
        while let Some(key) = s.stack.pop() {
            if f32::from_bits((key >> 32) as u32) <= s.tmax * ROBUST {
                s.cur = key as u32;
                self.prefetch_next(s.cur);
                return false;
            }
        }
        true
    }

    /// Asks for node `idx`, visited next, and its first triangle block (see `prefetch_block`).
    #[inline(always)]
    fn prefetch_next(&self, idx: u32) {
        self.prefetch(idx);
        self.prefetch_block(idx);
    }

    /// Asks for the first triangle block of node `idx` (five of its cache lines: the
    /// triangles, and the ids on even blocks).
    #[inline(always)]
    fn prefetch_block(&self, idx: u32) {
        let b = self.first_block[idx as usize];
        prefetch_lines(self.blocks.as_ptr().wrapping_add(b as usize).cast(), 5);
    }

    /// Asks for the four cache lines of node `idx`.
    #[inline(always)]
    fn prefetch(&self, idx: u32) {
        prefetch_lines(self.nodes.as_ptr().wrapping_add(idx as usize).cast(), 4);
    }

    /// One node of the any-hit traversal of `s`: the hit leaf triangles first, then the hit
    /// internal children in slot order. `Some(answer)` when the ray is done; otherwise the
    /// node visited next has been asked for (as in [`Bvh::closest_step`]).
    #[inline(always)]
    fn any_step<const SIMD: bool>(&self, s: &mut AnyState) -> Option<bool> {
        let node = &self.nodes[s.cur as usize];
        let h = Self::test_node::<SIMD>(
            node,
            &s.r,
            #[cfg(target_arch = "x86_64")]
            &s.nr,
            s.r.tmax,
        );
        if h.tris != 0
            && by_axis!(SIMD, s.r.kz, K => self.any_in::<K, SIMD>(&s.r, node.base, h.tris, s.ignore, s.r.tmax))
        {
            s.stack.clear();
            return Some(true);
        }
        let mut inner = h.hits & node.imask;
        if inner != 0 {
            let first = inner.trailing_zeros() as usize;
            inner &= inner - 1;
            while inner != 0 {
                let c = node.child[inner.trailing_zeros() as usize];
                inner &= inner - 1;
                self.prefetch(c);
                s.stack.push(c);
            }
            s.cur = node.child[first];
        } else {
            match s.stack.pop() {
                Some(c) => s.cur = c,
                None => return Some(false),
            }
        }
        self.prefetch_next(s.cur);
        None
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
    /// [`intersect8_avx2`] (the same bits as the scalar test). `KZ`: the projection axis, or
    /// `AXIS_FROM_RAY` (read from the ray; what the tree's SIMD calls pass, see `by_axis!`).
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
                    match intersect_axis::<KZ>(r, &b.get(j as usize), *tmax) {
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
            if let Some((t, u, v)) = intersect_axis::<KZ>(r, &b.get(j as usize), *tmax) {
                *tmax = t;
                best = Some((j, u, v));
            }
        }
        best
    }

    /// Whether any `active` lane of `b` is hit in `(0, tmax)` (`KZ` as in
    /// [`Bvh::closest_block`]).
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
            if intersect_axis::<KZ>(r, &b.get(j as usize), tmax).is_some() {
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
            let b = &self.blocks[blk];
            let active = lanes & !Self::ignored8::<SIMD>(&b.ids, ignore);
            if let Some((j, u, v)) = Self::closest_block::<KZ, SIMD>(r, &b.tri, active, &mut tmax) {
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
            let b = &self.blocks[blk];
            let active = lanes & !Self::ignored8::<SIMD>(&b.ids, ignore);
            if Self::any_block::<KZ, SIMD>(r, &b.tri, active, tmax) {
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

/// Asks for `lines` cache lines from `p` on (a hint: reads nothing, cannot fault, so `p` may
/// point anywhere).
#[inline(always)]
fn prefetch_lines(p: *const i8, lines: usize) {
    #[cfg(target_arch = "x86_64")]
    for line in 0..lines {
        // SAFETY: a prefetch hint reads nothing and cannot fault.
        #[allow(unsafe_code)]
        unsafe {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(64 * line));
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (p, lines);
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

#[inline(always)]
fn occluded_chunk_inline<const SIMD: bool>(
    bvh: &Bvh,
    rays: &[super::Ray],
    ignore: &[[u32; 2]],
    out: &mut [bool],
) {
    let n = rays.len().min(ignore.len()).min(out.len());
    if bvh.flat.is_some() || bvh.nodes.is_empty() || n == 0 {
        for ((o, r), ig) in out.iter_mut().zip(rays).zip(ignore) {
            let pr = PreparedRay::new(r.origin, r.dir, r.tmax);
            *o = bvh.occluded_inline::<SIMD>(&pr, *ig);
        }
        return;
    }
    interleaved::<AnyState, SIMD>(bvh, &rays[..n], &ignore[..n], &mut out[..n]);
}

#[inline(always)]
fn closest_chunk_inline<const SIMD: bool>(
    bvh: &Bvh,
    rays: &[super::Ray],
    ignore: &[u32],
    out: &mut [Option<LeafHit>],
) {
    let n = rays.len().min(ignore.len()).min(out.len());
    // Rays from one small region (a sending element, a camera) walk the same nodes one after
    // another, and one ray at a time the branch predictor learns that walk: interleaved, the
    // closest-hit walk of Monte Carlo cosine rays in the generated interior ran 3.6-3.7
    // Mrays/s against 4.5 one at a time with two lanes (3.4 against 4.7 with four). Any hit
    // gains either way (four lanes: 22.2 against 18.9).
    if bvh.flat.is_some() || bvh.nodes.is_empty() || n == 0 || coherent(bvh, &rays[..n]) {
        for ((o, r), ig) in out.iter_mut().zip(rays).zip(ignore) {
            let pr = PreparedRay::new(r.origin, r.dir, r.tmax);
            *o = bvh.closest_inline::<SIMD>(&pr, *ig);
        }
        return;
    }
    interleaved::<ClosestState, SIMD>(bvh, &rays[..n], &ignore[..n], &mut out[..n]);
}

/// `out[k]` for `rays[k]` with `ignore[k]` (slices of one length, at least one ray), two rays
/// at once, one node of each in turn: while one waits for its next node the other computes.
/// A lane whose ray is done takes the next ray. Two lanes beat four (icosphere: closest hit
/// +5%, any hit +6%; interior any hit +3%) and eight: more lanes overlap more memory waits but
/// mispredict more branches. Written out for two (no per-lane bookkeeping in the loop): +1.5%
/// closest and +2% any hit on the icosphere against a loop over a lane array (paired medians
/// of 8 and 6 runs).
#[inline(always)]
fn interleaved<W: Walk, const SIMD: bool>(
    bvh: &Bvh,
    rays: &[super::Ray],
    ignore: &[W::Ignore],
    out: &mut [W::Out],
) {
    let n = rays.len();
    let prep = |k: usize| PreparedRay::new(rays[k].origin, rays[k].dir, rays[k].tmax);
    if n == 1 {
        out[0] = bvh.walk::<W, SIMD>(&prep(0), ignore[0]);
        return;
    }
    // When the rays run out, the other lane's ray is finished alone.
    let (mut a, mut b) = (W::new(&prep(0), ignore[0]), W::new(&prep(1), ignore[1]));
    let (mut ra, mut rb, mut next) = (0usize, 1usize, 2usize);
    loop {
        if let Some(answer) = a.step::<SIMD>(bvh) {
            out[ra] = answer;
            if next == n {
                out[rb] = finish::<W, SIMD>(bvh, &mut b);
                return;
            }
            a.restart(&prep(next), ignore[next]);
            ra = next;
            next += 1;
        }
        if let Some(answer) = b.step::<SIMD>(bvh) {
            out[rb] = answer;
            if next == n {
                out[ra] = finish::<W, SIMD>(bvh, &mut a);
                return;
            }
            b.restart(&prep(next), ignore[next]);
            rb = next;
            next += 1;
        }
    }
}

/// Steps `s` until its ray is done.
#[inline(always)]
fn finish<W: Walk, const SIMD: bool>(bvh: &Bvh, s: &mut W) -> W::Out {
    loop {
        if let Some(answer) = s.step::<SIMD>(bvh) {
            return answer;
        }
    }
}

/// Whether the origins of `rays` (at least one) lie within an eighth of the scene's extent.
#[inline(always)]
fn coherent(bvh: &Bvh, rays: &[super::Ray]) -> bool {
    let (mut lo, mut hi) = (rays[0].origin, rays[0].origin);
    for r in rays {
        lo = lo.min(r.origin);
        hi = hi.max(r.origin);
    }
    (hi - lo).max_element() * 8.0 < bvh.extent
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

/// A ray's walk through the tree between nodes, for [`Bvh::walk`] and [`interleaved`].
trait Walk: Sized {
    /// The ids whose triangles the ray skips.
    type Ignore: Copy;
    /// The ray's answer.
    type Out;
    fn new(r: &PreparedRay, ignore: Self::Ignore) -> Self;
    /// Starts ray `r` from the root (the stack is empty when a ray is done).
    fn restart(&mut self, r: &PreparedRay, ignore: Self::Ignore);
    /// One node; the answer once the ray is done.
    fn step<const SIMD: bool>(&mut self, bvh: &Bvh) -> Option<Self::Out>;
}

/// A ray's any-hit traversal between nodes ([`Bvh::any_step`]).
struct AnyState {
    r: PreparedRay,
    #[cfg(target_arch = "x86_64")]
    nr: NodeRay,
    ignore: [u32; 2],
    stack: Stack<u32>,
    /// The node to visit next.
    cur: u32,
}

impl Walk for AnyState {
    type Ignore = [u32; 2];
    type Out = bool;

    #[inline(always)]
    fn new(r: &PreparedRay, ignore: [u32; 2]) -> Self {
        AnyState {
            r: *r,
            #[cfg(target_arch = "x86_64")]
            nr: NodeRay::new(r),
            ignore,
            stack: Stack::new(),
            cur: 0,
        }
    }

    #[inline(always)]
    fn restart(&mut self, r: &PreparedRay, ignore: [u32; 2]) {
        debug_assert_eq!(self.stack.n, 0, "a lane restarts with its stack empty");
        self.r = *r;
        #[cfg(target_arch = "x86_64")]
        {
            self.nr = NodeRay::new(r);
        }
        self.ignore = ignore;
        self.cur = 0;
    }

    #[inline(always)]
    fn step<const SIMD: bool>(&mut self, bvh: &Bvh) -> Option<bool> {
        bvh.any_step::<SIMD>(self)
    }
}

/// A ray's closest-hit traversal between nodes ([`Bvh::closest_step`]).
struct ClosestState {
    r: PreparedRay,
    #[cfg(target_arch = "x86_64")]
    nr: NodeRay,
    ignore: u32,
    stack: Stack<u64>,
    /// The node to visit next.
    cur: u32,
    tmax: f32,
    best_p: u32,
    best_u: f32,
    best_v: f32,
}

impl Walk for ClosestState {
    type Ignore = u32;
    type Out = Option<LeafHit>;

    #[inline(always)]
    fn new(r: &PreparedRay, ignore: u32) -> Self {
        ClosestState {
            r: *r,
            #[cfg(target_arch = "x86_64")]
            nr: NodeRay::new(r),
            ignore,
            stack: Stack::new(),
            cur: 0,
            tmax: r.tmax,
            best_p: u32::MAX,
            best_u: 0.0,
            best_v: 0.0,
        }
    }

    #[inline(always)]
    fn restart(&mut self, r: &PreparedRay, ignore: u32) {
        debug_assert_eq!(self.stack.n, 0, "a lane restarts with its stack empty");
        self.r = *r;
        #[cfg(target_arch = "x86_64")]
        {
            self.nr = NodeRay::new(r);
        }
        self.ignore = ignore;
        self.cur = 0;
        self.tmax = r.tmax;
        self.best_p = u32::MAX;
    }

    #[inline(always)]
    fn step<const SIMD: bool>(&mut self, bvh: &Bvh) -> Option<Option<LeafHit>> {
        bvh.closest_step::<SIMD>(self).then(|| self.hit())
    }
}

impl ClosestState {
    #[inline(always)]
    fn hit(&self) -> Option<LeafHit> {
        (self.best_p != u32::MAX).then_some(LeafHit {
            prim: self.best_p,
            t: self.tmax,
            u: self.best_u,
            v: self.best_v,
        })
    }
}

/// Traversal stack: 32 entries inline (left uninitialised), spilling to a heap `Vec` (allocated
/// only when used). `n` counts all entries; entries `32..` live in `spill`.
struct Stack<T: Copy> {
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

    /// Drops every entry.
    #[inline(always)]
    fn clear(&mut self) {
        self.n = 0;
        self.spill.clear();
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
