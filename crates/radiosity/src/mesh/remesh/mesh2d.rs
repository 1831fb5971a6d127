//! Steps 4-7 of [`super`]'s method: a planar region's loops (2-D, simplified and resampled)
//! meshed into core quads, band triangles and band quads, the best of several core grids.

// `!(x > 0.0)` is meant: it rejects NaN as well, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The node map is filled with a fallible insert between the lookup and the store.
#![allow(clippy::map_entry)]

use super::{dist, seg_dist, tri_area, CLEARANCES, GRID_PHASES, MIN_ANGLE_DEG, QUAD_ANGLES_DEG};
use crate::mesh::polygon;
use spade::{
    AngleLimit, ConstrainedDelaunayTriangulation, Point2, RefinementParameters, Triangulation,
};
use std::collections::HashMap;

/// A 2-D mesh: points and elements (indices into them, counter-clockwise).
type Mesh2 = (Vec<[f64; 2]>, Vec<Vec<u32>>);

/// Steps 4-6 of the module docs, tried with the core grid at each of [`GRID_PHASES`] and
/// [`CLEARANCES`]: the mesh kept is the one with the fewest elements among those whose
/// smallest angle reaches [`MIN_ANGLE_DEG`] (or, when none does, the largest smallest angle).
pub(super) fn mesh_2d(loops: &[Vec<[f64; 2]>], h: f64, size: f64) -> Option<Mesh2> {
    let (lo, hi) = bounds(loops);
    if !(h.is_finite() && (hi[0] - lo[0]) > 2.0 * h && (hi[1] - lo[1]) > 2.0 * h) {
        return mesh_2d_with(loops, h, size, None);
    }
    let mut best: Option<((f64, usize), Mesh2)> = None;
    for clear in CLEARANCES {
        for phase in GRID_PHASES
            .iter()
            .flat_map(|&x| GRID_PHASES.map(|y| [x, y]))
        {
            let Some(m) = mesh_2d_with(loops, h, size, Some((phase, clear))) else {
                continue;
            };
            let angle = smallest_angle(&m).min(MIN_ANGLE_DEG);
            let key = (angle, m.1.len());
            let better = match &best {
                None => true,
                Some(((a, n), _)) => angle > *a || (angle == *a && key.1 < *n),
            };
            if better {
                best = Some((key, m));
            }
        }
    }
    best.map(|(_, m)| m)
}

/// The bounding box of the loops.
fn bounds(loops: &[Vec<[f64; 2]>]) -> ([f64; 2], [f64; 2]) {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for q in loops.iter().flatten() {
        for k in 0..2 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    (lo, hi)
}

/// The smallest corner angle of a 2-D mesh's elements (degrees).
fn smallest_angle((points, elements): &Mesh2) -> f64 {
    let mut min: f64 = 180.0;
    for e in elements {
        let m = e.len();
        for k in 0..m {
            min = min.min(corner_deg(
                points[e[(k + m - 1) % m] as usize],
                points[e[k] as usize],
                points[e[(k + 1) % m] as usize],
            ));
        }
    }
    min
}

/// [`mesh_2d`] with one core grid (its phase in cells and clearance in `h`), or none.
fn mesh_2d_with(
    loops: &[Vec<[f64; 2]>],
    h: f64,
    size: f64,
    grid: Option<([f64; 2], f64)>,
) -> Option<Mesh2> {
    let segs: Vec<([f64; 2], [f64; 2])> = loops
        .iter()
        .flat_map(|lp| (0..lp.len()).map(move |k| (lp[k], lp[(k + 1) % lp.len()])))
        .collect();
    // Inner quads: grid cells inside with clearance.
    let (mut origin, mut core) = ([0.0; 2], HashMap::new());
    if let Some((phase, clear)) = grid {
        let (lo, hi) = bounds(loops);
        (origin, core) = core_cells(loops, &segs, lo, hi, h, phase, clear);
    }
    let node = |i: i64, j: i64| [origin[0] + i as f64 * h, origin[1] + j as f64 * h];
    let norm = |q: [f64; 2]| {
        let f = |x: f64| if x.abs() < 1e-30 * size { 0.0 } else { x };
        Point2::new(f(q[0]), f(q[1]))
    };
    let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
        ConstrainedDelaunayTriangulation::new();
    for lp in loops {
        let hs: Vec<_> = lp
            .iter()
            .map(|q| cdt.insert(norm(*q)).ok())
            .collect::<Option<_>>()?;
        for k in 0..hs.len() {
            let (a, b) = (hs[k], hs[(k + 1) % hs.len()]);
            if a != b && !cdt.exists_constraint(a, b) {
                cdt.try_add_constraint(a, b);
            }
        }
    }
    // Core outline: cell edges with a non-core cell on the other side.
    let mut node_handle: HashMap<(i64, i64), spade::handles::FixedVertexHandle> = HashMap::new();
    let mut cells: Vec<(i64, i64)> = core.keys().copied().collect();
    cells.sort_unstable();
    for &(i, j) in &cells {
        for (di, dj, e0, e1) in [
            (0, -1, (0, 0), (1, 0)),
            (1, 0, (1, 0), (1, 1)),
            (0, 1, (1, 1), (0, 1)),
            (-1, 0, (0, 1), (0, 0)),
        ] {
            if core.contains_key(&(i + di, j + dj)) {
                continue;
            }
            let mut h_of = |c: (i64, i64)| -> Option<spade::handles::FixedVertexHandle> {
                if let Some(v) = node_handle.get(&c) {
                    return Some(*v);
                }
                let v = cdt.insert(norm(node(c.0, c.1))).ok()?;
                node_handle.insert(c, v);
                Some(v)
            };
            let a = h_of((i + e0.0, j + e0.1))?;
            let b = h_of((i + e1.0, j + e1.1))?;
            if a != b && !cdt.exists_constraint(a, b) {
                cdt.try_add_constraint(a, b);
            }
        }
    }
    // Interior grid nodes (not on the outline) of the core.
    for &(i, j) in &cells {
        for c in [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)] {
            if !node_handle.contains_key(&c) {
                let v = cdt.insert(norm(node(c.0, c.1))).ok()?;
                node_handle.insert(c, v);
            }
        }
    }
    let in_core = |p: [f64; 2]| {
        if core.is_empty() {
            return false;
        }
        let i = ((p[0] - origin[0]) / h).floor() as i64;
        let j = ((p[1] - origin[1]) / h).floor() as i64;
        core.contains_key(&(i, j))
    };
    let band = |p: [f64; 2]| polygon::inside(loops, p) && !in_core(p);
    let start_vertices = cdt.num_vertices();
    let mut params = RefinementParameters::<f64>::new()
        .with_angle_limit(AngleLimit::from_deg(MIN_ANGLE_DEG))
        .keep_constraint_edges()
        .exclude_outer_faces(true)
        .with_max_additional_vertices(20 * start_vertices + 1000);
    if h.is_finite() {
        params = params
            .with_max_allowed_area(0.5 * h * h)
            .with_min_required_area(1e-6 * h * h);
    }
    cdt.refine(params);
    // Steps 5-6 together: band triangles are paired into quads whose sides are at most h (the
    // shared edge is the quad's diagonal and may be longer: splitting it first would rule out
    // an h x h quad), then the edges longer than h of the triangles left unpaired are split at
    // their midpoints, and again, until none is.
    let long = |a: [f64; 2], b: [f64; 2]| h.is_finite() && dist(a, b) > h * (1.0 + 1e-9);
    type Tri = ([usize; 3], [[f64; 2]; 3], Vec<[f64; 2]>);
    let mut rounds = 0;
    let (tris, pairs) = loop {
        // Band triangles: vertex indices, positions, midpoints of their long free edges.
        let mut tris: Vec<Tri> = Vec::new();
        let mut tri_of_face: HashMap<usize, usize> = HashMap::new();
        for face in cdt.inner_faces() {
            let p = face.positions().map(|q| [q.x, q.y]);
            if !band(centroid3(p)) || tri_area(p[0], p[1], p[2]) <= 0.0 {
                continue;
            }
            let mut mids = Vec::new();
            for e in face.adjacent_edges() {
                let (a, b) = (e.from().position(), e.to().position());
                if !e.as_undirected().is_constraint_edge() && long([a.x, a.y], [b.x, b.y]) {
                    mids.push([(a.x + b.x) / 2.0, (a.y + b.y) / 2.0]);
                }
            }
            tri_of_face.insert(face.fix().index(), tris.len());
            tris.push((face.vertices().map(|v| v.fix().index()), p, mids));
        }
        let mut candidates: Vec<(f64, usize, usize, [usize; 4])> = Vec::new();
        for face in cdt.inner_faces() {
            let Some(&ta) = tri_of_face.get(&face.fix().index()) else {
                continue;
            };
            for e in face.adjacent_edges() {
                if e.as_undirected().is_constraint_edge() {
                    continue;
                }
                let Some(other) = e.rev().face().as_inner() else {
                    continue;
                };
                let Some(&tb) = tri_of_face.get(&other.fix().index()) else {
                    continue;
                };
                if tb <= ta {
                    continue;
                }
                // Quad: a -> (opposite in other) -> b -> (opposite in face), with e = a -> b.
                let (a, b) = (e.from().fix().index(), e.to().fix().index());
                let opp = |t: usize| {
                    (0..3)
                        .find(|&k| tris[t].0[k] != a && tris[t].0[k] != b)
                        .map(|k| (tris[t].0[k], tris[t].1[k]))
                };
                let (Some(c), Some(d)) = (opp(ta), opp(tb)) else {
                    continue;
                };
                let (pa, pb) = (e.from().position(), e.to().position());
                // Face (a, b, c) is CCW; the quad is a, d, b, c.
                let q = [(a, [pa.x, pa.y]), d, (b, [pb.x, pb.y]), c];
                let qp = q.map(|x| x.1);
                if (0..4).any(|k| long(qp[k], qp[(k + 1) % 4])) {
                    continue;
                }
                if let Some(score) = quad_score(&qp) {
                    candidates.push((score, ta, tb, q.map(|x| x.0)));
                }
            }
        }
        let pairs = pair_triangles(tris.len(), candidates);
        let mut paired = vec![false; tris.len()];
        for &(a, b, _) in &pairs {
            paired[a] = true;
            paired[b] = true;
        }
        let mut mids: Vec<[f64; 2]> = (0..tris.len())
            .filter(|&k| !paired[k])
            .flat_map(|k| tris[k].2.iter().copied())
            .collect();
        mids.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
        mids.dedup();
        rounds += 1;
        if mids.is_empty()
            || rounds > 40
            || cdt.num_vertices() + mids.len() > 50 * start_vertices + 100_000
        {
            break (tris, pairs);
        }
        for m in mids {
            cdt.insert(norm(m)).ok()?;
        }
    };
    // Output: every CDT vertex used by an element.
    let mut index: HashMap<usize, u32> = HashMap::new();
    let mut points: Vec<[f64; 2]> = Vec::new();
    let mut id = |v: usize, p: [f64; 2], points: &mut Vec<[f64; 2]>| {
        *index.entry(v).or_insert_with(|| {
            points.push(p);
            (points.len() - 1) as u32
        })
    };
    let mut elements: Vec<Vec<u32>> = Vec::new();
    for &(i, j) in &cells {
        let q: Vec<u32> = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)]
            .iter()
            .map(|c| {
                let v = node_handle[c];
                let p = cdt.vertex(v).position();
                id(v.index(), [p.x, p.y], &mut points)
            })
            .collect();
        elements.push(q);
    }
    // Paired band triangles as quads, then the unpaired ones.
    let mut paired = vec![false; tris.len()];
    let mut position: HashMap<usize, [f64; 2]> = HashMap::new();
    for (vs, p, _) in &tris {
        for k in 0..3 {
            position.insert(vs[k], p[k]);
        }
    }
    for (ta, tb, q) in pairs {
        paired[ta] = true;
        paired[tb] = true;
        elements.push(
            q.iter()
                .map(|&v| id(v, position[&v], &mut points))
                .collect(),
        );
    }
    for (k, (vs, p, _)) in tris.iter().enumerate() {
        if !paired[k] {
            elements.push((0..3).map(|i| id(vs[i], p[i], &mut points)).collect());
        }
    }
    Some((points, elements))
}

/// Chooses which band triangle pairs become quads (step 6): a matching over the candidate pairs
/// `(score, a, b, quad)` (lower score: better shaped). Greedy by fewest free partners first
/// (ties: the best-shaped pair), which leaves fewer triangles unpaired than taking the
/// best-shaped pairs first: a triangle with one possible partner gets it before a neighbour
/// with other choices takes it.
fn pair_triangles(
    n: usize,
    candidates: Vec<(f64, usize, usize, [usize; 4])>,
) -> Vec<(usize, usize, [usize; 4])> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, &(_, a, b, _)) in candidates.iter().enumerate() {
        adj[a].push(k);
        adj[b].push(k);
    }
    let other = |k: usize, t: usize| {
        let (_, a, b, _) = candidates[k];
        if a == t {
            b
        } else {
            a
        }
    };
    let mut taken = vec![false; n];
    let free = |t: usize, taken: &[bool]| adj[t].iter().filter(|&&k| !taken[other(k, t)]).count();
    let mut heap: BinaryHeap<Reverse<(usize, usize)>> = (0..n)
        .filter(|&t| !adj[t].is_empty())
        .map(|t| Reverse((adj[t].len(), t)))
        .collect();
    let mut out = Vec::new();
    while let Some(Reverse((d, t))) = heap.pop() {
        if taken[t] {
            continue;
        }
        let now = free(t, &taken);
        if now == 0 {
            continue;
        }
        if now != d {
            heap.push(Reverse((now, t)));
            continue;
        }
        // The partner with the fewest free partners of its own, then the best shape.
        let best = adj[t]
            .iter()
            .copied()
            .filter(|&k| !taken[other(k, t)])
            .min_by(|&x, &y| {
                let (ox, oy) = (other(x, t), other(y, t));
                free(ox, &taken)
                    .cmp(&free(oy, &taken))
                    .then(candidates[x].0.total_cmp(&candidates[y].0))
                    .then(x.cmp(&y))
            });
        let Some(k) = best else { continue };
        let o = other(k, t);
        taken[t] = true;
        taken[o] = true;
        let (_, a, b, q) = candidates[k];
        out.push((a, b, q));
        for u in [t, o] {
            for &kk in &adj[u] {
                let v = other(kk, u);
                if !taken[v] {
                    heap.push(Reverse((free(v, &taken), v)));
                }
            }
        }
    }
    out
}

/// The core quads of [`mesh_2d`] for the grid of pitch `h` over the box `lo..hi`, shifted by
/// `phase` cells: cells inside the loops and at least `clear` `h` from every boundary
/// segment. Returns the grid origin and the cells (none for a grid over 4e7 cells).
fn core_cells(
    loops: &[Vec<[f64; 2]>],
    segs: &[([f64; 2], [f64; 2])],
    lo: [f64; 2],
    hi: [f64; 2],
    h: f64,
    phase: [f64; 2],
    clear: f64,
) -> ([f64; 2], HashMap<(i64, i64), ()>) {
    let mut core = HashMap::new();
    let nx = ((hi[0] - lo[0]) / h).ceil() + 1.0;
    let ny = ((hi[1] - lo[1]) / h).ceil() + 1.0;
    let origin = [
        (lo[0] + hi[0]) / 2.0 - (nx / 2.0 - phase[0]) * h,
        (lo[1] + hi[1]) / 2.0 - (ny / 2.0 - phase[1]) * h,
    ];
    if nx * ny > 4e7 {
        return (origin, core);
    }
    let (nx, ny) = (nx as i64, ny as i64);
    let clear = clear * h;
    // Cells too close to some boundary segment.
    let mut near: std::collections::HashSet<(i64, i64)> = Default::default();
    for (a, b) in segs {
        let i0 = (((a[0].min(b[0]) - clear - origin[0]) / h).floor() as i64).max(0);
        let i1 = (((a[0].max(b[0]) + clear - origin[0]) / h).floor() as i64).min(nx - 1);
        let j0 = (((a[1].min(b[1]) - clear - origin[1]) / h).floor() as i64).max(0);
        let j1 = (((a[1].max(b[1]) + clear - origin[1]) / h).floor() as i64).min(ny - 1);
        for i in i0..=i1 {
            for j in j0..=j1 {
                let c0 = [origin[0] + i as f64 * h, origin[1] + j as f64 * h];
                if seg_box_dist(*a, *b, c0, h) < clear {
                    near.insert((i, j));
                }
            }
        }
    }
    for i in 0..nx {
        for j in 0..ny {
            if near.contains(&(i, j)) {
                continue;
            }
            let c = [
                origin[0] + (i as f64 + 0.5) * h,
                origin[1] + (j as f64 + 0.5) * h,
            ];
            if polygon::inside(loops, c) {
                core.insert((i, j), ());
            }
        }
    }
    (origin, core)
}

fn centroid3(p: [[f64; 2]; 3]) -> [f64; 2] {
    [
        (p[0][0] + p[1][0] + p[2][0]) / 3.0,
        (p[0][1] + p[1][1] + p[2][1]) / 3.0,
    ]
}

/// The angle at corner `b` between `b -> a` and `b -> c` (degrees).
fn corner_deg(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    let (u, v) = ([a[0] - b[0], a[1] - b[1]], [c[0] - b[0], c[1] - b[1]]);
    let cos = (u[0] * v[0] + u[1] * v[1])
        / ((u[0].hypot(u[1])) * (v[0].hypot(v[1]))).max(f64::MIN_POSITIVE);
    cos.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Worst deviation of a quad's angles from 90 degrees, if it is convex with every angle in
/// [`QUAD_ANGLES_DEG`].
fn quad_score(q: &[[f64; 2]; 4]) -> Option<f64> {
    let mut worst: f64 = 0.0;
    for k in 0..4 {
        let (a, b, c) = (q[(k + 3) % 4], q[k], q[(k + 1) % 4]);
        // Convex (counter-clockwise): the turn a -> b -> c is to the left.
        let turn = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]);
        if turn <= 0.0 {
            return None;
        }
        let ang = corner_deg(a, b, c);
        if ang < QUAD_ANGLES_DEG.0 || ang > QUAD_ANGLES_DEG.1 {
            return None;
        }
        worst = worst.max((ang - 90.0).abs());
    }
    Some(worst)
}

/// Distance from segment `a b` to the axis-aligned square with lower corner `c0` and side `s`.
fn seg_box_dist(a: [f64; 2], b: [f64; 2], c0: [f64; 2], s: f64) -> f64 {
    let inside =
        |p: [f64; 2]| p[0] >= c0[0] && p[0] <= c0[0] + s && p[1] >= c0[1] && p[1] <= c0[1] + s;
    if inside(a) || inside(b) {
        return 0.0;
    }
    let corners = [
        c0,
        [c0[0] + s, c0[1]],
        [c0[0] + s, c0[1] + s],
        [c0[0], c0[1] + s],
    ];
    let mut d = f64::INFINITY;
    for k in 0..4 {
        let (p, q) = (corners[k], corners[(k + 1) % 4]);
        if segments_cross(a, b, p, q) {
            return 0.0;
        }
        d = d
            .min(seg_dist(p, a, b))
            .min(seg_dist(a, p, q))
            .min(seg_dist(b, p, q));
    }
    d
}

fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let o = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    };
    let (d1, d2) = (o(c, d, a), o(c, d, b));
    let (d3, d4) = (o(a, b, c), o(a, b, d));
    (d1 > 0.0) != (d2 > 0.0) && (d3 > 0.0) != (d4 > 0.0)
}
