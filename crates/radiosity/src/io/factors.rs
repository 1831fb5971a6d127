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

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> GroupedFactors {
        GroupedFactors {
            names: vec!["a".into(), "b,c".into()],
            areas: vec![1.0, 2.0],
            matrix: vec![vec![0.0, 0.25], vec![0.125, 0.5]],
        }
    }

    #[test]
    fn npy_header_is_aligned_and_data_follows() {
        let mut buf = Vec::new();
        write_factors(&mut buf, &sample(), FactorFormat::Npy).unwrap();
        assert_eq!(&buf[..6], b"\x93NUMPY");
        let hlen = u16::from_le_bytes([buf[8], buf[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        let data = &buf[10 + hlen..];
        assert_eq!(data.len(), 4 * 8);
        let x = f64::from_le_bytes(data[8..16].try_into().unwrap());
        assert_eq!(x, 0.25);
        let header = std::str::from_utf8(&buf[10..10 + hlen]).unwrap();
        assert!(header.contains("'shape': (2, 2)"));
    }

    #[test]
    fn json_and_csv_round_trip_values() {
        let mut buf = Vec::new();
        write_factors(&mut buf, &sample(), FactorFormat::Json).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
        assert_eq!(v["matrix"][1][0], 0.125);
        assert_eq!(v["names"][1], "b,c");
        let mut buf = Vec::new();
        write_factors(&mut buf, &sample(), FactorFormat::Csv).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert!(text.lines().nth(2).unwrap().starts_with("\"b,c\",1.25"));
    }
}
