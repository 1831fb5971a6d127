//! The form-factor matrix in compressed sparse rows, keeping the factors above a threshold,
//! without ever storing the dense matrix.
//!
//! Method: rows are computed in parallel with [`FormFactorMethod::row`] (one `n`-float buffer
//! per worker) and only the entries `F_ij > min_factor` are kept. For `exact` and `adaptive` a
//! row equals the stored matrix's row to the bit (the pair is evaluated in canonical order), for
//! `hemicube` the matrix is made of rows, so the kept entries are exactly the dense ones.
//!
//! Parameters: `min_factor` (>= 0; 0 keeps every non-zero factor). Cost: the row evaluations of
//! the method (for `exact`, twice the pair evaluations of the symmetric dense matrix, since each
//! pair is seen from both rows); memory `8 nnz + 8 n` bytes plus one row per worker.
//! Cancellation: rows stop between rows once the progress is cancelled.

use super::FormFactorMethod;
use crate::error::{Error, Result};
use crate::ids::ElementId;
use crate::progress::Progress;
use rayon::prelude::*;

/// Compressed sparse rows: row `i` holds `indices[indptr[i]..indptr[i + 1]]` (ascending
/// columns) with values `data[..]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SparseFactors {
    /// Rows (= columns).
    pub n: usize,
    /// `n + 1` offsets into `indices` and `data`.
    pub indptr: Vec<u64>,
    /// Column of every kept entry.
    pub indices: Vec<u32>,
    /// F_ij of every kept entry.
    pub data: Vec<f32>,
}

impl SparseFactors {
    /// F_ij (0 when not kept).
    pub fn get(&self, i: usize, j: usize) -> f32 {
        let (a, b) = (self.indptr[i] as usize, self.indptr[i + 1] as usize);
        match self.indices[a..b].binary_search(&(j as u32)) {
            Ok(k) => self.data[a + k],
            Err(_) => 0.0,
        }
    }
}

/// The factors of `method` above `min_factor`, as sparse rows.
pub fn sparse_matrix(
    method: &dyn FormFactorMethod,
    min_factor: f64,
    progress: &dyn Progress,
) -> Result<SparseFactors> {
    if !(min_factor >= 0.0 && min_factor.is_finite()) {
        return Err(Error::InvalidArgument(format!(
            "min_factor must be finite and >= 0, got {min_factor}"
        )));
    }
    let n = method.len();
    progress.start("form factors", n as u64);
    let rows: Vec<(Vec<u32>, Vec<f32>)> = (0..n)
        .into_par_iter()
        .map_init(
            || vec![0.0f32; n],
            |buf, i| {
                if progress.cancelled() {
                    return (Vec::new(), Vec::new());
                }
                method.row(ElementId::from(i), buf);
                let kept: (Vec<u32>, Vec<f32>) = buf
                    .iter()
                    .enumerate()
                    .filter(|(_, &f)| f as f64 > min_factor)
                    .map(|(j, &f)| (j as u32, f))
                    .unzip();
                progress.inc(1);
                kept
            },
        )
        .collect();
    progress.finish();
    crate::progress::check(progress)?;
    let nnz: usize = rows.iter().map(|r| r.0.len()).sum();
    let mut out = SparseFactors {
        n,
        indptr: Vec::with_capacity(n + 1),
        indices: Vec::with_capacity(nnz),
        data: Vec::with_capacity(nnz),
    };
    out.indptr.push(0);
    for (idx, val) in rows {
        out.indices.extend_from_slice(&idx);
        out.data.extend_from_slice(&val);
        out.indptr.push(out.indices.len() as u64);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::{method_by_name, MethodSettings, Occluders, METHOD_NAMES};
    use crate::progress::NoProgress;
    use crate::{Mesh, MeshParams};

    /// Every method: the sparse rows are the dense matrix's entries above the threshold, to
    /// the bit, and nothing else.
    #[test]
    fn sparse_rows_are_the_dense_entries() {
        let scene = crate::testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(150)).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let mut settings = MethodSettings::default();
        settings.hemicube.res = 32;
        for name in METHOD_NAMES {
            let m = method_by_name(name, &mesh, &occ, &settings).unwrap();
            let dense = m.matrix(1 << 30, &NoProgress).unwrap();
            for min in [0.0, 1e-3] {
                let s = sparse_matrix(m.as_ref(), min, &NoProgress).unwrap();
                let kept = dense.data.iter().filter(|&&f| f as f64 > min).count();
                assert_eq!(s.data.len(), kept, "{name}");
                for i in 0..dense.n {
                    for j in 0..dense.n {
                        let d = dense.get(i, j);
                        let want = if d as f64 > min { d } else { 0.0 };
                        assert_eq!(s.get(i, j).to_bits(), want.to_bits(), "{name} {i} {j}");
                    }
                }
            }
        }
    }

    #[test]
    fn negative_threshold_is_refused() {
        let scene = crate::testing::closed_box(glam::DVec3::ONE, 0.5, 1.0);
        let mesh = Mesh::subdivide(&scene, MeshParams::Coarse).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let m = method_by_name("exact", &mesh, &occ, &MethodSettings::default()).unwrap();
        assert!(sparse_matrix(m.as_ref(), -1.0, &NoProgress).is_err());
        assert!(sparse_matrix(m.as_ref(), f64::NAN, &NoProgress).is_err());
    }
}
