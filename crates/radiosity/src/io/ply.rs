//! Stanford PLY export of the element mesh with its radiosity.
//!
//! One PLY vertex per mesh vertex (vertices are shared within a surface only, so creases stay
//! sharp), one face per element (quads stay quads, triangles stay triangles, counter-clockwise
//! from the front). Vertex properties:
//!
//! - `x y z` (float): position;
//! - `radiosity_r radiosity_g radiosity_b` (float): linear radiosity B at the vertex, the
//!   area-weighted mean of the elements sharing it ([`crate::render::vertex_radiosity`]);
//! - `red green blue` (uchar): display colour of the radiance B / pi, tone mapped like the PNG
//!   writer ([`Display`]); automatic exposure is taken over the elements, weighted by area.
//!
//! Faces: `element face` with `property list uchar int vertex_indices`. Formats: binary little
//! endian (default) or ASCII. Written atomically ([`crate::io::write_atomic`]).
//! Cost: O(vertices + elements).
//!
//! [`read_ply`] reads such files back (ASCII or binary little endian, any scalar property
//! types), for tests and tools; it is not a general PLY reader (no big-endian files).

use crate::error::{Error, Result};
use crate::io::image::{auto_exposure_weighted, Display};
use crate::io::write_atomic;
use crate::mesh::{Mesh, NO_VERTEX};
use glam::DVec3;
use std::f64::consts::PI;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;

/// PLY encoding.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PlyFormat {
    /// `binary_little_endian 1.0`.
    #[default]
    Binary,
    /// `ascii 1.0`.
    Ascii,
}

/// The content of a PLY file as [`read_ply`] returns it. Missing properties read as zeros.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlyData {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Vertex radiosity (`radiosity_r/g/b`).
    pub radiosity: Vec<[f32; 3]>,
    /// Vertex display colours (`red green blue`).
    pub colors: Vec<[u8; 3]>,
    /// Faces as vertex index lists.
    pub faces: Vec<Vec<u32>>,
}

/// Writes `mesh` with element radiosity `b` (one per element) to `path` as PLY.
pub fn write_ply(
    path: &Path,
    mesh: &Mesh,
    b: &[DVec3],
    format: PlyFormat,
    display: &Display,
) -> Result<()> {
    let vb = crate::render::vertex_radiosity(mesh, b)?;
    let radiance = |v: DVec3| (v / PI).as_vec3().to_array();
    let ev = display.exposure.unwrap_or_else(|| {
        auto_exposure_weighted(b.iter().zip(&mesh.area).map(|(v, a)| (radiance(*v), *a)))
    });
    let colors: Vec<[u8; 3]> = vb
        .iter()
        .map(|v| display.to_srgb8(radiance(*v), ev))
        .collect();
    let header = format!(
        "ply\nformat {} 1.0\ncomment radiosity export: per-vertex linear radiosity B and \
         display colours of B/pi\nelement vertex {}\nproperty float x\nproperty float y\n\
         property float z\nproperty float radiosity_r\nproperty float radiosity_g\n\
         property float radiosity_b\nproperty uchar red\nproperty uchar green\n\
         property uchar blue\nelement face {}\nproperty list uchar int vertex_indices\n\
         end_header\n",
        match format {
            PlyFormat::Binary => "binary_little_endian",
            PlyFormat::Ascii => "ascii",
        },
        mesh.positions.len(),
        mesh.len()
    );
    write_atomic(path, |w| -> std::io::Result<()> {
        w.write_all(header.as_bytes())?;
        match format {
            PlyFormat::Ascii => {
                for ((p, v), c) in mesh.positions.iter().zip(&vb).zip(&colors) {
                    let (p, v) = (p.as_vec3(), v.as_vec3());
                    writeln!(
                        w,
                        "{} {} {} {} {} {} {} {} {}",
                        p.x, p.y, p.z, v.x, v.y, v.z, c[0], c[1], c[2]
                    )?;
                }
                for idx in &mesh.elements {
                    if idx[3] == NO_VERTEX {
                        writeln!(w, "3 {} {} {}", idx[0], idx[1], idx[2])?;
                    } else {
                        writeln!(w, "4 {} {} {} {}", idx[0], idx[1], idx[2], idx[3])?;
                    }
                }
            }
            PlyFormat::Binary => {
                let mut buf = Vec::with_capacity(27);
                for ((p, v), c) in mesh.positions.iter().zip(&vb).zip(&colors) {
                    buf.clear();
                    for f in p
                        .as_vec3()
                        .to_array()
                        .into_iter()
                        .chain(v.as_vec3().to_array())
                    {
                        buf.extend_from_slice(&f.to_le_bytes());
                    }
                    buf.extend_from_slice(c);
                    w.write_all(&buf)?;
                }
                for idx in &mesh.elements {
                    buf.clear();
                    let n = if idx[3] == NO_VERTEX { 3 } else { 4 };
                    buf.push(n as u8);
                    for &i in &idx[..n] {
                        buf.extend_from_slice(&(i as i32).to_le_bytes());
                    }
                    w.write_all(&buf)?;
                }
            }
        }
        Ok(())
    })
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn read_le(self, r: &mut impl Read) -> std::io::Result<f64> {
        let mut b = [0u8; 8];
        r.read_exact(&mut b[..self.size()])?;
        Ok(match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }
}

#[derive(Debug)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Debug)]
struct ElementDecl {
    name: String,
    count: usize,
    props: Vec<Property>,
}

/// Reads a PLY file (ASCII or binary little endian): vertex positions, `radiosity_*`, colours
/// and face index lists.
pub fn read_ply(path: &Path) -> Result<PlyData> {
    let file = std::fs::File::open(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut r = BufReader::new(file);
    read_ply_from(&mut r)
        .map_err(|(line, message)| Error::parse(path.display().to_string(), line, message))
}

type PlyErr = (usize, String);

fn read_ply_from(r: &mut impl BufRead) -> std::result::Result<PlyData, PlyErr> {
    let mut line_no = 0usize;
    let mut next_line = |r: &mut dyn BufRead| -> std::result::Result<(usize, String), PlyErr> {
        let mut s = String::new();
        line_no += 1;
        let n = r.read_line(&mut s).map_err(|e| (line_no, e.to_string()))?;
        if n == 0 {
            return Err((line_no, "unexpected end of header".into()));
        }
        Ok((line_no, s.trim_end().to_string()))
    };
    let (_, magic) = next_line(r)?;
    if magic != "ply" {
        return Err((1, "not a PLY file".into()));
    }
    let mut ascii = None;
    let mut elements: Vec<ElementDecl> = Vec::new();
    loop {
        let (ln, line) = next_line(r)?;
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            ["format", f, _] => {
                ascii = Some(match *f {
                    "ascii" => true,
                    "binary_little_endian" => false,
                    _ => return Err((ln, format!("unsupported PLY format {f}"))),
                })
            }
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["element", name, count] => elements.push(ElementDecl {
                name: name.to_string(),
                count: count
                    .parse()
                    .map_err(|_| (ln, format!("bad element count '{count}'")))?,
                props: Vec::new(),
            }),
            ["property", "list", ct, it, name] => {
                let (Some(ct), Some(it)) = (Scalar::parse(ct), Scalar::parse(it)) else {
                    return Err((ln, format!("bad list types in '{line}'")));
                };
                elements
                    .last_mut()
                    .ok_or((ln, "property before any element".to_string()))?
                    .props
                    .push(Property::List(name.to_string(), ct, it));
            }
            ["property", ty, name] => {
                let ty = Scalar::parse(ty).ok_or((ln, format!("bad property type '{ty}'")))?;
                elements
                    .last_mut()
                    .ok_or((ln, "property before any element".to_string()))?
                    .props
                    .push(Property::Scalar(name.to_string(), ty));
            }
            ["end_header"] => break,
            _ => return Err((ln, format!("unexpected header line '{line}'"))),
        }
    }
    let ascii = ascii.ok_or((line_no, "no format line".to_string()))?;
    let mut data = PlyData::default();
    let mut body = String::new();
    let mut tokens: Vec<String> = Vec::new();
    let mut tok_pos = 0usize;
    if ascii {
        r.read_to_string(&mut body)
            .map_err(|e| (line_no, e.to_string()))?;
        tokens = body.split_whitespace().map(str::to_string).collect();
    }
    let eof = |what: &str| (line_no, format!("file ends inside {what}"));
    for el in &elements {
        for _ in 0..el.count {
            let mut pos = [0f32; 3];
            let mut rad = [0f32; 3];
            let mut col = [0u8; 3];
            for p in &el.props {
                let mut value = |ty: Scalar| -> std::result::Result<f64, PlyErr> {
                    if ascii {
                        let t = tokens.get(tok_pos).ok_or_else(|| eof(&el.name))?;
                        tok_pos += 1;
                        t.parse::<f64>()
                            .map_err(|_| (line_no, format!("bad number '{t}' in {}", el.name)))
                    } else {
                        ty.read_le(r).map_err(|_| eof(&el.name))
                    }
                };
                match p {
                    Property::Scalar(name, ty) => {
                        let v = value(*ty)?;
                        match name.as_str() {
                            "x" => pos[0] = v as f32,
                            "y" => pos[1] = v as f32,
                            "z" => pos[2] = v as f32,
                            "radiosity_r" => rad[0] = v as f32,
                            "radiosity_g" => rad[1] = v as f32,
                            "radiosity_b" => rad[2] = v as f32,
                            "red" => col[0] = v as u8,
                            "green" => col[1] = v as u8,
                            "blue" => col[2] = v as u8,
                            _ => {}
                        }
                    }
                    Property::List(name, ct, it) => {
                        let n = value(*ct)?;
                        if !(0.0..=1e6).contains(&n) {
                            return Err((line_no, format!("bad list length {n}")));
                        }
                        let mut list = Vec::with_capacity(n as usize);
                        for _ in 0..n as usize {
                            list.push(value(*it)? as u32);
                        }
                        if el.name == "face" && name == "vertex_indices" {
                            data.faces.push(list);
                        }
                    }
                }
            }
            if el.name == "vertex" {
                data.positions.push(pos);
                data.radiosity.push(rad);
                data.colors.push(col);
            }
        }
    }
    let nv = data.positions.len() as u32;
    if let Some(f) = data.faces.iter().find(|f| f.iter().any(|&i| i >= nv)) {
        return Err((0, format!("face {f:?} indexes past the {nv} vertices")));
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{testing, MeshParams};

    #[test]
    fn ply_round_trips_in_both_formats() {
        let scene = testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(150.0)).unwrap();
        // A radiosity field linear in position: vertex means stay inside the element range.
        let b: Vec<DVec3> = mesh
            .centroid
            .iter()
            .map(|c| DVec3::new(c.x, c.y, c.z) * 0.01 + 1.0)
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let vb = crate::render::vertex_radiosity(&mesh, &b).unwrap();
        for format in [PlyFormat::Binary, PlyFormat::Ascii] {
            let p = dir.path().join(format!("m_{format:?}.ply"));
            write_ply(&p, &mesh, &b, format, &Display::default()).unwrap();
            let d = read_ply(&p).unwrap();
            assert_eq!(d.positions.len(), mesh.positions.len());
            assert_eq!(d.faces.len(), mesh.len());
            let quads = mesh.elements.iter().filter(|e| e[3] != NO_VERTEX).count();
            assert_eq!(d.faces.iter().filter(|f| f.len() == 4).count(), quads);
            for (k, f) in d.faces.iter().enumerate() {
                let idx = mesh.elements[k];
                assert_eq!(f.as_slice(), &idx[..f.len()]);
            }
            for (k, (p, r)) in d.positions.iter().zip(&d.radiosity).enumerate() {
                let want = mesh.positions[k].as_vec3().to_array();
                let wb = vb[k].as_vec3().to_array();
                for c in 0..3 {
                    assert!((p[c] - want[c]).abs() <= 1e-4 * want[c].abs().max(1.0));
                    assert!((r[c] - wb[c]).abs() <= 1e-5 * wb[c].abs().max(1.0));
                }
            }
            // Brighter radiosity never gives a darker display colour (same tone curve).
            let mut order: Vec<usize> = (0..vb.len()).collect();
            order.sort_by(|&a, &b| vb[a].x.total_cmp(&vb[b].x));
            for w in order.windows(2) {
                assert!(d.colors[w[0]][0] <= d.colors[w[1]][0]);
            }
        }
    }

    #[test]
    fn wrong_radiosity_length_is_an_error() {
        let mesh = Mesh::subdivide(&testing::cornell_box(), MeshParams::Coarse).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.ply");
        let r = write_ply(
            &p,
            &mesh,
            &[DVec3::ONE],
            PlyFormat::Binary,
            &Display::default(),
        );
        assert!(matches!(r, Err(Error::InvalidArgument(_))));
        assert!(!p.exists());
    }
}
