//! Exchange factors for thermal network solvers: Gebhart factors, script-F, radiative
//! conductances.
//!
//! Method (Gebhart 1961; Hottel & Sarofim 1967): the Gebhart factor `B_ij` is the fraction of
//! the energy emitted by `i` that is absorbed by `j`, after any number of diffuse reflections:
//!
//! ```text
//! B_ij = F_ij eps_j + sum_k F_ik (1 - eps_k) B_kj,   i.e.  B = (I - F diag(1 - eps))^-1 F diag(eps)
//! ```
//!
//! with one more column for the environment (black, `F_i,env = 1 - sum_j F_ij`), so every row
//! of `B` sums to 1. Hottel's total exchange factor is script-F `F^_ij = eps_i B_ij`, and the
//! radiative conductance (W/K^4, SINDA/ESATAN/TMG "RADK" times sigma) is `G_ij = sigma A_i eps_i
//! B_ij`, symmetric for reciprocal factors: the net exchange between two nodes is
//! `Q_ij = G_ij (T_i^4 - T_j^4)`. With every temperature known, `Q_i = sum_j G_ij (T_i^4 -
//! T_j^4)` equals the net power of [`super::solve`].
//!
//! Parameters: `threshold` (default 0): conductances whose script-F is below it are dropped
//! (set to zero and counted). Cost: one LU of `n x n` and `n + 1` right-hand sides, `O(n^3)`:
//! for objects or small meshes (dense; refused above 4,000 surfaces).
//!
//! Outputs ([`ExchangeFormat`]): JSON (`names`, `areas`, `emissivity`, `sigma`, `nodes`
//! (names plus `environment` when there is one), `gebhart` and `script_f` (rows: surfaces,
//! columns: nodes), `conductance` (nodes x nodes, symmetric, W/K^4), `threshold`, `dropped`);
//! CSV (one line per node pair `i < j` with a conductance: `from,to,gebhart,script_f,
//! conductance_W_per_K4`, the form network solvers read); NPY (the conductance matrix); NPZ
//! (the conductance matrix as scipy CSR).

use super::solve::lu_solve_dense;
use super::sparse::Csr;
use super::Factors;
use crate::error::{Error, Result};
use std::io::Write;

/// Output formats for [`Exchange`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExchangeFormat {
    /// JSON with every matrix.
    Json,
    /// One line per node pair.
    Csv,
    /// NumPy `.npy`: conductances.
    Npy,
    /// scipy CSR `.npz`: conductances.
    Npz,
}

impl ExchangeFormat {
    /// From a file extension (json, csv, npy, npz).
    pub fn from_extension(ext: &str) -> Option<Self> {
        match ext {
            "json" => Some(ExchangeFormat::Json),
            "csv" => Some(ExchangeFormat::Csv),
            "npy" => Some(ExchangeFormat::Npy),
            "npz" => Some(ExchangeFormat::Npz),
            _ => None,
        }
    }
}

/// Gebhart factors, script-F and conductances of a problem.
#[derive(Clone, Debug, PartialEq)]
pub struct Exchange {
    /// Surface names.
    pub names: Vec<String>,
    /// Areas, m^2.
    pub area: Vec<f64>,
    /// Emissivities.
    pub emissivity: Vec<f64>,
    /// Stefan-Boltzmann constant used.
    pub sigma: f64,
    /// Whether the last node is the environment.
    pub environment: bool,
    /// `n x m` row-major (m = n, or n + 1 with the environment): B_ij.
    pub gebhart: Vec<f64>,
    /// `m x m` row-major conductances, W/K^4 (dropped ones are 0).
    pub conductance: Vec<f64>,
    /// The drop threshold on script-F.
    pub threshold: f64,
    /// Conductances dropped by the threshold (pairs i < j).
    pub dropped: usize,
}

impl Exchange {
    /// Largest size [`Exchange::new`] accepts.
    pub const MAX: usize = 4000;

    /// Computes the exchange factors; `environment` adds the environment node.
    pub fn new(
        f: &dyn Factors,
        names: &[String],
        emissivity: &[f64],
        environment: bool,
        sigma: f64,
        threshold: f64,
    ) -> Result<Exchange> {
        let n = f.len();
        if n > Self::MAX {
            return Err(Error::TooLarge {
                what: format!("Gebhart factors of {n} surfaces (a dense {n} x {n} inverse)"),
                needed_mib: (8 * n * n) as f64 / 1048576.0,
                limit_mib: (8 * Self::MAX * Self::MAX) as f64 / 1048576.0,
                hint: "group by object (the default) or use a coarser mesh".into(),
            });
        }
        if names.len() != n || emissivity.len() != n {
            return Err(Error::InvalidArgument(format!(
                "exchange: {n} surfaces, {} names, {} emissivities",
                names.len(),
                emissivity.len()
            )));
        }
        let m = if environment { n + 1 } else { n };
        // M = I - F diag(1 - eps), column-major.
        let mut mat = vec![0.0; n * n];
        let mut rhs = vec![0.0; n * m];
        for i in 0..n {
            let mut sum = 0.0;
            f.for_each(i, &mut |k, x| {
                sum += x;
                mat[k * n + i] -= x * (1.0 - emissivity[k]);
                rhs[k * n + i] = x * emissivity[k];
            });
            mat[i * n + i] += 1.0;
            if environment {
                rhs[n * n + i] = (1.0 - sum).max(0.0);
            }
        }
        let b = lu_solve_dense(&mut mat, n, rhs, m)
            .map_err(|e| Error::InvalidArgument(format!("exchange: {e}")))?;
        let mut gebhart = vec![0.0; n * m];
        for i in 0..n {
            for j in 0..m {
                gebhart[i * m + j] = b[j * n + i];
            }
        }
        let mut conductance = vec![0.0; m * m];
        let mut dropped = 0;
        for i in 0..n {
            for j in 0..m {
                if i == j {
                    continue;
                }
                let sf = emissivity[i] * gebhart[i * m + j];
                let mut g = sigma * f.area(i) * sf;
                if j < n {
                    // Average the two (equal for reciprocal factors) so the matrix is symmetric.
                    if j < i {
                        continue;
                    }
                    let g2 = sigma * f.area(j) * emissivity[j] * gebhart[j * m + i];
                    let sf2 = emissivity[j] * gebhart[j * m + i];
                    g = 0.5 * (g + g2);
                    if sf.max(sf2) < threshold {
                        dropped += usize::from(g != 0.0);
                        g = 0.0;
                    }
                } else if sf < threshold {
                    dropped += usize::from(g != 0.0);
                    g = 0.0;
                }
                conductance[i * m + j] = g;
                conductance[j * m + i] = g;
            }
        }
        Ok(Exchange {
            names: names.to_vec(),
            area: (0..n).map(|i| f.area(i)).collect(),
            emissivity: emissivity.to_vec(),
            sigma,
            environment,
            gebhart,
            conductance,
            threshold,
            dropped,
        })
    }

    /// Number of nodes (surfaces, plus the environment if any).
    pub fn nodes(&self) -> usize {
        self.names.len() + usize::from(self.environment)
    }

    /// Node names.
    pub fn node_names(&self) -> Vec<String> {
        let mut v = self.names.clone();
        if self.environment {
            v.push("environment".into());
        }
        v
    }

    /// script-F `eps_i B_ij`.
    pub fn script_f(&self, i: usize, j: usize) -> f64 {
        self.emissivity[i] * self.gebhart[i * self.nodes() + j]
    }

    /// Writes the exchange in a format.
    pub fn write(&self, w: &mut dyn Write, format: ExchangeFormat) -> std::io::Result<()> {
        let n = self.names.len();
        let m = self.nodes();
        let rows = |v: &dyn Fn(usize, usize) -> f64, r: usize| -> Vec<Vec<f64>> {
            (0..r).map(|i| (0..m).map(|j| v(i, j)).collect()).collect()
        };
        match format {
            ExchangeFormat::Json => {
                let v = serde_json::json!({
                    "names": self.names,
                    "areas": self.area,
                    "emissivity": self.emissivity,
                    "sigma": self.sigma,
                    "nodes": self.node_names(),
                    "gebhart": rows(&|i, j| self.gebhart[i * m + j], n),
                    "script_f": rows(&|i, j| self.script_f(i, j), n),
                    "conductance": rows(&|i, j| self.conductance[i * m + j], m),
                    "threshold": self.threshold,
                    "dropped": self.dropped,
                });
                serde_json::to_writer(&mut *w, &v)?;
                writeln!(w)
            }
            ExchangeFormat::Csv => {
                let nodes = self.node_names();
                writeln!(w, "from,to,gebhart,script_f,conductance_W_per_K4")?;
                for i in 0..n {
                    for j in i + 1..m {
                        let g = self.conductance[i * m + j];
                        if g != 0.0 {
                            writeln!(
                                w,
                                "{},{},{:.9e},{:.9e},{:.9e}",
                                csv(&nodes[i]),
                                csv(&nodes[j]),
                                self.gebhart[i * m + j],
                                self.script_f(i, j),
                                g
                            )?;
                        }
                    }
                }
                Ok(())
            }
            ExchangeFormat::Npy => {
                crate::io::factors::write_npy_header(w, "<f8", &[m, m])?;
                for x in &self.conductance {
                    w.write_all(&x.to_le_bytes())?;
                }
                Ok(())
            }
            ExchangeFormat::Npz => {
                let d = super::Dense {
                    n: m,
                    area: vec![1.0; m],
                    data: self.conductance.clone(),
                };
                Csr::from_dense(&d).write_npz(w)
            }
        }
    }
}

fn csv(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::super::{solve, Condition, Dense, SIGMA};
    use super::*;

    /// A partly open enclosure of three surfaces with reciprocal factors.
    fn three() -> Dense {
        let area = vec![1.0, 2.0, 1.5];
        // Symmetric G = A F, row sums below the areas.
        let g = [[0.0, 0.4, 0.3], [0.4, 0.2, 0.6], [0.3, 0.6, 0.0]];
        let mut data = vec![0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                data[i * 3 + j] = g[i][j] / area[i];
            }
        }
        Dense { n: 3, area, data }
    }

    #[test]
    fn gebhart_rows_close_and_conductances_reproduce_the_solve() {
        let f = three();
        let eps = [0.3, 0.8, 0.6];
        let names: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let x = Exchange::new(&f, &names, &eps, true, SIGMA, 0.0).unwrap();
        let m = 4;
        for i in 0..3 {
            let s: f64 = x.gebhart[i * m..(i + 1) * m].iter().sum();
            assert!((s - 1.0).abs() < 1e-12, "row {i}: {s}");
            for j in 0..3 {
                let gij = f.area[i] * eps[i] * x.gebhart[i * m + j];
                let gji = f.area[j] * eps[j] * x.gebhart[j * m + i];
                assert!((gij - gji).abs() < 1e-12);
            }
        }
        let t = [900.0, 400.0, 650.0];
        let t_env = 280.0;
        let cond: Vec<Condition> = t.iter().map(|t| Condition::Temperature(*t)).collect();
        let sol = solve(&f, &eps, &cond, Some(t_env), SIGMA, &Default::default()).unwrap();
        let t4 = |k: usize| if k < 3 { t[k] } else { t_env }.powi(4);
        for i in 0..3 {
            let q: f64 = (0..m)
                .map(|j| x.conductance[i * m + j] * (t4(i) - t4(j)))
                .sum();
            assert!(
                (q - sol.power[i]).abs() < 1e-9 * sol.power[i].abs(),
                "{q} {}",
                sol.power[i]
            );
        }
    }

    #[test]
    fn threshold_drops_and_writers_agree() {
        let f = three();
        let names: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let x = Exchange::new(&f, &names, &[0.3, 0.8, 0.6], false, SIGMA, 0.1).unwrap();
        assert!(x.dropped > 0);
        let mut csv = Vec::new();
        x.write(&mut csv, ExchangeFormat::Csv).unwrap();
        let text = String::from_utf8(csv).unwrap();
        assert_eq!(text.lines().count(), 1 + 3 - x.dropped);
        let mut js = Vec::new();
        x.write(&mut js, ExchangeFormat::Json).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&js).unwrap();
        assert_eq!(v["conductance"][0][1], x.conductance[1]);
        let mut npz = Vec::new();
        x.write(&mut npz, ExchangeFormat::Npz).unwrap();
        assert_eq!(crate::io::npz::read_zip(&npz).unwrap().len(), 5);
    }
}
