//! The node test of the 8-wide compressed BVH: all 8 children of a node against a ray at
//! once, from the 8-bit quantised planes, portable (`node_dists`, `node_hitmask`) and in AVX2
//! intrinsics with the same arithmetic in the same order (`slabs_avx2`).

use super::ROBUST;
use crate::visibility::tri::PreparedRay;
use obvhs::cwbvh::node::CwBvhNode;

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

/// The 8 children of `node` against `r` up to `tmax`: bit `i` of the mask is set when child `i`
/// (storage order) is hit, and `tn[i]` is its entry distance (>= +0, never NaN where hit). The
/// arithmetic is that of [`node_hitmask`]. The slab decoding is written out in both on purpose:
/// a shared helper (decoded planes in a struct, one interval function) measured 12-30% slower
/// closest hits on the icosphere bench (11.1 -> 9.7 / 7.9 Mrays/s), the loops no longer
/// vectorising the same way.
#[inline(always)]
pub(super) fn node_dists(node: &CwBvhNode, r: &PreparedRay, tmax: f32) -> (u32, [f32; 8]) {
    let e = [
        f32::from_bits((node.e[0] as u32) << 23),
        f32::from_bits((node.e[1] as u32) << 23),
        f32::from_bits((node.e[2] as u32) << 23),
    ];
    let ai = [e[0] * r.inv[0], e[1] * r.inv[1], e[2] * r.inv[2]];
    let ao = [
        (node.p.x - r.o[0]) * r.inv[0],
        (node.p.y - r.o[1]) * r.inv[1],
        (node.p.z - r.o[2]) * r.inv[2],
    ];
    let (nx, fx) = if r.inv[0] < 0.0 {
        (&node.child_max_x, &node.child_min_x)
    } else {
        (&node.child_min_x, &node.child_max_x)
    };
    let (ny, fy) = if r.inv[1] < 0.0 {
        (&node.child_max_y, &node.child_min_y)
    } else {
        (&node.child_min_y, &node.child_max_y)
    };
    let (nz, fz) = if r.inv[2] < 0.0 {
        (&node.child_max_z, &node.child_min_z)
    } else {
        (&node.child_min_z, &node.child_max_z)
    };
    let mut tn = [0.0f32; 8];
    let mut hm = 0u32;
    for i in 0..8 {
        let n = mx(
            mx(
                (nx[i] as f32).mul_add(ai[0], ao[0]),
                (ny[i] as f32).mul_add(ai[1], ao[1]),
            ),
            mx((nz[i] as f32).mul_add(ai[2], ao[2]), 0.0),
        );
        let f = mn(
            mn(
                (fx[i] as f32).mul_add(ai[0], ao[0]),
                (fy[i] as f32).mul_add(ai[1], ao[1]),
            ),
            mn((fz[i] as f32).mul_add(ai[2], ao[2]), tmax),
        ) * ROBUST;
        tn[i] = n;
        hm |= ((n <= f) as u32) << i;
    }
    // An empty slot (meta 0) that happens to be hit reads as a leaf of 0 triangles.
    (hm, tn)
}

/// The ray as the AVX2 node test reads it: origin and reciprocal direction in lanes 0-2, and
/// per axis the byte offset in a [`CwBvhNode`] of the near planes (the far planes lie at
/// `offset ^ 8`: `child_min_*` and `child_max_*` are adjacent 8-byte arrays).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(super) struct NodeRay {
    o: [f32; 4],
    inv: [f32; 4],
    near: [usize; 3],
}

#[cfg(target_arch = "x86_64")]
impl NodeRay {
    #[inline(always)]
    pub(super) fn new(r: &PreparedRay) -> Self {
        const MIN_X: usize = std::mem::offset_of!(CwBvhNode, child_min_x);
        const MIN_Y: usize = std::mem::offset_of!(CwBvhNode, child_min_y);
        const MIN_Z: usize = std::mem::offset_of!(CwBvhNode, child_min_z);
        const {
            assert!(std::mem::offset_of!(CwBvhNode, child_max_x) == MIN_X ^ 8);
            assert!(std::mem::offset_of!(CwBvhNode, child_max_y) == MIN_Y ^ 8);
            assert!(std::mem::offset_of!(CwBvhNode, child_max_z) == MIN_Z ^ 8);
            assert!(std::mem::offset_of!(CwBvhNode, p) == 0);
            assert!(std::mem::offset_of!(CwBvhNode, e) == 12);
            assert!(std::mem::size_of::<CwBvhNode>() == 80);
        }
        let flip = |c: f32| if c < 0.0 { 8 } else { 0 };
        NodeRay {
            o: [r.o[0], r.o[1], r.o[2], 0.0],
            inv: [r.inv[0], r.inv[1], r.inv[2], 0.0],
            near: [
                MIN_X ^ flip(r.inv[0]),
                MIN_Y ^ flip(r.inv[1]),
                MIN_Z ^ flip(r.inv[2]),
            ],
        }
    }
}

/// The entry and (scaled) exit distances of the 8 children of `node` (storage order), in AVX2
/// intrinsics with the arithmetic of [`node_dists`] in the same order (so the same bits):
/// `_mm256_max_ps(a, b)` is `if a > b { a } else { b }` like [`mx`], `_mm256_min_ps` likewise
/// [`mn`], and `_mm256_fmadd_ps` rounds once like `mul_add`. A child is hit when entry <= exit.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
pub(super) fn slabs_avx2(
    node: &CwBvhNode,
    r: &NodeRay,
    tmax: f32,
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
    use std::arch::x86_64::*;
    let base = (node as *const CwBvhNode).cast::<u8>();
    // SAFETY: `base` points to the 80 readable bytes of `node`; the 16-byte load at 0 and the
    // 8-byte loads at the plane offsets (32..80, checked in `NodeRay::new`) stay inside them.
    // Unaligned loads are used throughout.
    #[allow(unsafe_code)]
    let (head, planes) = unsafe {
        let q = |off: usize| {
            _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(
                base.add(off).cast::<__m128i>(),
            )))
        };
        (
            _mm_loadu_si128(base.cast::<__m128i>()),
            [
                q(r.near[0]),
                q(r.near[1]),
                q(r.near[2]),
                q(r.near[0] ^ 8),
                q(r.near[1] ^ 8),
                q(r.near[2] ^ 8),
            ],
        )
    };
    // SAFETY: plain register loads of the two 16-byte arrays.
    #[allow(unsafe_code)]
    let (o, inv) = unsafe { (_mm_loadu_ps(r.o.as_ptr()), _mm_loadu_ps(r.inv.as_ptr())) };
    // Lanes 0-2: p.x, p.y, p.z (f32) and the exponent bytes e[0..3] as f32 powers of two.
    let p = _mm_castsi128_ps(head);
    let e = _mm_castsi128_ps(_mm_slli_epi32::<23>(_mm_cvtepu8_epi32(
        _mm_srli_si128::<12>(head),
    )));
    let ai = _mm256_castps128_ps256(_mm_mul_ps(e, inv));
    let ao = _mm256_castps128_ps256(_mm_mul_ps(_mm_sub_ps(p, o), inv));
    let lane = |v: __m256, k: i32| _mm256_permutevar8x32_ps(v, _mm256_set1_epi32(k));
    let (aix, aiy, aiz) = (
        _mm256_broadcastss_ps(_mm256_castps256_ps128(ai)),
        lane(ai, 1),
        lane(ai, 2),
    );
    let (aox, aoy, aoz) = (
        _mm256_broadcastss_ps(_mm256_castps256_ps128(ao)),
        lane(ao, 1),
        lane(ao, 2),
    );
    let [nx, ny, nz, fx, fy, fz] = planes;
    let tn = _mm256_max_ps(
        _mm256_max_ps(_mm256_fmadd_ps(nx, aix, aox), _mm256_fmadd_ps(ny, aiy, aoy)),
        _mm256_max_ps(_mm256_fmadd_ps(nz, aiz, aoz), _mm256_setzero_ps()),
    );
    let tf = _mm256_mul_ps(
        _mm256_min_ps(
            _mm256_min_ps(_mm256_fmadd_ps(fx, aix, aox), _mm256_fmadd_ps(fy, aiy, aoy)),
            _mm256_min_ps(_mm256_fmadd_ps(fz, aiz, aoz), _mm256_set1_ps(tmax)),
        ),
        _mm256_set1_ps(ROBUST),
    );
    (tn, tf)
}

/// [`node_dists`] in AVX2 intrinsics (see [`slabs_avx2`]).
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
pub(super) fn node_dists_avx2(node: &CwBvhNode, r: &NodeRay, tmax: f32) -> (u32, [f32; 8]) {
    use std::arch::x86_64::*;
    let (tn, tf) = slabs_avx2(node, r, tmax);
    let hm = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf)) as u32;
    let mut out = [0.0f32; 8];
    // SAFETY: `out` holds 8 f32s.
    #[allow(unsafe_code)]
    unsafe {
        _mm256_storeu_ps(out.as_mut_ptr(), tn)
    };
    (hm, out)
}

/// [`node_hitmask`] in AVX2 intrinsics (see [`slabs_avx2`]): the bits `child_bits << bit_index`
/// of the hit lanes, ORed across lanes as the portable loop does.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
pub(super) fn node_hitmask_avx2(node: &CwBvhNode, r: &NodeRay, oct_inv4: u32, tmax: f32) -> u32 {
    use std::arch::x86_64::*;
    let (tn, tf) = slabs_avx2(node, r, tmax);
    let hit = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf));
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let cb = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(child_bits8 as i64));
    let bi = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(bit_index8 as i64));
    let bits = _mm256_and_si256(_mm256_sllv_epi32(cb, bi), hit);
    let x = _mm_or_si128(
        _mm256_castsi256_si128(bits),
        _mm256_extracti128_si256::<1>(bits),
    );
    let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b01_00_11_10>(x));
    let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b10_11_00_01>(x));
    _mm_cvtsi128_si32(x) as u32
}

/// Hit mask of the 8 children of `node` (CWBVH encoding: internal children in the high byte by
/// traversal priority, leaf triangles in the low 24 bits).
#[inline(always)]
pub(super) fn node_hitmask(node: &CwBvhNode, r: &PreparedRay, oct_inv4: u32, tmax: f32) -> u32 {
    let e = [
        f32::from_bits((node.e[0] as u32) << 23),
        f32::from_bits((node.e[1] as u32) << 23),
        f32::from_bits((node.e[2] as u32) << 23),
    ];
    let ai = [e[0] * r.inv[0], e[1] * r.inv[1], e[2] * r.inv[2]];
    let ao = [
        (node.p.x - r.o[0]) * r.inv[0],
        (node.p.y - r.o[1]) * r.inv[1],
        (node.p.z - r.o[2]) * r.inv[2],
    ];
    let (nx, fx) = if r.inv[0] < 0.0 {
        (&node.child_max_x, &node.child_min_x)
    } else {
        (&node.child_min_x, &node.child_max_x)
    };
    let (ny, fy) = if r.inv[1] < 0.0 {
        (&node.child_max_y, &node.child_min_y)
    } else {
        (&node.child_min_y, &node.child_max_y)
    };
    let (nz, fz) = if r.inv[2] < 0.0 {
        (&node.child_max_z, &node.child_min_z)
    } else {
        (&node.child_min_z, &node.child_max_z)
    };
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let cb = child_bits8.to_le_bytes();
    let bi = bit_index8.to_le_bytes();
    let mut hm = 0u32;
    for i in 0..8 {
        let tn = mx(
            mx(
                (nx[i] as f32).mul_add(ai[0], ao[0]),
                (ny[i] as f32).mul_add(ai[1], ao[1]),
            ),
            mx((nz[i] as f32).mul_add(ai[2], ao[2]), 0.0),
        );
        let tf = mn(
            mn(
                (fx[i] as f32).mul_add(ai[0], ao[0]),
                (fy[i] as f32).mul_add(ai[1], ao[1]),
            ),
            mn((fz[i] as f32).mul_add(ai[2], ao[2]), tmax),
        ) * ROBUST;
        let bits = (cb[i] as u32) << (bi[i] & 31);
        hm |= if tn <= tf { bits } else { 0 };
    }
    hm
}
