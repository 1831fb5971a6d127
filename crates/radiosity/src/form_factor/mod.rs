//! View (form) factors between elements: F_ij is the fraction of the energy leaving element i
//! that arrives at element j. Reciprocity: A_i F_ij = A_j F_ji; in a closed scene every row
//! sums to 1.
//!
//! One file per method, each behind the [`FormFactorMethod`] trait, which gives one row or one
//! column on demand (for the hemicube and progressive refinement) as well as the whole matrix.
//!
//! - [`analytic`]: closed-form and contour-integral kernels (polygon to polygon, point to polygon).
//! - [`hemicube`]: Cohen & Greenberg hemicubes (item-buffer rasterisation, BVH culling).

pub mod analytic;
pub mod hemicube;

use crate::error::{Error, Result};
use crate::ids::ElementId;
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
                self.row(ElementId::from(i), row);
                progress.inc(1);
            });
        }
        progress.finish();
        Ok(m)
    }
}
