//! NIST View3D input reader (`.vs3`, "vertex/surface" 3-D format).
//!
//! View3D (G. N. Walton, "Calculation of obstructed view factors by adaptive integration",
//! NISTIR 6925, 2002) reads a line-oriented text file; the first character of a line's first
//! word (either case) says what the line is:
//!
//! - `T title` — the title (kept in [`Vs3Scene::title`]).
//! - `C key=value ...` — run control (separators `=`, `,`, blanks): `encl` (1 = the surfaces
//!   form an enclosure: View3D rescales every row to sum to 1), `emit` (1 = report Hottel's
//!   total interchange factors, which include grey reflections; the rows then sum to the
//!   emittance), `eps`, `list`, `out`, `maxU`, `maxO`, `minO`, `row`, `col`, `prjD`, `maxV`.
//!   Unknown words are warnings, as in View3D.
//! - `F 3` — vertex/surface geometry; `F 3a` — the alternate "BLAST" geometry: each surface
//!   line `S # shape base cmb emit name` is followed by numbers: the lower-left corner x y z,
//!   azimuth and tilt (degrees), then `R` width height, `T` x1 y1 x2 y2 x3 y3 or `Q` four local
//!   x y pairs (plane coordinates rotated by azimuth about z and by tilt).
//! - `V # x y z` — a vertex; numbers must run 1, 2, 3, ... (View3D's rule).
//! - `S # v1 v2 v3 v4 base cmb emit name` — a radiating surface (`v4 = 0` for a triangle):
//!   `base` > 0 makes it a subsurface lying inside the earlier surface `base` (a door in a
//!   wall: View3D reports the base without the subsurface, and so do we, by cutting the
//!   subsurface out of the base, see below); `cmb` > 0 asks for its factors to be reported
//!   combined with the earlier surface `cmb` (no chains); `emit` is the emittance (View3D
//!   clamps it to [0.001, 0.999]; so do we, with a warning); `name` is one word (View3D keeps
//!   12 characters; we keep it all).
//! - `O # v1 v2 v3 v4` — an obstruction-only surface: it blocks light but has no factors of its
//!   own; View3D requires them after all `S` surfaces.
//! - `!` starts a comment (to the end of the line), so does a `/` line; `X` (coordinate
//!   transformation) lines are ignored with a warning; `E` (`End of data`) or `*` ends the
//!   data: View3D's example files keep alternative data after it.
//! - `M` (mask) and `N` (null) surfaces are refused as unsupported.
//!
//! Orientation (checked on the shipped files): View3D lists the vertices counter-clockwise seen
//! from the side that radiates (its direction cosines are the right-hand normal), which is our
//! front. In `box345.vs3` every wall of the 3 x 4 x 5 box faces inwards and both cubes'
//! faces face outwards; subsurfaces must face the same way as their base.
//!
//! Mapping to the scene: object `k` is View3D surface `k + 1` (obstructions included), named
//! by the file (a repeated name gets `#<number>` appended, with a warning unless the repeat is
//! combined away). Its material has `rho = 1 - emit` and no emission (View3D computes factors;
//! temperatures are the user's). Obstruction-only surfaces get `rho = 0` and are listed in
//! [`Vs3Scene::obstructions`]; the `cmb` pairs are in [`Vs3Scene::combine`], and
//! [`Vs3Scene::combined`] gives the scene with each combined surface merged into its target
//! object (View3D's reported surfaces, in its order). A base surface becomes the convex pieces
//! of the base minus its subsurfaces, so its area is the base's minus theirs, as View3D's
//! `Separate` step does.
//!
//! Errors name the file and line: unknown or out-of-sequence vertex and surface numbers, bad
//! numbers (NaN or infinite included), degenerate surfaces, subsurfaces not in their base's
//! plane or not inside it, combine or base numbers that do not point at an earlier surface, a
//! file without surfaces. No input panics.

use super::{Material, Object, Scene};
use crate::error::{Error, Result};
use crate::geometry;
use crate::ids::{MaterialId, ObjectId};
use glam::DVec3;
use std::collections::HashMap;
use std::path::Path;

/// The run-control line (`C`) of a View3D file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Vs3Control {
    /// `encl=1`: the surfaces form an enclosure (rows are normalised to sum to 1).
    pub enclosure: bool,
    /// `emit=1`: View3D reports total interchange factors including emittances.
    pub emittances: bool,
    /// `eps`: View3D's adaptive-integration convergence (default 1e-4 in View3D).
    pub eps: Option<f64>,
    /// Every `key=value` pair as written, in order.
    pub values: Vec<(String, String)>,
}

/// A View3D file read into a scene, with what the scene model cannot hold.
#[derive(Clone, Debug)]
pub struct Vs3Scene {
    /// The scene: object `k` is View3D surface `k + 1`.
    pub scene: Scene,
    /// The title line.
    pub title: String,
    /// Run control.
    pub control: Vs3Control,
    /// Objects that are obstruction-only surfaces (`O`): they block, but have no factors.
    pub obstructions: Vec<ObjectId>,
    /// `(surface, target)`: the surface's factors are to be reported combined with the target.
    pub combine: Vec<(ObjectId, ObjectId)>,
    /// Emittance of each object (1 for obstruction-only surfaces, which View3D leaves out of
    /// the exchange).
    pub emittance: Vec<f64>,
}

impl Vs3Scene {
    /// The scene with every combined surface merged into its target object, as View3D reports
    /// them: objects in file order without the combined ones, obstructions remapped.
    pub fn combined(&self) -> Vs3Scene {
        let k = self.scene.objects.len();
        let mut target: Vec<usize> = (0..k).collect();
        for (s, t) in &self.combine {
            if s.index() < k && t.index() < k {
                target[s.index()] = t.index();
            }
        }
        let mut new_id = vec![usize::MAX; k];
        let mut objects = Vec::new();
        let mut emittance = Vec::new();
        for o in 0..k {
            if target[o] == o {
                new_id[o] = objects.len();
                objects.push(self.scene.objects[o].clone());
                emittance.push(self.emittance[o]);
            }
        }
        // Targets always precede their surfaces, and chains are refused, so one pass maps all.
        let map = |o: usize| new_id[target[o]];
        let mut scene = self.scene.clone();
        scene.objects = objects;
        for s in &mut scene.surfaces {
            s.object = ObjectId::from(map(s.object.index()));
        }
        Vs3Scene {
            scene,
            title: self.title.clone(),
            control: self.control.clone(),
            obstructions: self
                .obstructions
                .iter()
                .map(|o| ObjectId::from(map(o.index())))
                .collect(),
            combine: Vec::new(),
            emittance,
        }
    }
}

/// Reads a View3D `.vs3` file from disk.
pub fn load(path: &Path) -> Result<Vs3Scene> {
    let bytes = super::read_file(path)?;
    parse(
        &String::from_utf8_lossy(&bytes),
        &path.display().to_string(),
    )
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Radiating,
    Obstruction,
}

struct RawSurface {
    kind: Kind,
    vertices: Vec<DVec3>,
    base: usize,
    cmb: usize,
    emit: f64,
    name: String,
    line: usize,
}

/// Parses View3D text; `file` names it in messages.
pub fn parse(text: &str, file: &str) -> Result<Vs3Scene> {
    let err = |line: usize, msg: String| Error::parse(file, line, msg);
    let mut title = String::new();
    let mut control = Vs3Control::default();
    let mut alternate = false;
    let mut vertices: Vec<DVec3> = Vec::new();
    let mut surfaces: Vec<RawSurface> = Vec::new();
    let mut warnings: Vec<String> = Vec::new();
    let mut seen_obstruction = false;

    let lines: Vec<&str> = text.lines().collect();
    let mut k = 0;
    while k < lines.len() {
        let line_no = k + 1;
        let line = strip_comment(lines[k]);
        k += 1;
        let mut words = line.split_whitespace();
        let Some(first) = words.next() else { continue };
        let key = first.chars().next().map(|c| c.to_ascii_uppercase());
        match key {
            Some('T') => title = words.collect::<Vec<_>>().join(" "),
            Some('C') => parse_control(&words.collect::<Vec<_>>().join(" "), &mut control)
                .map_err(|m| err(line_no, m))?,
            Some('F') => match words.next() {
                Some("3") => alternate = false,
                Some(w) if w.eq_ignore_ascii_case("3a") => alternate = true,
                other => {
                    return Err(err(
                        line_no,
                        format!(
                            "unsupported geometry format '{}' (supported: 3, 3a)",
                            other.unwrap_or("")
                        ),
                    ))
                }
            },
            Some('V') => {
                let n = int(words.next(), "vertex number").map_err(|m| err(line_no, m))?;
                if n != vertices.len() + 1 {
                    return Err(err(
                        line_no,
                        format!(
                            "vertex {n} out of sequence (expected {})",
                            vertices.len() + 1
                        ),
                    ));
                }
                let mut c = [0.0; 3];
                for (j, v) in c.iter_mut().enumerate() {
                    *v = real(words.next(), ["x", "y", "z"][j]).map_err(|m| err(line_no, m))?;
                }
                vertices.push(DVec3::from_array(c));
            }
            Some(c @ ('S' | 'O')) => {
                let kind = if c == 'S' {
                    Kind::Radiating
                } else {
                    Kind::Obstruction
                };
                let n = int(words.next(), "surface number").map_err(|m| err(line_no, m))?;
                if n != surfaces.len() + 1 {
                    return Err(err(
                        line_no,
                        format!(
                            "surface {n} out of sequence (expected {})",
                            surfaces.len() + 1
                        ),
                    ));
                }
                if kind == Kind::Obstruction {
                    seen_obstruction = true;
                } else if seen_obstruction {
                    return Err(err(
                        line_no,
                        format!("radiating surface {n} after an obstruction surface: View3D needs all S surfaces first"),
                    ));
                }
                let mut shape = None;
                let verts = if alternate {
                    shape = words.next().map(|w| w.to_ascii_uppercase());
                    Vec::new()
                } else {
                    let mut v = Vec::with_capacity(4);
                    for j in 0..4 {
                        let id = int(words.next(), "vertex number").map_err(|m| err(line_no, m))?;
                        if id == 0 && j == 3 {
                            break;
                        }
                        if id == 0 || id > vertices.len() {
                            return Err(err(
                                line_no,
                                format!(
                                    "surface {n}: vertex {id} is not defined (vertices defined so far: {})",
                                    vertices.len()
                                ),
                            ));
                        }
                        v.push(vertices[id - 1]);
                    }
                    v
                };
                let (base, cmb, emit, name) = if kind == Kind::Radiating {
                    let base = int(words.next(), "base surface").map_err(|m| err(line_no, m))?;
                    let cmb = int(words.next(), "combine surface").map_err(|m| err(line_no, m))?;
                    let emit = real(words.next(), "emittance").map_err(|m| err(line_no, m))?;
                    let name = words.next().map(str::to_string);
                    (base, cmb, emit, name)
                } else {
                    (0, 0, 1.0, None)
                };
                let verts = if alternate {
                    let (v, next) = blast_geometry(&lines, k, shape.as_deref(), n)
                        .map_err(|(l, m)| err(l, m))?;
                    k = next;
                    v
                } else {
                    verts
                };
                let name = name.unwrap_or_else(|| format!("s{n}"));
                surfaces.push(RawSurface {
                    kind,
                    vertices: verts,
                    base,
                    cmb,
                    emit,
                    name,
                    line: line_no,
                });
            }
            Some('M' | 'N') => {
                return Err(err(
                    line_no,
                    "mask and null surfaces (M, N) are not supported".into(),
                ))
            }
            Some('X') => warnings.push(format!(
                "{file}:{line_no}: coordinate transformation (X) ignored"
            )),
            Some('/') => {}
            Some('E' | '*') => break,
            _ => {
                return Err(err(
                    line_no,
                    format!("unknown View3D line '{first}' (expected T, C, F, V, S, O or End)"),
                ))
            }
        }
    }
    build(file, title, control, surfaces, warnings)
}

/// Removes a `!` comment.
fn strip_comment(line: &str) -> &str {
    match line.find('!') {
        Some(i) => &line[..i],
        None => line,
    }
}

fn int(w: Option<&str>, what: &str) -> std::result::Result<usize, String> {
    let w = w.ok_or_else(|| format!("missing {what}"))?;
    w.parse::<usize>()
        .map_err(|_| format!("bad {what} '{w}' (expected a non-negative integer)"))
}

fn real(w: Option<&str>, what: &str) -> std::result::Result<f64, String> {
    let w = w.ok_or_else(|| format!("missing {what}"))?;
    match w.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("bad {what} '{w}' (expected a finite number)")),
    }
}

fn parse_control(s: &str, c: &mut Vs3Control) -> std::result::Result<(), String> {
    let words: Vec<&str> = s
        .split(|ch: char| ch == '=' || ch == ',' || ch.is_whitespace())
        .filter(|w| !w.is_empty())
        .collect();
    for pair in words.chunks(2) {
        let key = pair[0];
        let value = pair.get(1).copied().unwrap_or("");
        c.values.push((key.to_string(), value.to_string()));
        let lower = key.to_ascii_lowercase();
        let flag = || -> std::result::Result<bool, String> {
            value
                .parse::<i64>()
                .map(|i| i != 0)
                .map_err(|_| format!("control '{key}': bad integer '{value}'"))
        };
        match lower.as_str() {
            "encl" => c.enclosure = flag()?,
            "emit" => c.emittances = flag()?,
            "eps" => match value.parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => c.eps = Some(x),
                _ => return Err(format!("control 'eps': bad value '{value}'")),
            },
            "list" | "out" | "maxu" | "maxo" | "mino" | "row" | "col" | "prjd" | "maxv" => {
                flag()?;
            }
            _ => {} // reported by `build` as a warning
        }
    }
    Ok(())
}

/// Reads the numbers of an `F 3a` surface from the lines starting at `k`; returns the
/// vertices and the next line to read.
fn blast_geometry(
    lines: &[&str],
    mut k: usize,
    shape: Option<&str>,
    n: usize,
) -> std::result::Result<(Vec<DVec3>, usize), (usize, String)> {
    let count = match shape {
        Some("R") => 7,
        Some("T") => 11,
        Some("Q") => 13,
        other => {
            return Err((
                k,
                format!(
                    "surface {n}: unknown shape '{}' (expected R, T or Q)",
                    other.unwrap_or("")
                ),
            ))
        }
    };
    let mut x = Vec::with_capacity(count);
    while x.len() < count {
        let Some(raw) = lines.get(k) else {
            return Err((
                k,
                format!("surface {n}: file ends inside its geometry data"),
            ));
        };
        k += 1;
        for w in strip_comment(raw).split_whitespace() {
            if x.len() == count {
                break;
            }
            x.push(real(Some(w), "geometry value").map_err(|m| (k, m))?);
        }
    }
    let llc = DVec3::new(x[0], x[1], x[2]);
    let (azm, tilt) = (x[3].to_radians(), x[4].to_radians());
    let local: Vec<(f64, f64)> = match shape {
        Some("R") => vec![(0.0, x[6]), (0.0, 0.0), (x[5], 0.0), (x[5], x[6])],
        Some("T") => (0..3).map(|j| (x[5 + 2 * j], x[6 + 2 * j])).collect(),
        _ => (0..4).map(|j| (x[5 + 2 * j], x[6 + 2 * j])).collect(),
    };
    // Local plane axes: u along the azimuth's horizontal, v up the tilted plane.
    let (ca, sa) = (-azm.cos(), azm.sin());
    let (ct, st) = (tilt.cos(), tilt.sin());
    let v = local
        .iter()
        .map(|&(u, w)| {
            DVec3::new(
                llc.x + u * ca - w * ct * sa,
                llc.y + u * sa + w * ct * ca,
                llc.z + w * st,
            )
        })
        .collect();
    Ok((v, k))
}

fn build(
    file: &str,
    title: String,
    control: Vs3Control,
    raw: Vec<RawSurface>,
    mut warnings: Vec<String>,
) -> Result<Vs3Scene> {
    let err = |line: usize, msg: String| Error::parse(file, line, msg);
    if raw.is_empty() {
        return Err(err(0, "the file has no surfaces".into()));
    }
    for (key, _) in &control.values {
        let known = [
            "encl", "emit", "eps", "list", "out", "maxu", "maxo", "mino", "row", "col", "prjd",
            "maxv",
        ];
        if !known.contains(&key.to_ascii_lowercase().as_str()) {
            warnings.push(format!("{file}: unknown control word '{key}' ignored"));
        }
    }
    let n = raw.len();
    // Validate every surface alone, then base and combine references.
    for (i, s) in raw.iter().enumerate() {
        let num = i + 1;
        let size = geometry::longest_edge(&s.vertices);
        if s.vertices.len() < 3 || geometry::area(&s.vertices) <= 1e-12 * size * size {
            return Err(err(s.line, format!("surface {num} has no area")));
        }
        if geometry::planarity_error(&s.vertices) > 1e-5 * size {
            return Err(err(
                s.line,
                format!("surface {num}: vertices not in one plane"),
            ));
        }
        if s.vertices.len() == 4 && !geometry::is_convex(&s.vertices) {
            return Err(err(s.line, format!("surface {num} is not convex")));
        }
        if s.base >= num && s.base > 0 {
            return Err(err(
                s.line,
                format!("surface {num}: base {} must be an earlier surface", s.base),
            ));
        }
        if s.cmb > 0 {
            if s.cmb >= num {
                return Err(err(
                    s.line,
                    format!(
                        "surface {num}: combine target {} must be an earlier surface",
                        s.cmb
                    ),
                ));
            }
            if raw[s.cmb - 1].cmb > 0 {
                return Err(err(
                    s.line,
                    format!(
                        "surface {num}: combine target {} is itself combined (no chains)",
                        s.cmb
                    ),
                ));
            }
        }
        if s.base > 0 {
            let b = &raw[s.base - 1];
            if b.base > 0 {
                return Err(err(
                    s.line,
                    format!("surface {num}: base {} is itself a subsurface", s.base),
                ));
            }
            let nb = geometry::normal(&b.vertices);
            let p0 = b.vertices[0];
            let eps = 1e-5 * geometry::longest_edge(&b.vertices);
            if s.vertices.iter().any(|v| nb.dot(*v - p0).abs() > eps) {
                return Err(err(
                    s.line,
                    format!(
                        "subsurface {num} is not in the plane of its base {}",
                        s.base
                    ),
                ));
            }
            if geometry::normal(&s.vertices).dot(nb) < 0.999 {
                return Err(err(
                    s.line,
                    format!(
                        "subsurface {num} must face the same way as its base {}",
                        s.base
                    ),
                ));
            }
            if !s
                .vertices
                .iter()
                .all(|v| inside_convex(&b.vertices, *v, eps))
            {
                return Err(err(
                    s.line,
                    format!("subsurface {num} is not inside its base {}", s.base),
                ));
            }
        }
    }
    // Names: unique, repeats suffixed.
    let mut used: HashMap<String, usize> = HashMap::new();
    let mut names = Vec::with_capacity(n);
    for (i, s) in raw.iter().enumerate() {
        let num = i + 1;
        let mut name = s.name.clone();
        if let Some(&first) = used.get(&name) {
            let same_group = |a: usize| {
                if raw[a - 1].cmb > 0 {
                    raw[a - 1].cmb
                } else {
                    a
                }
            };
            if same_group(first) != same_group(num) {
                warnings.push(format!(
                    "{file}:{}: surface {num} repeats the name '{name}' of surface {first}; \
                     renamed '{name}#{num}'",
                    s.line
                ));
            }
            name = format!("{name}#{num}");
        } else {
            used.insert(name.clone(), num);
        }
        names.push(name);
    }
    let mut scene = Scene {
        source: file.to_string(),
        ..Default::default()
    };
    let mut obstructions = Vec::new();
    let mut combine = Vec::new();
    let mut emittance = Vec::with_capacity(n);
    for (i, s) in raw.iter().enumerate() {
        let num = i + 1;
        let object = ObjectId::from(i);
        scene.objects.push(Object {
            name: names[i].clone(),
        });
        let rho = match s.kind {
            Kind::Obstruction => {
                obstructions.push(object);
                emittance.push(1.0);
                0.0
            }
            Kind::Radiating => {
                let mut e = s.emit;
                if !(0.00099..=0.99901).contains(&e) {
                    let c = e.clamp(0.001, 0.999);
                    warnings.push(format!(
                        "{file}:{}: surface {num} emittance {e} replaced by {c}",
                        s.line
                    ));
                    e = c;
                }
                emittance.push(e);
                1.0 - e
            }
        };
        if s.cmb > 0 {
            combine.push((object, ObjectId::from(s.cmb - 1)));
        }
        scene.materials.push(Material {
            name: names[i].clone(),
            rho: DVec3::splat(rho),
            emission: DVec3::ZERO,
        });
        // The surface minus its subsurfaces, as convex pieces.
        let mut pieces = vec![s.vertices.clone()];
        for sub in raw.iter().filter(|t| t.base == num) {
            pieces = pieces
                .iter()
                .flat_map(|p| convex_difference(p, &sub.vertices))
                .collect();
        }
        let mut added = 0;
        for p in &pieces {
            let p = clean(p);
            if p.len() >= 3 {
                added += scene.add_polygon(&p, object, MaterialId::from(i), s.line);
            }
        }
        if added == 0 {
            return Err(err(
                s.line,
                format!("surface {num} has no area left outside its subsurfaces"),
            ));
        }
    }
    scene.warnings = warnings;
    Ok(Vs3Scene {
        scene,
        title,
        control,
        obstructions,
        combine,
        emittance,
    })
}

/// Whether `x` (in the polygon's plane) is inside the convex polygon, within `eps`.
fn inside_convex(poly: &[DVec3], x: DVec3, eps: f64) -> bool {
    let n = geometry::normal(poly);
    (0..poly.len()).all(|k| {
        let a = poly[k];
        let b = poly[(k + 1) % poly.len()];
        let m = n.cross(b - a).normalize_or_zero();
        m.dot(x - a) >= -eps
    })
}

/// `p` minus `q` (convex, coplanar, same orientation) as convex pieces: for each edge of `q`,
/// the part of what is left that lies outside that edge.
fn convex_difference(p: &[DVec3], q: &[DVec3]) -> Vec<Vec<DVec3>> {
    let n = geometry::normal(q);
    let mut rest = p.to_vec();
    let mut out = Vec::new();
    let mut tmp = Vec::new();
    let min_area = 1e-10 * geometry::area(p);
    for k in 0..q.len() {
        let a = q[k];
        let b = q[(k + 1) % q.len()];
        let m = n.cross(b - a).normalize_or_zero(); // points into q
        let d = m.dot(a);
        geometry::clip_to_halfspace(&rest, -m, -d, &mut tmp);
        if tmp.len() >= 3 && geometry::area(&tmp) > min_area {
            out.push(tmp.clone());
        }
        geometry::clip_to_halfspace(&rest, m, d, &mut tmp);
        std::mem::swap(&mut rest, &mut tmp);
        if rest.len() < 3 {
            break;
        }
    }
    out
}

/// Drops repeated and collinear vertices of a convex polygon.
fn clean(p: &[DVec3]) -> Vec<DVec3> {
    let size = geometry::longest_edge(p).max(f64::MIN_POSITIVE);
    let mut v: Vec<DVec3> = Vec::with_capacity(p.len());
    for &x in p {
        if v.last().is_none_or(|l| l.distance(x) > 1e-9 * size) {
            v.push(x);
        }
    }
    while v.len() > 1 && v[0].distance(v[v.len() - 1]) <= 1e-9 * size {
        v.pop();
    }
    let mut changed = true;
    while changed && v.len() >= 3 {
        changed = false;
        for k in 0..v.len() {
            let a = v[(k + v.len() - 1) % v.len()];
            let b = v[k];
            let c = v[(k + 1) % v.len()];
            if (b - a).cross(c - b).length() <= 1e-9 * size * size {
                v.remove(k);
                changed = true;
                break;
            }
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLATES: &str = "T two plates\nC encl=0 list=1 eps=1e-5\nF 3\n\
        V 1 0 0 0\nV 2 1 0 0\nV 3 1 1 0\nV 4 0 1 0\n\
        V 5 0 0 1\nV 6 1 0 1\nV 7 1 1 1\nV 8 0 1 1\n\
        ! # v1 v2 v3 v4 base cmb emit name\n\
        S 1 1 2 3 4 0 0 0.9 bottom ! facing up\n\
        S 2 8 7 6 5 0 0 0.8 top\n\
        End of data\nV 9 junk after the end\n";

    #[test]
    fn reads_vertices_surfaces_control_and_title() {
        let v = parse(PLATES, "p.vs3").unwrap();
        assert_eq!(v.title, "two plates");
        assert!(!v.control.enclosure);
        assert_eq!(v.control.eps, Some(1e-5));
        let s = &v.scene;
        assert_eq!(s.objects.len(), 2);
        assert_eq!(s.objects[0].name, "bottom");
        assert_eq!(s.objects[1].name, "top");
        // Front = counter-clockwise: the bottom faces +z, the top faces -z (towards each other).
        assert!((s.surfaces[0].normal() - DVec3::Z).length() < 1e-12);
        assert!((s.surfaces[1].normal() + DVec3::Z).length() < 1e-12);
        assert!((s.surfaces[0].area() - 1.0).abs() < 1e-12);
        assert_eq!(v.emittance, vec![0.9, 0.8]);
        assert!((s.materials[1].rho.x - 0.2).abs() < 1e-12);
        assert!(v.obstructions.is_empty() && v.combine.is_empty());
    }

    #[test]
    fn triangles_obstructions_and_default_names() {
        let t = "F 3\nV 1 0 0 0\nV 2 1 0 0\nV 3 0 1 0\nV 4 0 0 1\n\
                 S 1 1 2 3 0 0 0 0.5\nO 2 1 2 4 0\nE\n";
        let v = parse(t, "t.vs3").unwrap();
        assert_eq!(v.scene.objects[0].name, "s1");
        assert_eq!(v.scene.surfaces[0].vertices.len(), 3);
        assert_eq!(v.obstructions, vec![ObjectId(1)]);
        assert_eq!(v.scene.materials[1].rho, DVec3::ZERO);
    }

    #[test]
    fn errors_name_file_and_line() {
        let cases = [
            ("F 3\nV 1 0 0 0\nV 3 1 0 0\n", 3, "out of sequence"),
            ("F 3\nV 1 0 0 x\n", 2, "bad z"),
            ("F 3\nV 1 0 0 nan\n", 2, "bad z"),
            ("F 3\nV 1 0 0 0\nS 1 1 2 3 0 0 0 0.9 a\n", 3, "not defined"),
            (
                "F 3\nV 1 0 0 0\nV 2 1 0 0\nV 3 2 0 0\nS 1 1 2 3 0 0 0 0.9 a\n",
                5,
                "no area",
            ),
            (
                "F 3\nV 1 0 0 0\nV 2 1 0 0\nV 3 0 1 0\nS 1 1 2 3 0 0 1 0.9 a\n",
                5,
                "earlier",
            ),
            (
                "F 3\nV 1 0 0 0\nV 2 1 0 0\nV 3 0 1 0\nS 1 1 2 3 0 0 0\n",
                5,
                "emittance",
            ),
            (
                "F 3\nV 1 0 0 0\nV 2 1 0 0\nV 3 0 1 0\nO 1 1 2 3 0\nS 2 1 2 3 0 0 0 0.9 a\n",
                6,
                "after an obstruction",
            ),
            ("F 2\n", 1, "format"),
            ("F 3\nQ 1 2 3\n", 2, "unknown View3D line"),
            ("F 3\nN 1 2 3\n", 2, "not supported"),
            ("T nothing\n", 0, "no surfaces"),
            ("C encl=x\n", 1, "bad integer"),
        ];
        for (text, line, what) in cases {
            match parse(text, "bad.vs3") {
                Err(Error::Parse {
                    file,
                    line: l,
                    message,
                }) => {
                    assert_eq!(file, "bad.vs3");
                    assert_eq!(l, line, "{text:?}: {message}");
                    assert!(message.contains(what), "{text:?}: {message}");
                }
                other => panic!("{text:?}: expected a parse error, got {other:?}"),
            }
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        let mut x = 0x9e3779b97f4a7c15u64;
        let alphabet = b"VSOTCFE!0123456789 .-e\nx3a";
        for _ in 0..300 {
            let text: String = (0..200)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    alphabet[(x % alphabet.len() as u64) as usize] as char
                })
                .collect();
            let _ = parse(&text, "fuzz.vs3");
            let _ = parse(&format!("F 3a\n{text}"), "fuzz.vs3");
        }
    }

    #[test]
    fn subsurfaces_are_cut_out_of_their_base() {
        // A 6 x 3 wall with a 1 x 2 door on its bottom edge and a 2 x 1 window inside.
        let t = "F 3\nV 1 0 0 0\nV 2 6 0 0\nV 3 6 0 3\nV 4 0 0 3\n\
                 V 5 1 0 0\nV 6 2 0 0\nV 7 2 0 2\nV 8 1 0 2\n\
                 V 9 3 0 1\nV 10 5 0 1\nV 11 5 0 2\nV 12 3 0 2\n\
                 S 1 4 3 2 1 0 0 0.9 wall\nS 2 8 7 6 5 1 0 0.9 door\nS 3 12 11 10 9 1 0 0.9 window\nE\n";
        let v = parse(t, "w.vs3").unwrap();
        let area = |o: u32| -> f64 {
            v.scene
                .surfaces
                .iter()
                .filter(|s| s.object == ObjectId(o))
                .map(|s| s.area())
                .sum()
        };
        assert!((area(0) - 14.0).abs() < 1e-9, "{}", area(0));
        assert!((area(1) - 2.0).abs() < 1e-12);
        assert!((area(2) - 2.0).abs() < 1e-12);
        let n = v.scene.surfaces[0].normal();
        for s in &v.scene.surfaces {
            assert!((s.normal() - n).length() < 1e-9);
        }
        // A subsurface sticking out of its base is refused.
        let out = t.replace("V 12 3 0 2", "V 12 3 0 4");
        assert!(parse(&out, "w.vs3").is_err());
        // A subsurface facing the other way is refused.
        let flipped = t.replace("S 3 12 11 10 9", "S 3 9 10 11 12");
        assert!(parse(&flipped, "w.vs3").is_err());
    }

    #[test]
    fn combined_merges_objects_and_keeps_obstructions() {
        let t =
            "F 3\nV 1 0 0 0\nV 2 1 0 0\nV 3 1 1 0\nV 4 0 1 0\nV 5 2 0 0\nV 6 2 1 0\nV 7 0 0 1\n\
                 S 1 1 2 3 4 0 0 0.9 floor\nS 2 2 5 6 3 0 1 0.9 floor\nS 3 1 4 7 0 0 0 0.9 wall\n\
                 O 4 1 7 2 0\nE\n";
        let v = parse(t, "c.vs3").unwrap();
        assert_eq!(v.scene.objects[1].name, "floor#2");
        assert!(v.scene.warnings.is_empty(), "{:?}", v.scene.warnings);
        assert_eq!(v.combine, vec![(ObjectId(1), ObjectId(0))]);
        let c = v.combined();
        assert_eq!(c.scene.objects.len(), 3);
        assert_eq!(c.scene.objects[0].name, "floor");
        assert_eq!(c.obstructions, vec![ObjectId(2)]);
        assert_eq!(c.emittance.len(), 3);
        let floor: f64 = c
            .scene
            .surfaces
            .iter()
            .filter(|s| s.object == ObjectId(0))
            .map(|s| s.area())
            .sum();
        assert!((floor - 2.0).abs() < 1e-12);
    }

    /// A file of `tests/data/view3d/` (copied from View3D; provenance in `tests/data/README.md`).
    fn shipped(name: &str) -> String {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/view3d")
            .join(name);
        std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    }

    #[test]
    fn alternate_format_matches_vertex_format() {
        // test4.vs3 and test4a.vs3 describe the same L-shaped room in the two formats.
        let (a, b) = (
            shipped("examples_test4.vs3"),
            shipped("examples_test4a.vs3"),
        );
        let a = parse(&a, "test4").unwrap();
        let b = parse(&b, "test4a").unwrap();
        assert_eq!(a.scene.surfaces.len(), b.scene.surfaces.len());
        for (s, t) in a.scene.surfaces.iter().zip(&b.scene.surfaces) {
            assert!((s.area() - t.area()).abs() < 1e-9, "line {}", s.line);
            assert!((s.normal() - t.normal()).length() < 1e-9, "line {}", s.line);
            for p in &s.vertices {
                assert!(
                    t.vertices.iter().any(|q| q.distance(*p) < 1e-9),
                    "line {}: {p} missing",
                    s.line
                );
            }
        }
    }

    #[test]
    fn shipped_box345_faces_into_the_box_and_out_of_the_cubes() {
        let t = shipped("examples_box345.vs3");
        let v = parse(&t, "box345").unwrap();
        assert_eq!(v.scene.objects.len(), 106);
        assert!((v.scene.total_area() - (2.0 * (12.0 + 15.0 + 20.0) + 12.0)).abs() < 1e-9);
        let centre = DVec3::new(2.5, 2.0, 1.5);
        for s in &v.scene.surfaces {
            let c = geometry::centroid(&s.vertices);
            let name = &v.scene.objects[s.object.index()].name;
            if name.starts_with('O') {
                let cube = if name.starts_with("Oa") {
                    DVec3::splat(1.5)
                } else {
                    DVec3::new(3.5, 2.5, 1.5)
                };
                assert!(s.normal().dot(c - cube) > 0.0, "{name}");
            } else {
                assert!(s.normal().dot(centre - c) > 0.0, "{name}");
            }
        }
        // S 15 repeats the name B-3-4.
        assert_eq!(v.scene.objects[14].name, "B-3-4#15");
        assert_eq!(v.scene.warnings.len(), 1);
    }
}
