//! Progress reporting for long work, without tying the core to a terminal library: the CLI
//! implements [`Progress`] with indicatif, Python with a callback, tests with [`NoProgress`].
//!
//! Cancellation: a caller that may be interrupted (Python on Ctrl-C) answers
//! [`Progress::cancelled`] with `true`; long loops check it between batches (a form-factor row,
//! a solver step, a batch of image rows), stop early and return [`crate::Error::Cancelled`]
//! before anything is written. [`check`] is that test as a `Result`.

/// Receives progress of one phase. Implementations must be cheap and thread-safe: workers call
/// [`Progress::inc`] from many threads.
pub trait Progress: Sync {
    /// Starts a phase of `total` units of work, named `phase`.
    fn start(&self, phase: &str, total: u64);
    /// `n` more units done.
    fn inc(&self, n: u64);
    /// The phase is over.
    fn finish(&self) {}
    /// Whether the caller asked to stop (default: never). Must be cheap: workers poll it once
    /// per unit of work.
    fn cancelled(&self) -> bool {
        false
    }
}

/// `Err(Error::Cancelled)` once `progress` is cancelled.
pub fn check(progress: &dyn Progress) -> crate::Result<()> {
    if progress.cancelled() {
        Err(crate::Error::Cancelled)
    } else {
        Ok(())
    }
}

/// Progress that goes nowhere.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _phase: &str, _total: u64) {}
    fn inc(&self, _n: u64) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::{method_by_name, MethodSettings, Occluders};
    use crate::solve::{self, SolveParams, SolverKind, System};
    use crate::transport::DenseTransport;
    use crate::{Error, Mesh, MeshParams};
    use std::sync::atomic::{AtomicU64, Ordering};

    /// Cancelled once `after` units are done.
    struct StopAfter {
        after: u64,
        done: AtomicU64,
    }

    impl Progress for StopAfter {
        fn start(&self, _phase: &str, _total: u64) {}
        fn inc(&self, n: u64) {
            self.done.fetch_add(n, Ordering::Relaxed);
        }
        fn cancelled(&self) -> bool {
            self.done.load(Ordering::Relaxed) >= self.after
        }
    }

    /// A cancelled progress stops the matrix, the sparse rows, the solvers and the renderer
    /// with `Error::Cancelled`, after little of the work.
    #[test]
    fn cancelling_stops_every_long_loop() {
        let scene = crate::testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(300)).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let stop = |after| StopAfter {
            after,
            done: AtomicU64::new(0),
        };
        for name in ["exact", "hemicube"] {
            let m = method_by_name(name, &mesh, &occ, &MethodSettings::default()).unwrap();
            let p = stop(5);
            assert!(
                matches!(m.matrix(1 << 30, &p), Err(Error::Cancelled)),
                "{name}"
            );
            assert!(p.done.load(Ordering::Relaxed) < mesh.len() as u64 / 2);
            let r = crate::form_factor::sparse::sparse_matrix(m.as_ref(), 0.0, &stop(5));
            assert!(matches!(r, Err(Error::Cancelled)));
        }
        let m = method_by_name("exact", &mesh, &occ, &MethodSettings::default()).unwrap();
        let t = DenseTransport::new(m.matrix(1 << 30, &NoProgress).unwrap()).unwrap();
        let (rho, e) = (mesh.rho(), mesh.emission());
        let sys = System::new(&mesh.area, &rho, &e);
        let params = SolveParams {
            tolerance: 0.0,
            max_iterations: 50,
            ..SolveParams::default()
        };
        for kind in SolverKind::ALL {
            let p = stop(2);
            let r = solve::solve(kind, &sys, &t, &params, &p);
            assert!(
                matches!(r, Err(Error::Cancelled)) || kind == SolverKind::Direct,
                "{kind}"
            );
            assert!(p.done.load(Ordering::Relaxed) <= 2, "{kind}");
        }
        let vis = crate::pipeline::element_visibility(&mesh);
        let b = vec![glam::DVec3::ONE; mesh.len()];
        let mut rp = crate::render::RenderParams::default();
        (rp.width, rp.height) = (512, 96); // 3 batches of 32 rows
        let r = crate::render::render(&mesh, &vis, &b, &rp, &stop(1));
        assert!(matches!(r, Err(Error::Cancelled)));
    }
}
