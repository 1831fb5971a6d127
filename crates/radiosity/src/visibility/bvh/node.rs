//! The node of the 8-wide BVH and its test: all 8 children of a node against a ray at once,
//! portable (`node_test`) and in AVX2 intrinsics with the same arithmetic in the same order
//! (`node_test_avx2`).
//!
//! The tree is built and collapsed to 8 wide by obvhs (CWBVH), whose nodes hold the children's
//! boxes quantised to 8 bits (80 bytes, made for GPU memory bandwidth). Decoding them cost more
//! instructions than the rest of the node test: on the icosphere bench (82k triangles, 1M random
//! rays, counted by callgrind) our closest hit ran 722 instructions a ray and Embree's 376, so
//! each node is stored here again with its children's exact f32 boxes in structure-of-arrays
//! order (256 bytes, four cache lines), Embree's layout: the test is a subtract, a multiply, a
//! min or max per plane. The exact boxes are also tighter than the quantised ones, so fewer
//! nodes are visited.

use super::ROBUST;
use crate::visibility::tri::PreparedRay;

/// One node: its 8 children's boxes as planes, what each child is, and where the node's leaf
/// triangles are.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub(super) struct Node {
    /// `planes[2 * axis]`: the children's minima on `axis`; `planes[2 * axis + 1]`: their
    /// maxima. An empty slot holds `+inf` minima and `-inf` maxima, never hit by a ray with a
    /// finite direction (a NaN direction passes every slot; its child word 0 and clear `imask`
    /// bit make that harmless, the tree is just walked whole).
    pub planes: [[f32; 8]; 6],
    /// An internal child's node index; a leaf child's triangles as bits over the node's
    /// triangle lanes `base..base + 24`; `0` for an empty slot.
    pub child: [u32; 8],
    /// The node's first triangle lane (a multiple of 8: the node's leaf triangles fill whole
    /// blocks of their own).
    pub base: u32,
    /// Bit `i` set: child `i` is internal.
    pub imask: u32,
}

impl Node {
    /// A node with eight empty slots.
    pub const EMPTY: Node = Node {
        planes: [
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
        ],
        child: [0; 8],
        base: 0,
        imask: 0,
    };

    /// Sets slot `i` to the box `lo..hi` with child word `child`.
    pub fn set(&mut self, i: usize, lo: [f32; 3], hi: [f32; 3], child: u32) {
        for a in 0..3 {
            self.planes[2 * a][i] = lo[a];
            self.planes[2 * a + 1][i] = hi[a];
        }
        self.child[i] = child;
    }

    /// The box of slot `i` (`lo > hi` for an empty slot).
    pub fn bounds(&self, i: usize) -> ([f32; 3], [f32; 3]) {
        let p = &self.planes;
        ([p[0][i], p[2][i], p[4][i]], [p[1][i], p[3][i], p[5][i]])
    }
}

#[inline(always)]
pub(super) fn mx(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

#[inline(always)]
pub(super) fn mn(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// What the node test tells: `hits` (bit `i`: child `i` is hit up to `tmax`), `tn[i]` the
/// entry distance of a hit child (>= +0, never NaN), and `tris`, the triangles of the hit leaf
/// children as bits over the node's lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct NodeHits {
    pub hits: u32,
    pub tn: [f32; 8],
    pub tris: u32,
}

/// The 8 children of `node` against `r` up to `tmax`: Ize's robust slab test ("Robust BVH Ray
/// Traversal", JCGT 2013: `(plane - o) * inv`, the far distance scaled by `1 + 2 gamma(3)`),
/// `mx`/`mn` as `maxps`/`minps` order their operands.
#[inline(always)]
pub(super) fn node_test(node: &Node, r: &PreparedRay, tmax: f32) -> NodeHits {
    let near = |a: usize| 2 * a + (r.inv[a] < 0.0) as usize;
    let (nx, ny, nz) = (near(0), near(1), near(2));
    let p = &node.planes;
    let mut tn = [0.0f32; 8];
    let (mut hits, mut tris) = (0u32, 0u32);
    for i in 0..8 {
        let d = |k: usize, a: usize| (p[k][i] - r.o[a]) * r.inv[a];
        let n = mx(mx(d(nx, 0), d(ny, 1)), mx(d(nz, 2), 0.0));
        let f = mn(mn(d(nx ^ 1, 0), d(ny ^ 1, 1)), mn(d(nz ^ 1, 2), tmax)) * ROBUST;
        tn[i] = n;
        let hit = n <= f;
        hits |= (hit as u32) << i;
        if hit && node.imask >> i & 1 == 0 {
            tris |= node.child[i];
        }
    }
    NodeHits { hits, tn, tris }
}

/// The ray as the AVX2 node test reads it: origin and reciprocal direction, and per axis the
/// byte offset in a [`Node`] of the near planes (the far planes lie at `offset ^ 32`).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(super) struct NodeRay {
    o: [f32; 3],
    inv: [f32; 3],
    near: [usize; 3],
}

#[cfg(target_arch = "x86_64")]
impl NodeRay {
    #[inline(always)]
    pub(super) fn new(r: &PreparedRay) -> Self {
        const {
            assert!(std::mem::offset_of!(Node, planes) == 0);
            assert!(std::mem::offset_of!(Node, child) == 192);
            assert!(std::mem::size_of::<Node>() == 256);
            assert!(std::mem::align_of::<Node>() == 64);
        }
        let near = |a: usize| (2 * a + (r.inv[a] < 0.0) as usize) * 32;
        NodeRay {
            o: r.o,
            inv: r.inv,
            near: [near(0), near(1), near(2)],
        }
    }
}

/// [`node_test`] in AVX2 intrinsics, the same operations in the same order (so the same bits):
/// `_mm256_max_ps(a, b)` is `if a > b { a } else { b }` like [`mx`], `_mm256_min_ps` likewise
/// [`mn`]; no FMA (the slab test rounds the difference and the product separately).
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
pub(super) fn node_test_avx2(node: &Node, r: &NodeRay, tmax: f32) -> NodeHits {
    use std::arch::x86_64::*;
    let base = (node as *const Node).cast::<u8>();
    // SAFETY: `node` is 64-byte aligned (`repr(align(64))`); the plane offsets are multiples
    // of 32 below 192 (`NodeRay::new`), so each 32-byte aligned load stays inside `planes`.
    #[allow(unsafe_code)]
    let ld = |off: usize| unsafe { _mm256_load_ps(base.add(off).cast::<f32>()) };
    let o = |a: usize| _mm256_set1_ps(r.o[a]);
    let inv = |a: usize| _mm256_set1_ps(r.inv[a]);
    let d = |off: usize, a: usize| _mm256_mul_ps(_mm256_sub_ps(ld(off), o(a)), inv(a));
    let [nx, ny, nz] = r.near;
    let tn = _mm256_max_ps(
        _mm256_max_ps(d(nx, 0), d(ny, 1)),
        _mm256_max_ps(d(nz, 2), _mm256_setzero_ps()),
    );
    let tf = _mm256_mul_ps(
        _mm256_min_ps(
            _mm256_min_ps(d(nx ^ 32, 0), d(ny ^ 32, 1)),
            _mm256_min_ps(d(nz ^ 32, 2), _mm256_set1_ps(tmax)),
        ),
        _mm256_set1_ps(ROBUST),
    );
    let hit = _mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf);
    // The leaf lanes among the hit ones, their triangle bits ORed across lanes.
    let lane = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    let internal = _mm256_cmpeq_epi32(
        _mm256_and_si256(_mm256_set1_epi32(node.imask as i32), lane),
        lane,
    );
    // SAFETY: `child` is 32 bytes at offset 192 of the 64-byte aligned node.
    #[allow(unsafe_code)]
    let child = unsafe { _mm256_load_si256(node.child.as_ptr().cast::<__m256i>()) };
    let bits = _mm256_and_si256(
        _mm256_andnot_si256(internal, _mm256_castps_si256(hit)),
        child,
    );
    let x = _mm_or_si128(
        _mm256_castsi256_si128(bits),
        _mm256_extracti128_si256::<1>(bits),
    );
    let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b01_00_11_10>(x));
    let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b10_11_00_01>(x));
    let mut out = NodeHits {
        hits: _mm256_movemask_ps(hit) as u32,
        tn: [0.0; 8],
        tris: _mm_cvtsi128_si32(x) as u32,
    };
    // SAFETY: `tn` holds 8 f32s; unaligned store.
    #[allow(unsafe_code)]
    unsafe {
        _mm256_storeu_ps(out.tn.as_mut_ptr(), tn)
    };
    out
}
