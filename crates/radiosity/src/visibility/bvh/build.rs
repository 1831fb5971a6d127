//! Building the BVH: obvhs's PLOC tree, reinsertion and CWBVH collapse, stored again in our
//! own node and leaf-block layout (see the module header of `bvh`).

use super::node::Node;
use super::{detect_simd, Bvh, Flat, LeafBlock, FLAT_MAX};
use crate::visibility::tri::{pack, TriBlock};
use crate::visibility::NO_ID;
use glam::{DVec3, Vec3};
use obvhs::{
    aabb::Aabb,
    bvh2::reinsertion::ReinsertionOptimizer,
    cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh,
    ploc::{PlocBuilder, PlocSearchDistance, SortPrecision},
};
use rayon::prelude::*;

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
        let mut first_block = vec![0u32; cw.nodes.len()];
        for ((cn, node), fb) in cw.nodes.iter().zip(&mut nodes).zip(&mut first_block) {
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
            *fb = blocks.len() as u32;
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
                    _ => (NO_ID, u32::MAX),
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
            f.ids.resize(f.blocks.len() * 8, NO_ID);
            f
        });
        let blocks = blocks
            .iter()
            .enumerate()
            .map(|(b, tri)| LeafBlock {
                tri: *tri,
                ids: std::array::from_fn(|j| leaf_ids[8 * b + j]),
                orig: std::array::from_fn(|j| orig[8 * b + j]),
            })
            .collect();
        let (lo, hi) = aabbs
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), b| {
                (lo.min(b.min.into()), hi.max(b.max.into()))
            });
        Bvh {
            nodes,
            blocks,
            first_block,
            tris64,
            simd,
            flat,
            extent: (hi - lo).max_element(),
        }
    }
}
