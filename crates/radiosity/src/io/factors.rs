//! Writers for view-factor results: JSON, CSV and NumPy `.npy`. Files go through
//! [`super::write_atomic`] like every other output.

use crate::error::{Error, Result};
use crate::form_factor::GroupedFactors;
use std::io::Write;

/// Output formats for a view-factor matrix.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FactorFormat {
    /// `{"names": [...], "areas": [...], "matrix": [[...]]}`.
    Json,
    /// A header row of names, then one row per group: name, factors.
    Csv,
    /// NumPy `.npy`, little-endian f64, C order.
    Npy,
}

impl std::str::FromStr for FactorFormat {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "json" => Ok(FactorFormat::Json),
            "csv" => Ok(FactorFormat::Csv),
            "npy" => Ok(FactorFormat::Npy),
            _ => Err(Error::UnknownName {
                kind: "format",
                name: s.into(),
                valid: "json, csv, npy".into(),
            }),
        }
    }
}

/// Writes grouped factors in a format.
pub fn write_factors(
    w: &mut dyn Write,
    f: &GroupedFactors,
    format: FactorFormat,
) -> std::io::Result<()> {
    match format {
        FactorFormat::Json => {
            let v = serde_json::json!({
                "names": f.names,
                "areas": f.areas,
                "matrix": f.matrix,
            });
            serde_json::to_writer(&mut *w, &v)?;
            writeln!(w)
        }
        FactorFormat::Csv => {
            write!(w, "from\\to")?;
            for n in &f.names {
                write!(w, ",{}", csv_field(n))?;
            }
            writeln!(w)?;
            for (n, row) in f.names.iter().zip(&f.matrix) {
                write!(w, "{}", csv_field(n))?;
                for x in row {
                    write!(w, ",{x:.9e}")?;
                }
                writeln!(w)?;
            }
            Ok(())
        }
        FactorFormat::Npy => {
            let n = f.matrix.len();
            let m = f.matrix.first().map_or(0, Vec::len);
            write_npy_header(w, "<f8", &[n, m])?;
            for row in &f.matrix {
                for x in row {
                    w.write_all(&x.to_le_bytes())?;
                }
            }
            Ok(())
        }
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Writes a NumPy v1.0 header for a C-order array.
pub fn write_npy_header(w: &mut dyn Write, dtype: &str, shape: &[usize]) -> std::io::Result<()> {
    let shape_str = match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header =
        format!("{{'descr': '{dtype}', 'fortran_order': False, 'shape': {shape_str}, }}");
    // Magic (6) + version (2) + length (2) + header + '\n' must be a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    w.write_all(b"\x93NUMPY\x01\x00")?;
    w.write_all(&(header.len() as u16).to_le_bytes())?;
    w.write_all(header.as_bytes())
}

/// Writes per-element radiosity as an `(n, 3)` little-endian float64 `.npy`, in mesh order.
pub fn write_vec3_npy(w: &mut dyn Write, v: &[glam::DVec3]) -> std::io::Result<()> {
    write_npy_header(w, "<f8", &[v.len(), 3])?;
    let mut buf = Vec::with_capacity(v.len() * 24);
    for x in v {
        for c in x.to_array() {
            buf.extend_from_slice(&c.to_le_bytes());
        }
    }
    w.write_all(&buf)
}
