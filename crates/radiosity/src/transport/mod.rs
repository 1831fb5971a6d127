//! Transport operators: the linear map `b -> F b` of the radiosity equation, behind one trait so
//! the solvers never care how the form factors are held.
//!
//! The discrete radiosity equation is `b_i = e_i + rho_i sum_j f_ij b_j` per colour channel. A
//! [`Transport`] gives the product `(F b)_i = sum_j f_ij b_j` (the irradiance `H` of every element
//! when `b` is radiosity), one row (`f_ij` for all `j`, what gathering needs) or one column
//! (`f_ij` for all `i`, what shooting needs).
//!
//! Implementations:
//!
//! - [`DenseTransport`]: a stored [`FormFactorMatrix`] (owned or borrowed). `apply` is a
//!   parallel dense product, `2 n^2` flops per channel; memory `4 n^2` bytes (the matrix).
//!   A row is a contiguous copy; a column is a strided read (one cache line per entry).
//! - [`OnDemand`]: wraps a [`FormFactorMethod`] and computes rows and columns when asked,
//!   never storing them: memory `O(n)` per thread, but every `apply` recomputes all `n` rows
//!   (in parallel), so it pays the form-factor cost once per sweep.
//! - [`synthetic`]: analytic and random reciprocal form-factor methods for tests and benchmarks.
//! - [`stochastic`]: `F b` estimated by rays, by shooting, gathering or sampling the emitters,
//!   for the Monte Carlo solvers (no rows, columns or matrix: a different interface).
//!
//! Later operators (hierarchical, Monte Carlo) implement the same trait; the solvers take
//! `&dyn Transport`.
//!
//! Accumulation is in `f64` even though form factors are stored as `f32`.
//!
//! Contract: the slices passed to `apply`, `row` and `column` must have length [`Transport::len`]
//! (the solvers check the system against `len` before calling); indices must be below `len`.
//! Breaking it is a programming error and panics like slice indexing does.

pub mod stochastic;
pub mod synthetic;

use std::borrow::Cow;

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::form_factor::{FormFactorMatrix, FormFactorMethod};
use crate::ids::ElementId;

/// The form-factor operator `F` of one mesh.
pub trait Transport: Sync {
    /// Number of elements `n`.
    fn len(&self) -> usize;

    /// Whether there are no elements.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `out_i = sum_j f_ij b_j` for every `i`, rows in parallel.
    fn apply(&self, b: &[DVec3], out: &mut [DVec3]);

    /// Row `i`: `out[j] = f_ij` for every `j`.
    fn row(&self, i: usize, out: &mut [f32]);

    /// Column `j`: `out[i] = f_ij` for every `i`.
    fn column(&self, j: usize, out: &mut [f32]);

    /// The stored dense matrix, when there is one (lets solvers read rows without copying and
    /// the direct solver skip recomputation).
    fn dense(&self) -> Option<&FormFactorMatrix> {
        None
    }
}

/// `sum_j row[j] * b[j]`, accumulated in `f64`.
#[inline]
pub fn dot_row(row: &[f32], b: &[DVec3]) -> DVec3 {
    // Three scalar accumulators vectorise better than a DVec3 accumulator.
    let (mut x, mut y, mut z) = (0.0f64, 0.0f64, 0.0f64);
    for (&f, v) in row.iter().zip(b) {
        let f = f as f64;
        x += f * v.x;
        y += f * v.y;
        z += f * v.z;
    }
    DVec3::new(x, y, z)
}

/// Rows per rayon task in the parallel products: enough work per task to hide scheduling.
fn rows_per_task(n: usize) -> usize {
    (16_384 / n.max(1)).clamp(1, 64)
}

/// A stored dense form-factor matrix as a transport operator.
#[derive(Clone, Debug)]
pub struct DenseTransport<'a> {
    matrix: Cow<'a, FormFactorMatrix>,
}

impl DenseTransport<'static> {
    /// Takes ownership of `matrix`. Fails when `data.len() != n * n` or an entry is not finite.
    pub fn new(matrix: FormFactorMatrix) -> Result<Self> {
        check_matrix(&matrix)?;
        Ok(DenseTransport {
            matrix: Cow::Owned(matrix),
        })
    }
}

impl<'a> DenseTransport<'a> {
    /// Borrows `matrix`. Fails when `data.len() != n * n` or an entry is not finite.
    pub fn borrowed(matrix: &'a FormFactorMatrix) -> Result<Self> {
        check_matrix(matrix)?;
        Ok(DenseTransport {
            matrix: Cow::Borrowed(matrix),
        })
    }

    /// The matrix.
    pub fn matrix(&self) -> &FormFactorMatrix {
        &self.matrix
    }

    /// Gives the matrix back (cloning it if it was borrowed).
    pub fn into_matrix(self) -> FormFactorMatrix {
        self.matrix.into_owned()
    }
}

fn check_matrix(m: &FormFactorMatrix) -> Result<()> {
    let want = m.n.checked_mul(m.n);
    if want != Some(m.data.len()) {
        return Err(Error::InvalidArgument(format!(
            "form-factor matrix of size {} holds {} entries, expected n * n",
            m.n,
            m.data.len()
        )));
    }
    if let Some(k) = m.data.iter().position(|f| !f.is_finite()) {
        return Err(Error::InvalidArgument(format!(
            "form factor F[{}][{}] is {}, not a finite number",
            k / m.n,
            k % m.n,
            m.data[k]
        )));
    }
    Ok(())
}

impl Transport for DenseTransport<'_> {
    fn len(&self) -> usize {
        self.matrix.n
    }

    fn apply(&self, b: &[DVec3], out: &mut [DVec3]) {
        let n = self.matrix.n;
        assert_eq!(b.len(), n, "transport: b has the wrong length");
        assert_eq!(out.len(), n, "transport: out has the wrong length");
        if n == 0 {
            return;
        }
        let m = &*self.matrix;
        out.par_iter_mut()
            .with_min_len(rows_per_task(n))
            .enumerate()
            .for_each(|(i, o)| *o = dot_row(m.row(i), b));
    }

    fn row(&self, i: usize, out: &mut [f32]) {
        out.copy_from_slice(self.matrix.row(i));
    }

    fn column(&self, j: usize, out: &mut [f32]) {
        let n = self.matrix.n;
        assert_eq!(out.len(), n, "transport: out has the wrong length");
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.matrix.data[i * n + j];
        }
    }

    fn dense(&self) -> Option<&FormFactorMatrix> {
        Some(&self.matrix)
    }
}

/// Form factors computed when asked, never stored (memory `O(n)`).
///
/// `row(i)` is the method's row; `column(j)` is the method's column (by default row `j` and
/// reciprocity `f_ij = A_j f_ji / A_i`). `apply` computes every row once, in parallel.
#[derive(Clone, Copy)]
pub struct OnDemand<'a> {
    method: &'a dyn FormFactorMethod,
}

impl<'a> OnDemand<'a> {
    /// Wraps `method`.
    pub fn new(method: &'a dyn FormFactorMethod) -> Self {
        OnDemand { method }
    }

    /// The wrapped method.
    pub fn method(&self) -> &'a dyn FormFactorMethod {
        self.method
    }
}

impl std::fmt::Debug for OnDemand<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnDemand")
            .field("method", &self.method.name())
            .field("n", &self.method.len())
            .finish()
    }
}

impl Transport for OnDemand<'_> {
    fn len(&self) -> usize {
        self.method.len()
    }

    fn apply(&self, b: &[DVec3], out: &mut [DVec3]) {
        let n = self.method.len();
        assert_eq!(b.len(), n, "transport: b has the wrong length");
        assert_eq!(out.len(), n, "transport: out has the wrong length");
        out.par_iter_mut().enumerate().for_each_init(
            || vec![0.0f32; n],
            |buf, (i, o)| {
                self.method.row(ElementId::from(i), buf);
                *o = dot_row(buf, b);
            },
        );
    }

    fn row(&self, i: usize, out: &mut [f32]) {
        self.method.row(ElementId::from(i), out);
    }

    fn column(&self, j: usize, out: &mut [f32]) {
        self.method.column(ElementId::from(j), out);
    }
}

/// Another operator with row `i` scaled by `scale[i]`: `f'_ij = s_i f_ij` (what
/// [`crate::exposure`] needs on demand: `s_i = A_i / a_i`).
pub struct RowScaled<'a> {
    inner: &'a dyn Transport,
    scale: &'a [f64],
}

impl<'a> RowScaled<'a> {
    /// Wraps `inner`; `scale` must have one factor per element.
    pub fn new(inner: &'a dyn Transport, scale: &'a [f64]) -> Result<Self> {
        if scale.len() != inner.len() {
            return Err(Error::InvalidArgument(format!(
                "{} row scales for {} elements",
                scale.len(),
                inner.len()
            )));
        }
        Ok(RowScaled { inner, scale })
    }
}

impl Transport for RowScaled<'_> {
    fn len(&self) -> usize {
        self.inner.len()
    }

    fn apply(&self, b: &[DVec3], out: &mut [DVec3]) {
        self.inner.apply(b, out);
        out.iter_mut().zip(self.scale).for_each(|(o, &s)| *o *= s);
    }

    fn row(&self, i: usize, out: &mut [f32]) {
        self.inner.row(i, out);
        let s = self.scale[i] as f32;
        out.iter_mut().for_each(|f| *f *= s);
    }

    fn column(&self, j: usize, out: &mut [f32]) {
        self.inner.column(j, out);
        out.iter_mut()
            .zip(self.scale)
            .for_each(|(f, &s)| *f = (*f as f64 * s) as f32);
    }
}

#[cfg(test)]
mod tests {
    use super::synthetic::{Enclosure, RandomReciprocal};
    use super::*;
    use crate::form_factor::DEFAULT_MATRIX_LIMIT_BYTES;
    use crate::progress::NoProgress;

    fn vectors(n: usize) -> Vec<DVec3> {
        (0..n)
            .map(|i| DVec3::new(1.0 + i as f64, (i * i % 7) as f64, 0.5))
            .collect()
    }

    /// Dense and on-demand operators over the same method agree on rows, columns and products,
    /// and the product is the textbook sum.
    #[test]
    fn dense_and_on_demand_agree() {
        let method = RandomReciprocal::open(37, 11, 0.6);
        let m = method
            .matrix(DEFAULT_MATRIX_LIMIT_BYTES, &NoProgress)
            .unwrap();
        let dense = DenseTransport::borrowed(&m).unwrap();
        let lazy = OnDemand::new(&method);
        let n = m.n;
        assert_eq!(dense.len(), 37);
        assert_eq!(lazy.len(), 37);
        let b = vectors(n);
        let (mut yd, mut yl) = (vec![DVec3::ZERO; n], vec![DVec3::ZERO; n]);
        dense.apply(&b, &mut yd);
        lazy.apply(&b, &mut yl);
        for i in 0..n {
            let mut want = DVec3::ZERO;
            for j in 0..n {
                want += m.get(i, j) as f64 * b[j];
            }
            assert!((yd[i] - want).abs().max_element() < 1e-12 * want.abs().max_element());
            assert!((yl[i] - want).abs().max_element() < 1e-12 * want.abs().max_element());
        }
        let (mut rd, mut rl) = (vec![0.0f32; n], vec![0.0f32; n]);
        for k in [0, 5, 36] {
            dense.row(k, &mut rd);
            lazy.row(k, &mut rl);
            assert_eq!(rd, rl);
            assert_eq!(rd.as_slice(), m.row(k));
            dense.column(k, &mut rd);
            lazy.column(k, &mut rl);
            for i in 0..n {
                assert_eq!(rd[i], m.get(i, k));
                // On demand, the column comes from reciprocity: equal to f32 rounding.
                assert!((rd[i] - rl[i]).abs() <= 1e-6 * rd[i].abs().max(1e-30));
            }
        }
        assert!(dense.dense().is_some());
        assert!(lazy.dense().is_none());
    }

    /// The enclosure operator maps a constant to the same constant (rows sum to 1).
    #[test]
    fn closed_rows_preserve_constants() {
        let method = Enclosure::new(vec![1.0, 2.0, 3.5, 0.25]).unwrap();
        let t = OnDemand::new(&method);
        let b = vec![DVec3::new(2.0, 3.0, 4.0); 4];
        let mut out = vec![DVec3::ZERO; 4];
        t.apply(&b, &mut out);
        for o in out {
            assert!((o - DVec3::new(2.0, 3.0, 4.0)).abs().max_element() < 1e-6);
        }
    }

    #[test]
    fn malformed_matrices_are_refused() {
        let short = FormFactorMatrix {
            n: 3,
            data: vec![0.0; 8],
        };
        assert!(matches!(
            DenseTransport::new(short),
            Err(Error::InvalidArgument(_))
        ));
        let nan = FormFactorMatrix {
            n: 2,
            data: vec![0.0, f32::NAN, 0.0, 0.0],
        };
        let err = DenseTransport::borrowed(&nan).unwrap_err();
        assert!(err.to_string().contains("F[0][1]"), "{err}");
    }

    #[test]
    fn empty_operator() {
        let m = FormFactorMatrix { n: 0, data: vec![] };
        let t = DenseTransport::new(m).unwrap();
        assert!(t.is_empty());
        t.apply(&[], &mut []);
    }
}
