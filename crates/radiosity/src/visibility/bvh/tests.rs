//! Tests of the BVH: AVX2 against portable traversals and node tests, the block layout, the
//! flat path for small scenes.

use super::node::*;
use super::*;
use crate::visibility::tri::pack;
use crate::visibility::workloads::{icosphere, random_rays};
use crate::visibility::{Ray, NO_ID};

/// Whole traversals, AVX2 against the portable fallback (what a CPU without AVX2/FMA
/// runs): the same answer for every ray, occlusion with and without ignored ids, closest
/// hit to the bit, on an icosphere from inside and outside, with and without a `tmax`.
#[cfg(target_arch = "x86_64")]
#[test]
fn avx2_traversal_matches_portable() {
    if !detect_simd() {
        return;
    }
    let tris = icosphere(4);
    let ids: Vec<u32> = (0..tris.len() as u32).map(|k| k / 2).collect();
    let simd = Bvh::build(&tris, &ids);
    let mut portable = Bvh::build(&tris, &ids);
    portable.simd = false;
    let mut rays = random_rays(3000, 11);
    for (k, r) in rays.iter_mut().enumerate() {
        if k % 3 == 0 {
            r.tmax = 0.7;
        }
    }
    let n = rays.len();
    let ign_occ: Vec<[u32; 2]> = (0..n)
        .map(|k| {
            if k % 2 == 0 {
                [u32::MAX; 2]
            } else {
                [k as u32 % 300, 7]
            }
        })
        .collect();
    let ign_hit: Vec<u32> = (0..n)
        .map(|k| if k % 2 == 0 { u32::MAX } else { k as u32 % 300 })
        .collect();
    let (mut oa, mut ob) = (vec![false; n], vec![false; n]);
    simd.occluded_chunk(&rays, &ign_occ, &mut oa);
    portable.occluded_chunk(&rays, &ign_occ, &mut ob);
    assert_eq!(oa, ob);
    assert!(oa.iter().any(|&o| o) && oa.iter().any(|&o| !o));
    let (mut ha, mut hb) = (vec![None; n], vec![None; n]);
    simd.closest_chunk(&rays, &ign_hit, &mut ha);
    portable.closest_chunk(&rays, &ign_hit, &mut hb);
    let key = |bvh: &Bvh, h: &Option<LeafHit>| {
        h.map(|h| {
            (
                bvh.orig(h.prim),
                h.t.to_bits(),
                h.u.to_bits(),
                h.v.to_bits(),
            )
        })
    };
    let mut hits = 0;
    for k in 0..n {
        assert_eq!(key(&simd, &ha[k]), key(&portable, &hb[k]), "ray {k}");
        hits += ha[k].is_some() as usize;
    }
    assert!(hits > n / 10, "{hits} of {n}");
}

/// A small scene ([`Flat`], no tree): AVX2 against portable to the bit, and against the
/// tree (the same occlusion and hit distance for every ray; ties on a shared edge may pick
/// either triangle).
#[test]
fn flat_small_scenes_match_portable_and_the_tree() {
    let mut tris = icosphere(0);
    let inner: Vec<[DVec3; 3]> = icosphere(0).iter().map(|t| t.map(|v| v * 0.5)).collect();
    tris.extend_from_slice(&inner[..15]);
    assert!(tris.len() <= FLAT_MAX);
    let ids: Vec<u32> = (0..tris.len() as u32).map(|k| k / 3).collect();
    let flat = Bvh::build(&tris, &ids);
    assert!(flat.flat.is_some());
    let mut tree = flat.clone();
    tree.flat = None;
    let mut portable = flat.clone();
    portable.simd = false;
    let mut rays = random_rays(4000, 5);
    for (k, r) in rays.iter_mut().enumerate() {
        if k % 3 == 0 {
            r.tmax = 0.8;
        }
    }
    let n = rays.len();
    let ign2: Vec<[u32; 2]> = (0..n as u32)
        .map(|k| {
            if k % 2 == 0 {
                [u32::MAX; 2]
            } else {
                [k % 12, 3]
            }
        })
        .collect();
    let ign1: Vec<u32> = ign2.iter().map(|g| g[0]).collect();
    let occ = |b: &Bvh| {
        let mut o = vec![false; n];
        b.occluded_chunk(&rays, &ign2, &mut o);
        o
    };
    let hit = |b: &Bvh| {
        let mut h = vec![None; n];
        b.closest_chunk(&rays, &ign1, &mut h);
        h
    };
    let (of, ot, op) = (occ(&flat), occ(&tree), occ(&portable));
    assert_eq!(of, ot);
    assert_eq!(of, op);
    assert!(of.iter().any(|&o| o) && of.iter().any(|&o| !o));
    let (hf, ht, hp) = (hit(&flat), hit(&tree), hit(&portable));
    let key = |b: &Bvh, h: &Option<LeafHit>| {
        h.map(|h| (b.orig(h.prim), h.t.to_bits(), h.u.to_bits(), h.v.to_bits()))
    };
    let mut hits = 0;
    for k in 0..n {
        assert_eq!(key(&flat, &hf[k]), key(&portable, &hp[k]), "ray {k}");
        assert_eq!(
            hf[k].map(|h| h.t.to_bits()),
            ht[k].map(|h| h.t.to_bits()),
            "ray {k}"
        );
        if let Some(h) = hf[k] {
            assert_ne!(flat.id(h.prim), ign1[k]);
            hits += 1;
        }
    }
    assert!(hits > n / 10, "{hits} of {n}");
}

/// The block layout: every node's leaf triangles start a block, every kept triangle sits in
/// exactly one lane with its packed coordinates and id, unused lanes are empty and
/// `NO_ID`, and the padding stays modest (printed for the record).
#[test]
fn leaf_blocks_hold_each_triangle_once() {
    let mut tris = icosphere(4);
    tris[5][1].x = f64::NAN; // left out of the tree
    let ids: Vec<u32> = (0..tris.len() as u32).map(|k| k / 2).collect();
    let bvh = Bvh::build(&tris, &ids);
    let lanes_total = bvh.blocks.len() * 8;
    let mut seen = vec![0u32; tris.len()];
    for p in 0..lanes_total {
        let o = bvh.orig(p as u32);
        let lane = bvh.blocks[p / 8].tri.get(p % 8);
        if o == u32::MAX {
            assert_eq!(bvh.id(p as u32), super::super::NO_ID);
            assert!(lane.iter().all(|c| c.is_nan()));
            continue;
        }
        seen[o as usize] += 1;
        assert_eq!(lane, pack(&tris[o as usize]));
        assert_eq!(bvh.id(p as u32), ids[o as usize]);
    }
    for (k, &n) in seen.iter().enumerate() {
        assert_eq!(n, (k != 5) as u32, "triangle {k}");
    }
    // Every leaf child's triangles lie in its node's blocks, inside the child's box.
    let mut listed = vec![0u32; tris.len()];
    for node in &bvh.nodes {
        assert_eq!(node.base % 8, 0);
        for ch in 0..8 {
            let (lo, hi) = node.bounds(ch);
            if node.imask >> ch & 1 == 1 {
                for c in 0..8 {
                    let (a, b) = bvh.nodes[node.child[ch] as usize].bounds(c);
                    if a[0] <= b[0] {
                        for k in 0..3 {
                            assert!(lo[k] <= a[k] && b[k] <= hi[k], "child box outside its slot");
                        }
                    }
                }
                continue;
            }
            let mut bits = node.child[ch];
            assert!(bits < 1 << 24);
            while bits != 0 {
                let p = (node.base + bits.trailing_zeros()) as usize;
                bits &= bits - 1;
                let o = bvh.orig(p as u32);
                assert_ne!(o, u32::MAX, "a leaf lists an unused lane");
                listed[o as usize] += 1;
                for v in bvh.blocks[p / 8].tri.get(p % 8).chunks(3) {
                    for k in 0..3 {
                        assert!(
                            lo[k] <= v[k] && v[k] <= hi[k],
                            "triangle outside its leaf box"
                        );
                    }
                }
            }
        }
    }
    assert_eq!(listed, seen, "each kept triangle in exactly one leaf");
    let lanes = lanes_total as f64 / (tris.len() - 1) as f64;
    eprintln!(
        "{} triangles in {lanes_total} lanes ({lanes:.2}x)",
        tris.len() - 1
    );
    assert!(lanes < 2.5, "{lanes}");
}

/// The AVX2 node test gives the portable one's hit mask, leaf triangles and entry distances bit
/// for bit on every lane (a swapped `max`/`min` operand shows only as a -0 where the origin lies
/// on a plane, so rays start on child-box corners too, with zero and tiny direction
/// components), empty slots are never hit and a hit lane's entry is >= +0; on every node of an
/// icosphere BVH, for several `tmax`.
#[cfg(target_arch = "x86_64")]
#[test]
fn avx2_node_test_matches_portable() {
    if !detect_simd() {
        return;
    }
    let bvh = Bvh::build(&icosphere(3), &[]);
    let mut rays = random_rays(200, 7);
    for k in 0..3 {
        let mut d = [0.0f32; 3];
        d[k] = if k == 1 { -1.0 } else { 1.0 };
        rays.push(crate::visibility::Ray {
            origin: glam::Vec3::new(0.1, -0.2, 0.05),
            dir: glam::Vec3::from_array(d),
            tmax: f32::INFINITY,
        });
    }
    let dirs = [
        glam::Vec3::new(-1.0, 0.0, 0.0),
        glam::Vec3::new(-0.0, -1.0, 1e-30),
        glam::Vec3::new(1.0, -1.0, -0.0),
        glam::Vec3::new(-0.3, 0.5, -0.8),
    ];
    for (n, node) in bvh.nodes.iter().enumerate().take(100) {
        for i in 0..8 {
            let (lo, hi) = node.bounds(i);
            if lo[0] > hi[0] {
                continue;
            }
            let pick = |k: usize| if (n + i) >> k & 1 == 0 { lo[k] } else { hi[k] };
            for &dir in &dirs {
                rays.push(crate::visibility::Ray {
                    origin: glam::Vec3::new(pick(0), pick(1), pick(2)),
                    dir,
                    tmax: f32::INFINITY,
                });
            }
        }
    }
    let mut hit_lanes = 0;
    for ray in &rays {
        let r = PreparedRay::new(ray.origin, ray.dir, ray.tmax);
        let nr = NodeRay::new(&r);
        for node in &bvh.nodes {
            let occupied = (0..8).fold(0u32, |m, i| {
                let (lo, hi) = node.bounds(i);
                m | ((lo[0] <= hi[0]) as u32) << i
            });
            for tmax in [r.tmax, f32::MAX, 0.5, 0.0] {
                let a = node_test(node, &r, tmax);
                // SAFETY: AVX2 and FMA were detected above.
                #[allow(unsafe_code)]
                let b = unsafe { node_test_avx2(node, &nr, tmax) };
                assert_eq!((a.hits, a.tris), (b.hits, b.tris));
                assert_eq!(a.hits & !occupied, 0, "an empty slot was hit");
                for i in 0..8 {
                    assert_eq!(a.tn[i].to_bits(), b.tn[i].to_bits(), "lane {i}");
                    if a.hits >> i & 1 == 1 {
                        assert_eq!(a.tn[i].to_bits() >> 31, 0, "entry below +0");
                        hit_lanes += 1;
                    }
                }
            }
        }
    }
    eprintln!("{hit_lanes} hit lanes compared");
    assert!(hit_lanes > 5000, "{hit_lanes}");
}

/// The chunked queries trace two rays interleaved, a lane taking the next ray when its own is
/// done: every answer must be the one-ray traversal's to the bit, whatever the run length
/// (one ray, two, three, odd and even), with ignored ids and cut segments, and
/// with rays that finish at once (miss the root) beside ones that walk deep.
#[test]
fn interleaved_chunks_match_one_ray_at_a_time() {
    let tris = icosphere(4);
    let ids: Vec<u32> = (0..tris.len() as u32).map(|k| k / 3).collect();
    let mut rays = random_rays(2000, 5);
    for (k, r) in rays.iter_mut().enumerate() {
        match k % 4 {
            0 => r.tmax = 0.6,
            1 => r.origin *= 4.0,
            _ => {}
        }
    }
    for simd in [false, detect_simd()] {
        let mut bvh = Bvh::build(&tris, &ids);
        bvh.simd = simd;
        assert!(bvh.flat.is_none(), "the tree path is the one under test");
        // Closest hits of a single ray take the one-ray walk, of long runs of these scattered
        // rays the interleaved one: both are compared below.
        assert!(coherent(&bvh, &rays[..1]) && !coherent(&bvh, &rays[..7]));
        let ig1: Vec<u32> = (0..rays.len() as u32)
            .map(|k| if k % 3 == 0 { NO_ID } else { k % 400 })
            .collect();
        let ig2: Vec<[u32; 2]> = ig1.iter().map(|&a| [a, a / 2]).collect();
        let (mut at, mut hits, mut occluded) = (0, 0, 0);
        for len in [1, 2, 3, 4, 7, 64, 300, 1000].into_iter().cycle() {
            if at >= rays.len() {
                break;
            }
            let end = (at + len).min(rays.len());
            let (r, i1, i2) = (&rays[at..end], &ig1[at..end], &ig2[at..end]);
            // Outputs start at wrong answers (no hit lies at t = -1), so a slot left
            // unwritten fails.
            let mut occ: Vec<bool> = (0..r.len())
                .map(|k| !bvh.occluded(&PreparedRay::new(r[k].origin, r[k].dir, r[k].tmax), i2[k]))
                .collect();
            let wrong = LeafHit {
                prim: 0,
                t: -1.0,
                u: 0.0,
                v: 0.0,
            };
            let mut hit = vec![Some(wrong); r.len()];
            bvh.occluded_chunk(r, i2, &mut occ);
            bvh.closest_chunk(r, i1, &mut hit);
            for k in 0..r.len() {
                let pr = PreparedRay::new(r[k].origin, r[k].dir, r[k].tmax);
                assert_eq!(occ[k], bvh.occluded(&pr, i2[k]), "ray {}", at + k);
                let bits = |h: Option<LeafHit>| {
                    h.map(|h| (h.prim, h.t.to_bits(), h.u.to_bits(), h.v.to_bits()))
                };
                assert_eq!(
                    bits(hit[k]),
                    bits(bvh.closest(&pr, i1[k])),
                    "ray {}",
                    at + k
                );
                hits += hit[k].is_some() as usize;
                occluded += occ[k] as usize;
            }
            at = end;
        }
        assert!(
            hits > 300 && occluded > 300,
            "{hits} hits, {occluded} occluded"
        );
    }
}

/// Rays straight through the shared vertices of a grid of unit squares: every edge function
/// of the triangles around the vertex is exactly zero in f32, so the AVX2 triangle test hands
/// every such lane to the scalar test (its f64 fallback), and only that fallback can find the
/// hit. Each ray must hit at `t = 1` on every path (tree and flat, AVX2 and portable), down
/// each of the three axes and both ways, so the fallback runs on the ray's own axis.
#[test]
fn rays_through_shared_vertices_hit_on_every_path() {
    let p = |i: usize, j: usize, axis: usize| {
        let (a, b) = (i as f64, j as f64);
        match axis {
            0 => DVec3::new(0.0, a, b),
            1 => DVec3::new(b, 0.0, a),
            _ => DVec3::new(a, b, 0.0),
        }
    };
    for n in [3, 8] {
        for axis in 0..3 {
            let tris: Vec<[DVec3; 3]> = (0..n * n)
                .flat_map(|k| {
                    let (i, j) = (k % n, k / n);
                    let q = |di, dj| p(i + di, j + dj, axis);
                    [[q(0, 0), q(1, 0), q(1, 1)], [q(0, 0), q(1, 1), q(0, 1)]]
                })
                .collect();
            let ids: Vec<u32> = (0..tris.len() as u32).collect();
            let bvh = Bvh::build(&tris, &ids);
            assert_eq!(bvh.flat.is_some(), n == 3, "small grids take the flat path");
            let mut portable = bvh.clone();
            portable.simd = false;
            let mut rays = Vec::new();
            for k in 0..(n + 1) * (n + 1) {
                let v = p(k % (n + 1), k / (n + 1), axis);
                for side in [1.0, -1.0] {
                    let e = DVec3::from_array(std::array::from_fn(|c| (c == axis) as u8 as f64));
                    rays.push(Ray {
                        origin: (v + e * side).as_vec3(),
                        dir: (-e * side).as_vec3(),
                        tmax: f32::INFINITY,
                    });
                }
            }
            let m = rays.len();
            for b in [&bvh, &portable] {
                let mut occ = vec![false; m];
                b.occluded_chunk(&rays, &vec![[NO_ID; 2]; m], &mut occ);
                assert!(occ.iter().all(|&o| o), "n {n} axis {axis} simd {}", b.simd);
                let mut hits = vec![None; m];
                b.closest_chunk(&rays, &vec![NO_ID; m], &mut hits);
                for (k, h) in hits.iter().enumerate() {
                    let t = h.map(|h| h.t);
                    assert_eq!(t, Some(1.0), "ray {k}, n {n} axis {axis} simd {}", b.simd);
                }
            }
        }
    }
}
