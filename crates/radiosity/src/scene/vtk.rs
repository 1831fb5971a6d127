//! Legacy VTK reader (`.vtk`, "# vtk DataFile Version" 2.0 to 5.1), ASCII and BINARY.
//!
//! What is read (VTK File Formats, Kitware, "Simple Legacy Formats"):
//!
//! - Header: the version line, a title line, `ASCII` or `BINARY`, `DATASET POLYDATA` or
//!   `DATASET UNSTRUCTURED_GRID`. BINARY data are big-endian, written right after their keyword
//!   line; a newline follows each block.
//! - `POINTS n type` (`float`, `double` or any integer type).
//! - Cells: `POLYGONS` and `TRIANGLE_STRIPS` (POLYDATA; `VERTICES` and `LINES` are skipped but
//!   counted, since cell data number the cells verts, lines, polys, strips), or `CELLS` with
//!   `CELL_TYPES` (UNSTRUCTURED_GRID). Two layouts: up to 4.x, `KEY n size` then `n` runs of
//!   `count id id ...` (int32 in binary); from 5.0, `KEY n_offsets n_ids` then
//!   `OFFSETS type` and `CONNECTIVITY type` arrays (in the pyviewfactor canyon file both are
//!   `vtktypeint64`). Cell types kept: triangle (5), triangle strip (6), polygon (7), pixel (8,
//!   reordered to a quad), quad (9); others (points, lines, volumes) are dropped with one
//!   warning. Polygons with more than four vertices are split by ear clipping.
//! - `CELL_DATA n` / `POINT_DATA n` attributes: `SCALARS` (with its `LOOKUP_TABLE` line),
//!   `COLOR_SCALARS`, `VECTORS`, `NORMALS`, `TEXTURE_COORDINATES`, `TENSORS`, `LOOKUP_TABLE`
//!   and `FIELD` arrays (numeric or `string`), and 5.x `METADATA` blocks (skipped to the next
//!   blank line). Point data are parsed and dropped.
//! - Strings in a BINARY `string` array carry a big-endian length prefix whose top two bits
//!   give its size: `11` one byte (length < 64), `10` two bytes, `01` four, `00` eight; the
//!   canyon file's `wall_names` is this (`0xC3 "sky"`, `0xC4 "wall"`, `0xC9 "building2"`).
//!   In ASCII each string is one line, with `%XX` escapes.
//!
//! Objects: cells are grouped by one cell-data array — the one named in
//! [`VtkOptions::group_by`], else the first string array, else the first one-component integer
//! array (group name `array=value`) — objects in order of first appearance. Without cell data
//! the file is one object named after the file. Every object gets the default grey material
//! (VTK has no materials).
//!
//! Orientation: VTK's polygon normal is the right-hand rule over the listed points
//! (`vtkPolygon::ComputeNormal`), i.e. front = counter-clockwise, exactly ours; no vertex is
//! reordered. pyviewfactor (Mathis et al., AREP) uses pyvista's cell normals the same way: two
//! facets see each other when each lies in front of the other. In the canyon file the wall
//! faces +y (towards the buildings), the sky (the quarter sphere y >= 0, z >= 0, radius 50, in
//! front of the wall) faces inwards and the two buildings' faces face outwards; the ground
//! (z = 0, y >= 0, r < 50) is not in the file: the wall's factor to it is 1 minus the others.
//!
//! Errors (file:line, the line of the keyword whose data are bad; in BINARY files lines are
//! counted outside the binary blocks): a missing or unknown header,
//! truncated binary data, bad numbers, point ids out of range, array lengths that disagree
//! with the counts, a file with no polygon. Limits: `bit` arrays are refused; `STRUCTURED_*`,
//! `RECTILINEAR_GRID` and `FIELD` datasets are refused; XML VTK (`.vtu`, `.vtp`) is another
//! format.

use super::{Material, Object, Scene};
use crate::error::{Error, Result};
use crate::ids::{MaterialId, ObjectId};
use glam::DVec3;
use std::collections::HashMap;
use std::path::Path;

/// How to read a VTK file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VtkOptions {
    /// Name of the cell-data array whose values group cells into objects (`None`: the first
    /// string array, else the first integer array).
    pub group_by: Option<String>,
}

/// Loads a legacy VTK file with the default options.
pub fn load(path: &Path) -> Result<Scene> {
    load_with(path, &VtkOptions::default())
}

/// Loads a legacy VTK file.
pub fn load_with(path: &Path, options: &VtkOptions) -> Result<Scene> {
    let bytes = super::read_file(path)?;
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("vtk")
        .to_string();
    parse(&bytes, &path.display().to_string(), &stem, options)
}

/// One cell-data array.
#[derive(Clone, Debug)]
enum Array {
    Numbers {
        name: String,
        comps: usize,
        integer: bool,
        values: Vec<f64>,
    },
    Strings {
        name: String,
        values: Vec<String>,
    },
}

impl Array {
    fn name(&self) -> &str {
        match self {
            Array::Numbers { name, .. } | Array::Strings { name, .. } => name,
        }
    }
}

/// A cursor over the file: keyword lines and ASCII tokens, or raw binary blocks.
struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
    /// Text lines consumed so far (newlines inside binary blocks are not counted).
    line: usize,
    /// The line of the keyword being read: errors name it.
    key_line: usize,
    binary: bool,
    file: &'a str,
}

impl<'a> Reader<'a> {
    fn err(&self, msg: impl Into<String>) -> Error {
        Error::parse(self.file, self.key_line, msg)
    }

    /// Next line (without its end), or `None` at the end.
    fn next_line(&mut self) -> Option<&'a str> {
        if self.pos >= self.b.len() {
            return None;
        }
        let start = self.pos;
        let end = self.b[start..]
            .iter()
            .position(|&c| c == b'\n')
            .map_or(self.b.len(), |k| start + k);
        self.pos = (end + 1).min(self.b.len());
        self.line += 1;
        self.key_line = self.line;
        let s = std::str::from_utf8(&self.b[start..end]).unwrap_or("");
        Some(s.trim_end_matches('\r'))
    }

    /// Next non-blank line, split into words.
    fn keyword_line(&mut self) -> Option<Vec<&'a str>> {
        while let Some(l) = self.next_line() {
            let w: Vec<&str> = l.split_whitespace().collect();
            if !w.is_empty() {
                return Some(w);
            }
        }
        None
    }

    /// Next whitespace-separated token (ASCII data).
    fn token(&mut self) -> Result<&'a str> {
        while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
            if self.b[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.b.len() && !self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(self.err("file ends inside a data block"));
        }
        std::str::from_utf8(&self.b[start..self.pos]).map_err(|_| self.err("non-text number"))
    }

    fn bytes(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.b.len());
        let Some(end) = end else {
            return Err(self.err("file ends inside a binary data block"));
        };
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    /// After a binary block: skip the newline that ends it.
    fn end_block(&mut self) {
        if self.binary {
            while self.pos < self.b.len() && matches!(self.b[self.pos], b'\n' | b'\r' | b' ') {
                if self.b[self.pos] == b'\n' {
                    self.line += 1;
                }
                self.pos += 1;
            }
        }
    }

    /// `n` numbers of VTK type `ty`.
    fn numbers(&mut self, n: usize, ty: &str) -> Result<Vec<f64>> {
        let ty = ty.to_ascii_lowercase();
        let size = match ty.as_str() {
            "unsigned_char" | "char" => 1,
            "unsigned_short" | "short" => 2,
            "unsigned_int" | "int" | "vtkidtype" | "float" => 4,
            "unsigned_long" | "long" | "double" | "vtktypeint64" | "vtktypeuint64" => 8,
            "bit" => return Err(self.err("bit arrays are not supported")),
            _ => return Err(self.err(format!("unknown data type '{ty}'"))),
        };
        if n > self.b.len() {
            return Err(self.err(format!("{n} values cannot fit in the file")));
        }
        let mut out = Vec::with_capacity(n);
        if self.binary {
            let raw = self.bytes(n.saturating_mul(size))?;
            for c in raw.chunks_exact(size) {
                let v = match (ty.as_str(), size) {
                    ("char", 1) => c[0] as i8 as f64,
                    (_, 1) => c[0] as f64,
                    ("short", 2) => i16::from_be_bytes([c[0], c[1]]) as f64,
                    (_, 2) => u16::from_be_bytes([c[0], c[1]]) as f64,
                    ("float", 4) => f32::from_be_bytes([c[0], c[1], c[2], c[3]]) as f64,
                    ("unsigned_int", 4) => u32::from_be_bytes([c[0], c[1], c[2], c[3]]) as f64,
                    (_, 4) => i32::from_be_bytes([c[0], c[1], c[2], c[3]]) as f64,
                    ("double", 8) => {
                        f64::from_be_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])
                    }
                    ("unsigned_long" | "vtktypeuint64", 8) => {
                        u64::from_be_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f64
                    }
                    _ => {
                        i64::from_be_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f64
                    }
                };
                out.push(v);
            }
            self.end_block();
        } else {
            for _ in 0..n {
                let t = self.token()?;
                let v: f64 = t
                    .parse()
                    .map_err(|_| self.err(format!("bad number '{t}'")))?;
                out.push(v);
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            return Err(self.err("NaN or infinite value"));
        }
        Ok(out)
    }

    /// `n` strings of a `string` array.
    fn strings(&mut self, n: usize) -> Result<Vec<String>> {
        let mut out = Vec::with_capacity(n.min(self.b.len()));
        if self.binary {
            for _ in 0..n {
                let head = self.bytes(1)?[0];
                let len = match head >> 6 {
                    3 => (head & 0x3f) as usize,
                    2 => {
                        let b = self.bytes(1)?[0];
                        (u16::from_be_bytes([head & 0x3f, b])) as usize
                    }
                    1 => {
                        let b = self.bytes(3)?;
                        u32::from_be_bytes([head & 0x3f, b[0], b[1], b[2]]) as usize
                    }
                    _ => {
                        let b = self.bytes(7)?;
                        u64::from_be_bytes([head, b[0], b[1], b[2], b[3], b[4], b[5], b[6]])
                            as usize
                    }
                };
                let s = self.bytes(len)?;
                out.push(String::from_utf8_lossy(s).into_owned());
            }
            self.end_block();
        } else {
            while out.len() < n {
                let Some(l) = self.next_line() else {
                    return Err(self.err("file ends inside a string array"));
                };
                if out.is_empty() && l.trim().is_empty() {
                    continue;
                }
                out.push(percent_decode(l));
            }
        }
        Ok(out)
    }
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut k = 0;
    while k < b.len() {
        if b[k] == b'%' && k + 2 < b.len() {
            let hex = |c: u8| (c as char).to_digit(16);
            if let (Some(h), Some(l)) = (hex(b[k + 1]), hex(b[k + 2])) {
                out.push((h * 16 + l) as u8);
                k += 3;
                continue;
            }
        }
        out.push(b[k]);
        k += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn count(r: &Reader, w: &[&str], k: usize, what: &str) -> Result<usize> {
    let s = w
        .get(k)
        .ok_or_else(|| r.err(format!("{} needs {what}", w[0])))?;
    s.parse::<usize>()
        .map_err(|_| r.err(format!("{}: bad {what} '{s}'", w[0])))
}

fn as_index(v: f64) -> Option<usize> {
    (v >= 0.0 && v.fract() == 0.0 && v < usize::MAX as f64).then_some(v as usize)
}

/// Reads a cell section (`POLYGONS`, `CELLS`, ...): returns the point-id lists.
fn read_cells(r: &mut Reader, w: &[&str], new_layout: bool) -> Result<Vec<Vec<usize>>> {
    let a = count(r, w, 1, "a cell count")?;
    let b = count(r, w, 2, "a size")?;
    let bad = |r: &Reader| r.err(format!("{}: inconsistent cell data", w[0]));
    if new_layout {
        let off_line = r.keyword_line().unwrap_or_default();
        if off_line.first().copied() != Some("OFFSETS") || off_line.len() < 2 {
            return Err(r.err(format!(
                "{} needs an OFFSETS array (version 5 layout)",
                w[0]
            )));
        }
        let offsets = r.numbers(a, off_line[1])?;
        let con_line = r.keyword_line().unwrap_or_default();
        if con_line.first().copied() != Some("CONNECTIVITY") || con_line.len() < 2 {
            return Err(r.err(format!("{} needs a CONNECTIVITY array", w[0])));
        }
        let ids = r.numbers(b, con_line[1])?;
        let mut cells = Vec::with_capacity(a.saturating_sub(1));
        for k in 1..a {
            let (Some(s), Some(e)) = (as_index(offsets[k - 1]), as_index(offsets[k])) else {
                return Err(bad(r));
            };
            if s > e || e > ids.len() {
                return Err(bad(r));
            }
            let cell: Option<Vec<usize>> = ids[s..e].iter().map(|&v| as_index(v)).collect();
            cells.push(cell.ok_or_else(|| bad(r))?);
        }
        Ok(cells)
    } else {
        let ty = if r.binary { "int" } else { "double" };
        let raw = r.numbers(b, ty)?;
        let mut cells = Vec::with_capacity(a.min(raw.len()));
        let mut k = 0;
        for _ in 0..a {
            let n = raw
                .get(k)
                .copied()
                .and_then(as_index)
                .ok_or_else(|| bad(r))?;
            let ids = raw.get(k + 1..k + 1 + n).ok_or_else(|| bad(r))?;
            let cell: Option<Vec<usize>> = ids.iter().map(|&v| as_index(v)).collect();
            cells.push(cell.ok_or_else(|| bad(r))?);
            k += 1 + n;
        }
        if k != raw.len() {
            return Err(bad(r));
        }
        Ok(cells)
    }
}

/// Skips a 5.x METADATA block (to the next blank line).
fn skip_metadata(r: &mut Reader) {
    while let Some(l) = r.next_line() {
        if l.trim().is_empty() {
            break;
        }
    }
}

/// Reads the attributes of a `CELL_DATA n` / `POINT_DATA n` section until the next keyword
/// that is not an attribute; returns the arrays and that keyword line.
fn read_attributes<'a>(r: &mut Reader<'a>, n: usize) -> Result<(Vec<Array>, Option<Vec<&'a str>>)> {
    match r.keyword_line() {
        Some(w) => read_attributes_from(r, n, w),
        None => Ok((Vec::new(), None)),
    }
}

/// As [`read_attributes`], with its first keyword line `first` already read.
fn read_attributes_from<'a>(
    r: &mut Reader<'a>,
    n: usize,
    first: Vec<&'a str>,
) -> Result<(Vec<Array>, Option<Vec<&'a str>>)> {
    let mut arrays = Vec::new();
    let mut next = Some(first);
    loop {
        let Some(w) = next.take().or_else(|| r.keyword_line()) else {
            return Ok((arrays, None));
        };
        let key = w[0].to_ascii_uppercase();
        let name = w.get(1).map(|s| s.to_string()).unwrap_or_default();
        match key.as_str() {
            "SCALARS" => {
                let ty = w.get(2).copied().unwrap_or("float");
                let comps = match w.get(3) {
                    Some(c) => c
                        .parse::<usize>()
                        .map_err(|_| r.err(format!("SCALARS: bad component count '{c}'")))?,
                    None => 1,
                };
                // The optional LOOKUP_TABLE line.
                let save = (r.pos, r.line, r.key_line);
                match r.keyword_line() {
                    Some(l) if l[0].eq_ignore_ascii_case("LOOKUP_TABLE") => {}
                    _ => (r.pos, r.line, r.key_line) = save,
                }
                let values = r.numbers(n.saturating_mul(comps), ty)?;
                let integer = !matches!(ty.to_ascii_lowercase().as_str(), "float" | "double");
                arrays.push(Array::Numbers {
                    name,
                    comps,
                    integer,
                    values,
                });
            }
            "COLOR_SCALARS" => {
                let comps = count(r, &w, 2, "a component count")?;
                let ty = if r.binary { "unsigned_char" } else { "float" };
                r.numbers(n.saturating_mul(comps), ty)?;
            }
            "VECTORS" | "NORMALS" => {
                r.numbers(n.saturating_mul(3), w.get(2).copied().unwrap_or("float"))?;
            }
            "TENSORS" | "TENSORS6" => {
                let c = if key == "TENSORS" { 9 } else { 6 };
                r.numbers(n.saturating_mul(c), w.get(2).copied().unwrap_or("float"))?;
            }
            "TEXTURE_COORDINATES" => {
                let d = count(r, &w, 2, "a dimension")?;
                r.numbers(n.saturating_mul(d), w.get(3).copied().unwrap_or("float"))?;
            }
            "LOOKUP_TABLE" => {
                let size = count(r, &w, 2, "a size")?;
                let ty = if r.binary { "unsigned_char" } else { "float" };
                r.numbers(size.saturating_mul(4), ty)?;
            }
            "FIELD" => {
                let k = count(r, &w, 2, "an array count")?;
                for _ in 0..k {
                    let Some(a) = r.keyword_line() else {
                        return Err(r.err("file ends inside a FIELD"));
                    };
                    if a[0].eq_ignore_ascii_case("METADATA") {
                        skip_metadata(r);
                        continue;
                    }
                    let comps = count(r, &a, 1, "a component count")?;
                    let tuples = count(r, &a, 2, "a tuple count")?;
                    let ty = a.get(3).copied().unwrap_or("");
                    let name = a[0].to_string();
                    if ty.eq_ignore_ascii_case("string") {
                        let values = r.strings(comps.saturating_mul(tuples))?;
                        arrays.push(Array::Strings { name, values });
                    } else {
                        let values = r.numbers(comps.saturating_mul(tuples), ty)?;
                        let integer =
                            !matches!(ty.to_ascii_lowercase().as_str(), "float" | "double");
                        arrays.push(Array::Numbers {
                            name,
                            comps,
                            integer,
                            values,
                        });
                    }
                }
            }
            "METADATA" => skip_metadata(r),
            _ => return Ok((arrays, Some(w))),
        }
    }
}

/// Parses a legacy VTK file's bytes; `file` names it in messages, `stem` names the single
/// object of a file without cell data.
pub fn parse(bytes: &[u8], file: &str, stem: &str, options: &VtkOptions) -> Result<Scene> {
    let mut r = Reader {
        b: bytes,
        pos: 0,
        line: 0,
        key_line: 0,
        binary: false,
        file,
    };
    let version = r.next_line().unwrap_or("");
    let Some(v) = version.trim().strip_prefix("# vtk DataFile Version") else {
        return Err(r.err("not a legacy VTK file (no '# vtk DataFile Version' line)"));
    };
    let major: u32 = v
        .trim()
        .split('.')
        .next()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| r.err(format!("bad version '{}'", v.trim())))?;
    let new_layout = major >= 5;
    r.next_line(); // title
    match r.keyword_line().as_deref() {
        Some([w, ..]) if w.eq_ignore_ascii_case("ASCII") => r.binary = false,
        Some([w, ..]) if w.eq_ignore_ascii_case("BINARY") => r.binary = true,
        _ => return Err(r.err("expected ASCII or BINARY")),
    }
    let kind = match r.keyword_line().as_deref() {
        Some([d, k, ..]) if d.eq_ignore_ascii_case("DATASET") => k.to_ascii_uppercase(),
        _ => return Err(r.err("expected DATASET")),
    };
    if kind != "POLYDATA" && kind != "UNSTRUCTURED_GRID" {
        return Err(r.err(format!(
            "unsupported dataset '{kind}' (supported: POLYDATA, UNSTRUCTURED_GRID)"
        )));
    }
    let mut warnings = Vec::new();
    let mut points: Vec<DVec3> = Vec::new();
    // POLYDATA sections in cell-data order: verts, lines, polys, strips.
    let mut sections: [Vec<Vec<usize>>; 4] = Default::default();
    let mut ug_cells: Vec<Vec<usize>> = Vec::new();
    let mut ug_types: Vec<u32> = Vec::new();
    let mut cell_arrays: Vec<Array> = Vec::new();
    let mut cell_data_n = None;
    let mut pending = r.keyword_line();
    while let Some(w) = pending.take() {
        let line = r.line;
        let key = w[0].to_ascii_uppercase();
        match key.as_str() {
            "POINTS" => {
                let n = count(&r, &w, 1, "a point count")?;
                let ty = w.get(2).copied().unwrap_or("float");
                let v = r.numbers(n.saturating_mul(3), ty)?;
                points = v
                    .chunks_exact(3)
                    .map(|c| DVec3::new(c[0], c[1], c[2]))
                    .collect();
            }
            "VERTICES" | "LINES" | "POLYGONS" | "TRIANGLE_STRIPS" if kind == "POLYDATA" => {
                let k = ["VERTICES", "LINES", "POLYGONS", "TRIANGLE_STRIPS"]
                    .iter()
                    .position(|s| *s == key)
                    .unwrap_or(2);
                sections[k] = read_cells(&mut r, &w, new_layout)?;
            }
            "CELLS" if kind == "UNSTRUCTURED_GRID" => {
                ug_cells = read_cells(&mut r, &w, new_layout)?;
            }
            "CELL_TYPES" if kind == "UNSTRUCTURED_GRID" => {
                let n = count(&r, &w, 1, "a cell count")?;
                let ty = if r.binary { "int" } else { "double" };
                ug_types = r
                    .numbers(n, ty)?
                    .into_iter()
                    .map(|v| as_index(v).unwrap_or(0) as u32)
                    .collect();
            }
            "CELL_DATA" | "POINT_DATA" => {
                let n = count(&r, &w, 1, "a count")?;
                let (arrays, next) = read_attributes(&mut r, n)?;
                if key == "CELL_DATA" {
                    cell_arrays.extend(arrays);
                    cell_data_n = Some((n, line));
                }
                pending = next;
                continue;
            }
            "METADATA" => skip_metadata(&mut r),
            "FIELD" => {
                // Dataset-level field data (TIME, ...): read and dropped.
                r.key_line = line;
                let (_, next) = read_attributes_from(&mut r, 0, w)?;
                pending = next;
                continue;
            }
            _ => return Err(r.err(format!("unknown or misplaced keyword '{}'", w[0]))),
        }
        pending = r.keyword_line();
    }

    // Polygons with their cell index.
    let mut polys: Vec<(usize, Vec<usize>)> = Vec::new();
    let mut dropped = 0usize;
    if kind == "POLYDATA" {
        let mut cell = sections[0].len() + sections[1].len();
        dropped += cell;
        for p in &sections[2] {
            polys.push((cell, p.clone()));
            cell += 1;
        }
        for s in &sections[3] {
            for k in 0..s.len().saturating_sub(2) {
                let t = if k % 2 == 0 {
                    vec![s[k], s[k + 1], s[k + 2]]
                } else {
                    vec![s[k + 1], s[k], s[k + 2]]
                };
                polys.push((cell, t));
            }
            cell += 1;
        }
    } else {
        if ug_types.len() != ug_cells.len() {
            return Err(Error::parse(
                file,
                0,
                format!("{} cells but {} cell types", ug_cells.len(), ug_types.len()),
            ));
        }
        for (c, (ids, ty)) in ug_cells.iter().zip(&ug_types).enumerate() {
            match ty {
                5 | 7 | 9 => polys.push((c, ids.clone())),
                8 if ids.len() == 4 => polys.push((c, vec![ids[0], ids[1], ids[3], ids[2]])),
                6 => {
                    for k in 0..ids.len().saturating_sub(2) {
                        let t = if k % 2 == 0 {
                            vec![ids[k], ids[k + 1], ids[k + 2]]
                        } else {
                            vec![ids[k + 1], ids[k], ids[k + 2]]
                        };
                        polys.push((c, t));
                    }
                }
                _ => dropped += 1,
            }
        }
    }
    if dropped > 0 {
        warnings.push(format!(
            "{file}: {dropped} cells that are not polygons (points, lines, volumes) ignored"
        ));
    }
    let n_cells = if kind == "POLYDATA" {
        sections.iter().map(Vec::len).sum()
    } else {
        ug_cells.len()
    };

    // Group cells.
    let chosen = match &options.group_by {
        Some(name) => Some(
            cell_arrays
                .iter()
                .find(|a| a.name() == name)
                .ok_or_else(|| {
                    let valid: Vec<&str> = cell_arrays.iter().map(Array::name).collect();
                    Error::UnknownName {
                        kind: "VTK cell-data array",
                        name: name.clone(),
                        valid: valid.join(", "),
                    }
                })?,
        ),
        None => cell_arrays
            .iter()
            .find(|a| matches!(a, Array::Strings { .. }))
            .or_else(|| {
                cell_arrays.iter().find(|a| {
                    matches!(
                        a,
                        Array::Numbers {
                            comps: 1,
                            integer: true,
                            ..
                        }
                    )
                })
            }),
    };
    let group_of = |c: usize| -> Result<String> {
        match chosen {
            None => Ok(stem.to_string()),
            Some(Array::Strings { values, name }) => values.get(c).cloned().ok_or_else(|| {
                Error::parse(
                    file,
                    cell_data_n.map_or(0, |x| x.1),
                    format!("array '{name}' has fewer values than cells"),
                )
            }),
            Some(Array::Numbers {
                values,
                name,
                comps,
                ..
            }) => values
                .get(c * comps)
                .map(|v| format!("{name}={v}"))
                .ok_or_else(|| {
                    Error::parse(
                        file,
                        cell_data_n.map_or(0, |x| x.1),
                        format!("array '{name}' has fewer values than cells"),
                    )
                }),
        }
    };
    if let Some((n, line)) = cell_data_n {
        if chosen.is_some() && n != n_cells {
            return Err(Error::parse(
                file,
                line,
                format!("CELL_DATA {n} but the file has {n_cells} cells"),
            ));
        }
    }

    let mut scene = Scene {
        source: file.to_string(),
        materials: vec![Material::default_grey()],
        ..Default::default()
    };
    let mut ids: HashMap<String, ObjectId> = HashMap::new();
    let mut degenerate = 0usize;
    for (c, p) in &polys {
        let mut v = Vec::with_capacity(p.len());
        for &i in p {
            let q = points.get(i).ok_or_else(|| {
                Error::parse(
                    file,
                    0,
                    format!(
                        "cell {c} uses point {i}, but there are {} points",
                        points.len()
                    ),
                )
            })?;
            v.push(*q);
        }
        let name = group_of(*c)?;
        let next = ObjectId::from(scene.objects.len());
        let object = *ids.entry(name.clone()).or_insert_with(|| next);
        if object == next {
            scene.objects.push(Object { name });
        }
        if scene.add_polygon(&v, object, MaterialId(0), 0) == 0 {
            degenerate += 1;
        }
    }
    if degenerate > 0 {
        warnings.push(format!("{file}: {degenerate} zero-area cells dropped"));
    }
    if scene.surfaces.is_empty() {
        return Err(Error::parse(file, 0, "the file has no polygons"));
    }
    scene.warnings = warnings;
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> VtkOptions {
        VtkOptions::default()
    }

    const ASCII_POLY: &str = "# vtk DataFile Version 3.0\ntwo faces\nASCII\nDATASET POLYDATA\n\
        POINTS 5 float\n0 0 0 1 0 0 1 1 0 0 1 0\n0 0 1\n\
        POLYGONS 2 9\n4 0 1 2 3\n3 0 4 1\n\
        CELL_DATA 2\nSCALARS part int 1\nLOOKUP_TABLE default\n7 8\n";

    #[test]
    fn ascii_polydata_legacy_layout_with_int_groups() {
        let s = parse(ASCII_POLY.as_bytes(), "a.vtk", "a", &opts()).unwrap();
        assert_eq!(s.objects.len(), 2);
        assert_eq!(s.objects[0].name, "part=7");
        assert_eq!(s.surfaces.len(), 2);
        // Right-hand rule kept: the square faces +z, the triangle (0,0,0),(0,0,1),(1,0,0) +y.
        assert!((s.surfaces[0].normal() - DVec3::Z).length() < 1e-12);
        assert!((s.surfaces[1].normal() - DVec3::Y).length() < 1e-12);
        assert!((s.surfaces[0].area() - 1.0).abs() < 1e-12);
        // Dataset-level FIELD data (as ParaView writes TIME) are read and dropped.
        let with_time = ASCII_POLY.replace(
            "DATASET POLYDATA\n",
            "DATASET POLYDATA\nFIELD FieldData 1\nTIME 1 1 double\n0.5\n",
        );
        let t = parse(with_time.as_bytes(), "a.vtk", "a", &opts()).unwrap();
        assert_eq!(t.surfaces, s.surfaces);
    }

    #[test]
    fn ascii_unstructured_v51_with_string_field_and_metadata() {
        let t = "# vtk DataFile Version 5.1\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n\
            POINTS 4 double\n0 0 0 1 0 0 1 1 0 0 1 0\nMETADATA\nINFORMATION 0\n\n\
            CELLS 4 8\nOFFSETS vtktypeint64\n0 3 6 8\nCONNECTIVITY vtktypeint64\n0 1 2 0 2 3 0 1\n\
            CELL_TYPES 3\n5 5 3\n\
            CELL_DATA 3\nFIELD FieldData 2\nids 1 3 int\n1 2 3\nwall_names 1 3 string\nleft%20part\nright\nedge\n";
        let s = parse(t.as_bytes(), "u.vtk", "u", &opts()).unwrap();
        let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["left part", "right"]);
        assert_eq!(s.surfaces.len(), 2);
        assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings); // the line cell
        let by_ids = VtkOptions {
            group_by: Some("ids".into()),
        };
        let s = parse(t.as_bytes(), "u.vtk", "u", &by_ids).unwrap();
        assert_eq!(s.objects[1].name, "ids=2");
        let missing = VtkOptions {
            group_by: Some("nope".into()),
        };
        assert!(matches!(
            parse(t.as_bytes(), "u.vtk", "u", &missing),
            Err(Error::UnknownName { .. })
        ));
    }

    fn be_f32(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_be_bytes()).collect()
    }

    #[test]
    fn binary_legacy_unstructured_grid_and_no_cell_data() {
        let mut b =
            b"# vtk DataFile Version 4.2\nbin\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS 4 float\n"
                .to_vec();
        b.extend(be_f32(&[0., 0., 0., 2., 0., 0., 2., 2., 0., 0., 2., 0.]));
        b.extend(b"\nCELLS 1 5\n");
        for v in [4i32, 0, 1, 2, 3] {
            b.extend(v.to_be_bytes());
        }
        b.extend(b"\nCELL_TYPES 1\n");
        b.extend(9i32.to_be_bytes());
        b.extend(b"\n");
        let s = parse(&b, "b.vtk", "stem", &opts()).unwrap();
        assert_eq!(s.objects.len(), 1);
        assert_eq!(s.objects[0].name, "stem");
        assert!((s.surfaces[0].area() - 4.0).abs() < 1e-12);
        // Truncated: an error, never a panic, at every cut.
        for cut in 0..b.len() {
            let _ = parse(&b[..cut], "b.vtk", "stem", &opts());
        }
        assert!(parse(&b[..b.len() - 6], "b.vtk", "stem", &opts()).is_err());
    }

    #[test]
    fn binary_string_lengths_of_every_size() {
        let mut b =
            b"# vtk DataFile Version 5.1\ns\nBINARY\nDATASET POLYDATA\nPOINTS 3 float\n".to_vec();
        b.extend(be_f32(&[0., 0., 0., 1., 0., 0., 0., 1., 0.]));
        b.extend(b"\nPOLYGONS 2 3\nOFFSETS vtktypeint64\n");
        for v in [0i64, 3] {
            b.extend(v.to_be_bytes());
        }
        b.extend(b"\nCONNECTIVITY vtktypeint64\n");
        for v in [0i64, 1, 2] {
            b.extend(v.to_be_bytes());
        }
        b.extend(b"\nCELL_DATA 1\nFIELD FieldData 1\nname 1 1 string\n");
        let long = "x".repeat(70); // needs the two-byte prefix
        b.push(0x80);
        b.push(70);
        b.extend(long.as_bytes());
        b.extend(b"\n");
        let s = parse(&b, "s.vtk", "s", &opts()).unwrap();
        assert_eq!(s.objects[0].name, long);
    }

    #[test]
    fn errors_name_file_and_line() {
        let cases: [(&str, usize, &str); 5] = [
            ("hello\n", 1, "not a legacy VTK"),
            ("# vtk DataFile Version 3.0\nt\nASCII\nDATASET STRUCTURED_POINTS\n", 4, "unsupported dataset"),
            ("# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 1 float\n0 0 x\n", 5, "bad number"),
            ("# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 1 float\n0 0 0\nPOLYGONS 1 4\n3 0 1 2\n", 0, "point 1"),
            ("# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 1 float\n0 0 0\nPOLYGONS 1 4\n3 0 0\n", 7, "ends inside"),
        ];
        for (t, line, what) in cases {
            match parse(t.as_bytes(), "e.vtk", "e", &opts()) {
                Err(Error::Parse {
                    file,
                    line: l,
                    message,
                }) => {
                    assert_eq!(file, "e.vtk");
                    assert!(message.contains(what), "{t:?}: {message}");
                    assert_eq!(l, line, "{t:?}: {message}");
                }
                other => panic!("{t:?}: expected a parse error, got {other:?}"),
            }
        }
    }

    #[test]
    fn pyviewfactor_canyon_file() {
        // tests/data/pyviewfactor-canyon/ (provenance and licence in tests/data/README.md).
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/pyviewfactor-canyon/built_envmt.vtk");
        let s = load(&path).unwrap();
        let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["sky", "building2", "building1", "wall"]);
        let area = |k: u32| -> f64 {
            s.surfaces
                .iter()
                .filter(|x| x.object == ObjectId(k))
                .map(|x| x.area())
                .sum()
        };
        // The wall: 6 x 7.2 at y = 0 facing +y; the sky: the faceted quarter sphere y >= 0,
        // z >= 0 of radius 50 in front of the wall (area a little under pi 50^2 = 7854),
        // facing inwards.
        assert!((area(3) - 43.2).abs() < 1e-4);
        let wall = s.surfaces.iter().find(|x| x.object == ObjectId(3)).unwrap();
        assert!((wall.normal() - DVec3::Y).length() < 1e-6);
        assert!(area(0) > 0.97 * 7854.0 && area(0) < 7854.0, "{}", area(0));
        for x in s.surfaces.iter().filter(|x| x.object == ObjectId(0)) {
            let c = crate::geometry::centroid(&x.vertices);
            assert!(x.normal().dot(c) < 0.0, "sky facet faces outwards");
        }
    }
}
