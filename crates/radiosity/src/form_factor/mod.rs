//! View (form) factors between elements: F_ij is the fraction of the energy leaving element i
//! that arrives at element j. Reciprocity: A_i F_ij = A_j F_ji; in a closed scene every row
//! sums to 1.
//!
//! One file per method, each behind the [`FormFactorMethod`] trait, which gives one row or one
//! column on demand (for the hemicube and progressive refinement) as well as the whole matrix.
//!
//! - [`analytic`]: closed-form and contour-integral kernels (polygon to polygon, point to polygon).
//! - [`exact`]: analytic factors times a ray-traced visible fraction (`exact`).
//! - [`adaptive`]: the same with adaptive refinement of partial visibility (`adaptive`).
//! - [`hemicube`]: Cohen & Greenberg hemicubes (item-buffer rasterisation, culling) (`hemicube`).
//! - [`shaft`]: shaft culling and stratified shadow rays between two elements.
//! - [`sparse`]: the matrix as compressed sparse rows above a threshold, row by row.
//!
//! Choosing a method by name is one `match` in [`method_by_name`]; [`group_by_object`] turns
//! element factors into area-weighted object-to-object factors.

pub mod adaptive;
pub mod analytic;
pub mod exact;
pub mod hemicube;
pub mod shaft;
pub mod sparse;

pub use adaptive::{Adaptive, AdaptiveParams};
pub use exact::{Exact, ExactParams};
pub use hemicube::{Hemicube, HemicubeParams};
pub use shaft::Occluders;

use crate::error::{Error, Result};
use crate::ids::ElementId;
use crate::mesh::Mesh;
use crate::progress::Progress;

/// A dense row-major `n x n` matrix of form factors, `f32`.
#[derive(Clone, Debug, PartialEq)]
pub struct FormFactorMatrix {
    /// Size.
    pub n: usize,
    /// `data[i * n + j]` = F_ij.
    pub data: Vec<f32>,
}

impl FormFactorMatrix {
    /// Bytes a dense `n x n` `f32` matrix needs.
    pub fn bytes_for(n: usize) -> u128 {
        (n as u128) * (n as u128) * 4
    }

    /// Allocates a zero matrix, refusing one above `limit_bytes`.
    pub fn zeros(n: usize, limit_bytes: u128) -> Result<Self> {
        let need = Self::bytes_for(n);
        if need > limit_bytes {
            return Err(Error::TooLarge {
                what: format!("a dense {n} x {n} form-factor matrix"),
                needed_mib: need as f64 / (1024.0 * 1024.0),
                limit_mib: limit_bytes as f64 / (1024.0 * 1024.0),
                hint: "use fewer elements, raise the memory limit, or a method that never stores \
                       the matrix (progressive refinement with hemicubes, Monte Carlo, \
                       hierarchical radiosity)"
                    .into(),
            });
        }
        Ok(FormFactorMatrix {
            n,
            data: vec![0.0; n * n],
        })
    }

    /// Row i.
    #[inline]
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.n..(i + 1) * self.n]
    }

    /// F_ij.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f32 {
        self.data[i * self.n + j]
    }
}

/// Default memory limit for a dense matrix: 4 GiB.
pub const DEFAULT_MATRIX_LIMIT_BYTES: u128 = 4 << 30;

/// A way of computing form factors between the elements of one mesh.
pub trait FormFactorMethod: Sync {
    /// The method's name, as given to `--form-factors`.
    fn name(&self) -> &'static str;

    /// Number of elements.
    fn len(&self) -> usize;

    /// Whether there are no elements.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Area of element i (for reciprocity).
    fn area(&self, i: ElementId) -> f64;

    /// Row i: `out[j]` = F_ij for every j.
    fn row(&self, i: ElementId, out: &mut [f32]);

    /// Column j: `out[i]` = F_ij for every i, from row j and reciprocity
    /// (F_ij = A_j F_ji / A_i).
    fn column(&self, j: ElementId, out: &mut [f32]) {
        self.row(j, out);
        let aj = self.area(j);
        for (i, f) in out.iter_mut().enumerate() {
            *f = (aj * *f as f64 / self.area(ElementId::from(i))) as f32;
        }
    }

    /// The whole matrix, rows in parallel, refusing sizes above `limit_bytes`.
    fn matrix(&self, limit_bytes: u128, progress: &dyn Progress) -> Result<FormFactorMatrix> {
        use rayon::prelude::*;
        let n = self.len();
        let mut m = FormFactorMatrix::zeros(n, limit_bytes)?;
        progress.start("form factors", n as u64);
        if n > 0 {
            m.data.par_chunks_mut(n).enumerate().for_each(|(i, row)| {
                if progress.cancelled() {
                    return;
                }
                self.row(ElementId::from(i), row);
                progress.inc(1);
            });
        }
        progress.finish();
        crate::progress::check(progress)?;
        Ok(m)
    }
}

/// Names of the form-factor methods, as given to `--form-factors`.
pub const METHOD_NAMES: &[&str] = &["exact", "adaptive", "hemicube"];

/// Settings of every method; each method reads its own.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MethodSettings {
    /// For `exact`.
    pub exact: ExactParams,
    /// For `adaptive`.
    pub adaptive: AdaptiveParams,
    /// For `hemicube`.
    pub hemicube: HemicubeParams,
}

/// The method of the given name over a mesh and its occluders.
pub fn method_by_name<'a>(
    name: &str,
    mesh: &'a Mesh,
    occ: &'a Occluders,
    settings: &MethodSettings,
) -> Result<Box<dyn FormFactorMethod + 'a>> {
    Ok(match name {
        "exact" => Box::new(Exact::new(mesh, occ, settings.exact)),
        "adaptive" => Box::new(Adaptive::new(mesh, occ, settings.adaptive)),
        "hemicube" => Box::new(Hemicube::new(mesh, settings.hemicube)?),
        _ => {
            return Err(Error::UnknownName {
                kind: "form-factor method",
                name: name.to_string(),
                valid: METHOD_NAMES.join(", "),
            })
        }
    })
}

/// Form factors between groups of elements (objects).
#[derive(Clone, Debug, PartialEq)]
pub struct GroupedFactors {
    /// Group names, in order of first appearance.
    pub names: Vec<String>,
    /// Group areas.
    pub areas: Vec<f64>,
    /// `matrix[a][b]` = F from group a to group b.
    pub matrix: Vec<Vec<f64>>,
}

/// Area-weighted object-to-object factors F_AB = sum_{i in A} A_i sum_{j in B} F_ij / A_A,
/// streaming rows in parallel (memory O(n) per thread; no element matrix is stored).
pub fn group_by_object(
    method: &dyn FormFactorMethod,
    mesh: &Mesh,
    progress: &dyn Progress,
) -> GroupedFactors {
    use rayon::prelude::*;
    let n = mesh.len();
    let k = mesh.objects.len();
    let object_of: Vec<usize> = (0..n)
        .map(|e| mesh.object(ElementId::from(e)).index())
        .collect();
    progress.start("form factors", n as u64);
    // Rows in fixed runs, each run's sums per (row object, column object) kept in row order and
    // added up in that order: the same bits for any thread count.
    const RUN: usize = 64;
    let runs: Vec<Vec<(usize, Vec<f64>)>> = (0..n.div_ceil(RUN))
        .into_par_iter()
        .map_init(
            || vec![0.0f32; n],
            |row, r| {
                let mut out: Vec<(usize, Vec<f64>)> = Vec::new();
                for i in r * RUN..((r + 1) * RUN).min(n) {
                    if progress.cancelled() {
                        break; // the caller checks `progress.cancelled()`
                    }
                    method.row(ElementId::from(i), row);
                    let a = object_of[i];
                    if out.last().is_none_or(|(b, _)| *b != a) {
                        out.push((a, vec![0.0f64; k]));
                    }
                    let acc = &mut out.last_mut().expect("pushed above").1;
                    let ai = mesh.area[i];
                    for (j, f) in row.iter().enumerate() {
                        acc[object_of[j]] += ai * *f as f64;
                    }
                    progress.inc(1);
                }
                out
            },
        )
        .collect();
    let mut sums = vec![0.0f64; k * k];
    for (a, v) in runs.into_iter().flatten() {
        for (b, x) in v.into_iter().enumerate() {
            sums[a * k + b] += x;
        }
    }
    progress.finish();
    let mut areas = vec![0.0; k];
    for (e, a) in object_of.iter().enumerate() {
        areas[*a] += mesh.area[e];
    }
    let matrix = (0..k)
        .map(|a| {
            (0..k)
                .map(|b| {
                    if areas[a] > 0.0 {
                        sums[a * k + b] / areas[a]
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    GroupedFactors {
        names: mesh.objects.iter().map(|o| o.name.clone()).collect(),
        areas,
        matrix,
    }
}

/// Groups a stored element matrix by object (see [`group_by_object`]).
pub fn group_matrix_by_object(m: &FormFactorMatrix, mesh: &Mesh) -> GroupedFactors {
    let k = mesh.objects.len();
    let mut sums = vec![0.0f64; k * k];
    let mut areas = vec![0.0; k];
    for i in 0..m.n {
        let a = mesh.object(ElementId::from(i)).index();
        areas[a] += mesh.area[i];
        for (j, f) in m.row(i).iter().enumerate() {
            let b = mesh.object(ElementId::from(j)).index();
            sums[a * k + b] += mesh.area[i] * *f as f64;
        }
    }
    GroupedFactors {
        names: mesh.objects.iter().map(|o| o.name.clone()).collect(),
        matrix: (0..k)
            .map(|a| {
                (0..k)
                    .map(|b| {
                        if areas[a] > 0.0 {
                            sums[a * k + b] / areas[a]
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect(),
        areas,
    }
}

/// Result of [`object_factors_refined`].
#[derive(Clone, Debug)]
pub struct Refined {
    /// The object factors of the finest level.
    pub factors: GroupedFactors,
    /// Elements of the finest mesh.
    pub elements: usize,
    /// Largest change of any object factor between the last two levels.
    pub change: f64,
    /// Whether the change fell below the tolerance.
    pub converged: bool,
}

/// Object-to-object factors refined until accurate: the mesh is refined (about 4x the elements
/// each level, starting from one element per surface) until no object factor changes by more
/// than `tolerance` (absolute) between two levels, or the next level would exceed
/// `max_elements`. The user asking for object factors never has to pick a mesh.
pub fn object_factors_refined(
    scene: &crate::scene::Scene,
    method: &str,
    settings: &MethodSettings,
    tolerance: f64,
    max_elements: usize,
    progress: &dyn Progress,
) -> Result<Refined> {
    use crate::mesh::MeshParams;
    let mut mesh = Mesh::subdivide(scene, MeshParams::Coarse)?;
    let occ = Occluders::from_mesh(&mesh);
    let mut prev = group_by_object(
        method_by_name(method, &mesh, &occ, settings)?.as_ref(),
        &mesh,
        progress,
    );
    crate::progress::check(progress)?;
    let mut change = f64::INFINITY;
    loop {
        let target = (mesh.len() * 4).max(16);
        if target > max_elements {
            break;
        }
        let next = Mesh::subdivide(scene, MeshParams::Elements(target))?;
        if next.len() <= mesh.len() {
            break;
        }
        mesh = next;
        let cur = group_by_object(
            method_by_name(method, &mesh, &occ, settings)?.as_ref(),
            &mesh,
            progress,
        );
        crate::progress::check(progress)?;
        change = prev
            .matrix
            .iter()
            .flatten()
            .zip(cur.matrix.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        prev = cur;
        if change <= tolerance {
            break;
        }
    }
    Ok(Refined {
        factors: prev,
        elements: mesh.len(),
        converged: change <= tolerance,
        change,
    })
}
