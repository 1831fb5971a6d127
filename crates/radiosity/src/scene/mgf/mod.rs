//! MGF reader (Materials and Geometry Format 1.0, Greg Ward, LBNL 1995; the input of
//! RenderPark and of the classic radiosity benchmark scenes).
//!
//! Written by hand (there is no Rust MGF crate): every error names the file and line.
//!
//! # What is read
//!
//! - Geometry: `f` (polygons; holes given as MGF *seams*, an edge walked once each way, are
//!   turned back into holes), `fh` (MGF 2.0 faces with holes: contours separated by `-`), and
//!   the primitives tessellated: `sph` (latitude-longitude quads), `cyl`, `cone`, `ring`,
//!   `torus`, `prism` (closed). Curved primitives use [`Options::segments`] segments around
//!   (default 24); every piece is a planar triangle or trapezoid. Negative radii (and a
//!   negative prism length) turn the surface inward, as the format says.
//! - Vertices: `v` (the four forms: unnamed, recall, `v id =`, `v id = template`), `p`, `n`
//!   (normals only orient `ring` and `torus`; faces take the right-hand-rule normal).
//! - Contexts: `xf` transforms (`-t -rx -ry -rz -s -mx -my -mz -i N -a N`, nested, arrays
//!   repeat the enclosed entities; a mirroring transform reverses vertex order so faces keep
//!   their outside), `o` objects (nested names joined with `/`; geometry outside any object
//!   goes to object `default`), `i` includes (relative to the including file, with a
//!   transform; at most [`MAX_INCLUDE_DEPTH`] deep).
//! - Colours and materials: `c` (four forms), `cxy`, `cspec`, `cct`, `cmix`; `m` (four forms),
//!   `rd`, `ed`, `sides`. A colour is kept as CIE XYZ with Y = 1 (spectra through the CIE 1931
//!   2-degree matching functions in the analytic fit of Wyman, Sloan & Shirley 2013; `cct` is
//!   Planck's law). It is converted to linear RGB with the Rec. 709 / sRGB primaries and the
//!   *equal-energy* white point (MGF's neutral grey is equal-energy, so grey stays grey):
//!   `rho = rd * rgb(colour)`, clamped to [0, 0.999]; `ed` (emittance, lm/m^2) gives the
//!   emitted radiance `L_e = ed / pi * rgb(colour)` (photometric units: Y is luminance in
//!   cd/m^2).
//!
//! # What is not
//!
//! Specular and transmission parts (`rs`, `ts`, `td`, `ir`) are dropped with one warning per
//! entity; `ies` luminaires are skipped with a warning; unknown entities are skipped with a
//! warning (the format's own rule). `sides 2` (the default) makes a face two-sided
//! ([`Scene::add_back_sides`]: each side has its own elements, as RenderPark does unless told
//! to force one-sided surfaces); `sides 1` faces are one-sided, front by the right-hand rule.
//!
//! Errors (file:line): unknown vertex/colour/material names, too few or non-numeric arguments,
//! non-finite values, illegal radii, unbalanced `xf`/`o`, include cycles or missing include
//! files, a scene with no faces, and inputs that would exceed [`Options::max_surfaces`] or
//! [`Options::max_work`] (arrays can multiply a few lines into billions of faces).

// `!(x > 0.0)` is meant: it rejects NaN as well, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![allow(clippy::type_complexity)]

use super::{Material, Object, Scene};
use crate::error::{Error, Result};
use crate::ids::{MaterialId, ObjectId};
use glam::{DAffine3, DMat3, DVec3};
use std::collections::{BTreeMap, HashMap};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// Deepest nesting of `i` includes.
pub const MAX_INCLUDE_DEPTH: usize = 32;

/// Largest `-i N` / `-a N` count.
pub const MAX_REPEAT: u64 = 1_000_000;

/// Reader options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Segments around curved primitives (default 24, at least 3).
    pub segments: usize,
    /// Refuse scenes with more surfaces than this (default 4,000,000).
    pub max_surfaces: usize,
    /// Refuse inputs that take more than this many entity evaluations (default 50,000,000;
    /// arrays re-evaluate their contents once per instance).
    pub max_work: u64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            segments: 24,
            max_surfaces: 4_000_000,
            max_work: 50_000_000,
        }
    }
}

/// Resolves an include: (path as written, the including file's display name) -> (display name,
/// contents), or `None` when it cannot be read.
pub type IncludeResolver<'a> = dyn Fn(&str, &str) -> Option<(String, String)> + 'a;

/// Loads an MGF file from disk with default [`Options`]; includes resolve relative to the
/// including file.
pub fn load(path: &Path) -> Result<Scene> {
    let bytes = super::read_file(path)?;
    let text = String::from_utf8_lossy(&bytes);
    let resolve = |name: &str, from: &str| {
        let dir = Path::new(from)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let p: PathBuf = dir.join(name);
        let bytes = std::fs::read(&p).ok()?;
        Some((
            p.display().to_string(),
            String::from_utf8_lossy(&bytes).into_owned(),
        ))
    };
    parse(
        &text,
        &path.display().to_string(),
        &resolve,
        Options::default(),
    )
}

/// Parses MGF text. `file` names it in messages; `resolve` reads included files.
pub fn parse(text: &str, file: &str, resolve: &IncludeResolver, options: Options) -> Result<Scene> {
    let mut r = Reader::new(file, resolve, options);
    let stmts = tokenize(text, Rc::from(file));
    r.run_file(&stmts, file, 0)?;
    r.finish()
}

/// One entity: its tokens and where it is.
#[derive(Clone, Debug)]
struct Stmt {
    tokens: Vec<String>,
    file: Rc<str>,
    line: usize,
}

/// Splits text into entities: backslash-newline continues a line, `#` lines are comments.
fn tokenize(text: &str, file: Rc<str>) -> Vec<Stmt> {
    let mut out = Vec::new();
    let mut lines = text.lines().enumerate();
    while let Some((k, raw)) = lines.next() {
        let line_no = k + 1;
        let mut line = raw.trim_end().to_string();
        while line.ends_with('\\') {
            line.pop();
            match lines.next() {
                Some((_, more)) => {
                    line.push(' ');
                    line.push_str(more.trim_end());
                }
                None => break,
            }
        }
        let tokens: Vec<String> = line.split_whitespace().map(str::to_string).collect();
        match tokens.first() {
            None => continue,
            Some(t) if t.starts_with('#') => continue,
            _ => out.push(Stmt {
                tokens,
                file: file.clone(),
                line: line_no,
            }),
        }
    }
    out
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Vertex {
    p: DVec3,
    n: DVec3,
}

const NO_VERTEX: Vertex = Vertex {
    p: DVec3::ZERO,
    n: DVec3::ZERO,
};

/// A colour: CIE XYZ normalised to Y = 1.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Color(DVec3);

const GREY: Color = Color(DVec3::ONE);

#[derive(Clone, Debug, PartialEq)]
struct Mat {
    sides: u32,
    /// rd times the colour's XYZ.
    rd: DVec3,
    /// ed times the colour's XYZ.
    ed: DVec3,
}

const BLACK: Mat = Mat {
    sides: 2,
    rd: DVec3::ZERO,
    ed: DVec3::ZERO,
};

/// A named-context table: the current entry (`None` = the unnamed one) and the named ones.
struct Contexts<T: Clone> {
    named: HashMap<String, T>,
    current: Option<String>,
    unnamed: T,
    default: T,
}

impl<T: Clone> Contexts<T> {
    fn new(default: T) -> Self {
        Contexts {
            named: HashMap::new(),
            current: None,
            unnamed: default.clone(),
            default,
        }
    }

    fn get(&self) -> &T {
        match &self.current {
            Some(name) => &self.named[name],
            None => &self.unnamed,
        }
    }

    fn get_mut(&mut self) -> &mut T {
        match &self.current {
            Some(name) => self.named.get_mut(name).expect("current context exists"),
            None => &mut self.unnamed,
        }
    }

    /// The four forms of `c`, `m` and `v`.
    fn select(&mut self, args: &[String], what: &str, s: &Stmt) -> Result<()> {
        match args {
            [] => {
                self.current = None;
                self.unnamed = self.default.clone();
            }
            [id] => {
                if !self.named.contains_key(id) {
                    return Err(err(s, format!("undefined {what} '{id}'")));
                }
                self.current = Some(id.clone());
            }
            [id, eq] if eq == "=" => {
                self.named.insert(id.clone(), self.default.clone());
                self.current = Some(id.clone());
            }
            [id, eq, template] if eq == "=" => {
                let value = match self.named.get(template) {
                    Some(v) => v.clone(),
                    None => return Err(err(s, format!("undefined {what} '{template}'"))),
                };
                self.named.insert(id.clone(), value);
                self.current = Some(id.clone());
            }
            _ => {
                return Err(err(
                    s,
                    format!(
                        "expected '{what}', '{what} id', '{what} id =' or '{what} id = template'"
                    ),
                ))
            }
        }
        Ok(())
    }
}

fn err(s: &Stmt, message: impl Into<String>) -> Error {
    Error::parse(&*s.file, s.line, message)
}

struct Reader<'r> {
    file: String,
    resolve: &'r IncludeResolver<'r>,
    options: Options,
    scene: Scene,
    vertices: Contexts<Vertex>,
    colors: Contexts<Color>,
    materials: Contexts<Mat>,
    /// Transform stack (each entry the total transform in effect).
    xf: Vec<DAffine3>,
    objects: Vec<String>,
    object_ids: HashMap<String, ObjectId>,
    material_ids: HashMap<(String, [u64; 6]), MaterialId>,
    material_names: HashMap<String, usize>,
    /// Included files being read (cycle check).
    include_stack: Vec<String>,
    /// Included files, read and split into entities once.
    include_cache: HashMap<String, Option<(String, Rc<Vec<Stmt>>)>>,
    work: u64,
    unused: BTreeMap<String, (String, usize)>,
    two_sided_faces: usize,
    /// Surfaces of `sides 2` faces, as runs (consecutive runs merged).
    two_sided: Vec<std::ops::Range<usize>>,
    dropped_faces: usize,
    clamped_rho: usize,
}

impl<'r> Reader<'r> {
    fn new(file: &str, resolve: &'r IncludeResolver<'r>, options: Options) -> Self {
        Reader {
            file: file.to_string(),
            resolve,
            options: Options {
                segments: options.segments.max(3),
                ..options
            },
            scene: Scene {
                source: file.to_string(),
                ..Default::default()
            },
            vertices: Contexts::new(NO_VERTEX),
            colors: Contexts::new(GREY),
            materials: Contexts::new(BLACK),
            xf: vec![DAffine3::IDENTITY],
            objects: Vec::new(),
            object_ids: HashMap::new(),
            material_ids: HashMap::new(),
            material_names: HashMap::new(),
            include_stack: Vec::new(),
            include_cache: HashMap::new(),
            work: 0,
            unused: BTreeMap::new(),
            two_sided_faces: 0,
            two_sided: Vec::new(),
            dropped_faces: 0,
            clamped_rho: 0,
        }
    }

    fn finish(mut self) -> Result<Scene> {
        let file = self.file.clone();
        let mut backs = 0;
        for r in std::mem::take(&mut self.two_sided) {
            backs += self.scene.add_back_sides(r);
        }
        if self.two_sided_faces > 0 {
            self.scene.warnings.push(format!(
                "{file}: {} face(s) have two-sided materials ('sides 2', the MGF default): \
                 {backs} back side(s) added, each with its own elements",
                self.two_sided_faces
            ));
        }
        if self.dropped_faces > 0 {
            self.scene.warnings.push(format!(
                "{file}: dropped {} degenerate face(s) (zero area)",
                self.dropped_faces
            ));
        }
        if self.clamped_rho > 0 {
            self.scene.warnings.push(format!(
                "{file}: {} material(s) had an RGB reflectance channel outside [0, 1) after \
                 the colour conversion; clamped",
                self.clamped_rho
            ));
        }
        for (kw, (f, line)) in &self.unused {
            let what = match kw.as_str() {
                "rs" | "ts" | "td" | "ir" => "specular/transmission part ignored",
                "ies" => "IES luminaire skipped",
                _ => "unknown entity skipped",
            };
            self.scene
                .warnings
                .push(format!("{f}:{line}: {what}: '{kw}' (first at this line)"));
        }
        if self.scene.surfaces.is_empty() {
            return Err(Error::parse(&file, 0, "the scene has no faces"));
        }
        Ok(self.scene)
    }

    fn tick(&mut self, s: &Stmt) -> Result<()> {
        self.work += 1;
        if self.work > self.options.max_work {
            return Err(err(
                s,
                format!(
                    "more than {} entity evaluations (arrays too large?)",
                    self.options.max_work
                ),
            ));
        }
        Ok(())
    }

    fn run_file(&mut self, stmts: &[Stmt], file: &str, depth: usize) -> Result<()> {
        let (xf_depth, o_depth) = (self.xf.len(), self.objects.len());
        self.run(stmts, depth)?;
        if self.xf.len() != xf_depth {
            return Err(Error::parse(
                file,
                0,
                "unbalanced 'xf': a transform is not ended",
            ));
        }
        if self.objects.len() != o_depth {
            return Err(Error::parse(
                file,
                0,
                "unbalanced 'o': an object is not ended",
            ));
        }
        Ok(())
    }

    fn run(&mut self, stmts: &[Stmt], depth: usize) -> Result<()> {
        let mut i = 0;
        while i < stmts.len() {
            let s = &stmts[i];
            self.tick(s)?;
            let kw = s.tokens[0].as_str();
            let args = &s.tokens[1..];
            match kw {
                "xf" if args.is_empty() => {
                    if self.xf.len() <= 1 {
                        return Err(err(s, "'xf' end without a matching begin"));
                    }
                    self.xf.pop();
                }
                "xf" => {
                    // Find the matching end in this file: the body is run once per instance.
                    let mut level = 0usize;
                    let mut end = None;
                    for (j, t) in stmts.iter().enumerate().skip(i + 1) {
                        if t.tokens[0] == "xf" {
                            if t.tokens.len() > 1 {
                                level += 1;
                            } else if level == 0 {
                                end = Some(j);
                                break;
                            } else {
                                level -= 1;
                            }
                        }
                    }
                    let Some(end) = end else {
                        return Err(err(s, "'xf' without a matching 'xf' end in this file"));
                    };
                    let instances = parse_xform(args, s)?;
                    self.run_instances(&instances, s, |r| r.run(&stmts[i + 1..end], depth))?;
                    i = end + 1;
                    continue;
                }
                "i" => self.include(args, s, depth)?,
                "o" => {
                    if args.is_empty() {
                        if self.objects.pop().is_none() {
                            return Err(err(s, "'o' end without a matching begin"));
                        }
                    } else {
                        self.objects.push(args.join(" "));
                    }
                }
                "v" => self.vertices.select(args, "vertex", s)?,
                "p" => {
                    let p = vec3(args, s, "p")?;
                    self.vertices.get_mut().p = p;
                }
                "n" => {
                    let n = vec3(args, s, "n")?;
                    let len = n.length();
                    self.vertices.get_mut().n = if len > 0.0 && len.is_finite() {
                        n / len
                    } else {
                        DVec3::ZERO
                    };
                }
                "c" => self.colors.select(args, "colour", s)?,
                "cxy" => {
                    let [x, y] = numbers::<2>(args, s, "cxy")?;
                    // The MGF parser's rule (x, y >= 0, x + y <= 1). y = 0 (which the MGF
                    // parser and RenderPark accept) has no finite colour of unit luminance:
                    // read as neutral, with a warning.
                    if !(x >= 0.0 && y >= 0.0 && x + y <= 1.0) {
                        return Err(err(
                            s,
                            format!("cxy {x} {y}: need x >= 0, y >= 0 and x + y <= 1"),
                        ));
                    }
                    let (x, y) = if y > 0.0 {
                        (x, y)
                    } else {
                        self.scene.warnings.push(format!(
                            "{}:{}: cxy {x} 0 has no luminance; read as neutral (x = y = 1/3)",
                            s.file, s.line
                        ));
                        (1.0 / 3.0, 1.0 / 3.0)
                    };
                    *self.colors.get_mut() = Color(DVec3::new(x / y, 1.0, (1.0 - x - y) / y));
                }
                "cspec" => {
                    let (c, clipped) = cspec(args, s)?;
                    if clipped > 0 {
                        self.scene.warnings.push(format!(
                            "{}:{}: cspec: {clipped} negative spectral value(s) clipped to 0 \
                             (as RenderPark reads them)",
                            s.file, s.line
                        ));
                    }
                    *self.colors.get_mut() = c;
                }
                "cct" => {
                    let [t] = numbers::<1>(args, s, "cct")?;
                    if !(t > 0.0) {
                        return Err(err(s, format!("cct {t}: temperature must be > 0")));
                    }
                    let c = spectrum_xyz(380.0, 780.0, 401, |l| planck(l, t));
                    *self.colors.get_mut() =
                        normalise(c).ok_or_else(|| err(s, format!("cct {t}: no visible light")))?;
                }
                "cmix" => {
                    if args.is_empty() || !args.len().is_multiple_of(2) {
                        return Err(err(s, "cmix needs weight/colour pairs"));
                    }
                    let mut sum = DVec3::ZERO;
                    for pair in args.chunks(2) {
                        let w = number(&pair[0], s, "cmix weight")?;
                        let Some(c) = self.colors.named.get(&pair[1]) else {
                            return Err(err(s, format!("undefined colour '{}'", pair[1])));
                        };
                        sum += w * c.0;
                    }
                    *self.colors.get_mut() = normalise(sum)
                        .ok_or_else(|| err(s, "cmix: the weights sum to no colour"))?;
                }
                "m" => self.materials.select(args, "material", s)?,
                "sides" => {
                    let [k] = numbers::<1>(args, s, "sides")?;
                    if k != 1.0 && k != 2.0 {
                        return Err(err(s, format!("sides {k}: must be 1 or 2")));
                    }
                    self.materials.get_mut().sides = k as u32;
                }
                "rd" | "ed" => {
                    let [value] = numbers::<1>(args, s, kw)?;
                    if value < 0.0 || (kw == "rd" && value > 1.0) {
                        return Err(err(
                            s,
                            format!(
                                "{kw} {value}: out of range ({})",
                                if kw == "rd" { "0..=1" } else { ">= 0" }
                            ),
                        ));
                    }
                    let c = self.colors.get().0 * value;
                    let m = self.materials.get_mut();
                    if kw == "rd" {
                        m.rd = c;
                    } else {
                        m.ed = c;
                    }
                }
                "rs" | "ts" | "td" | "ir" | "ies" => {
                    self.unused
                        .entry(kw.to_string())
                        .or_insert_with(|| (s.file.to_string(), s.line));
                }
                "f" => {
                    if args.len() < 3 {
                        return Err(err(s, "f needs at least three vertices"));
                    }
                    let pts = self.points(args, s)?;
                    self.face(pts, s)?;
                }
                "fh" => self.face_with_holes(args, s)?,
                "sph" => self.sphere(args, s)?,
                "cyl" => {
                    if args.len() != 3 {
                        return Err(err(s, "cyl needs: v1 radius v2"));
                    }
                    let r = number(&args[1], s, "radius")?;
                    if r == 0.0 {
                        return Err(err(s, "cyl: zero radius"));
                    }
                    self.cone_between(&args[0], r, &args[2], r, s)?;
                }
                "cone" => {
                    if args.len() != 4 {
                        return Err(err(s, "cone needs: v1 rad1 v2 rad2"));
                    }
                    let r1 = number(&args[1], s, "radius")?;
                    let r2 = number(&args[3], s, "radius")?;
                    if r1 * r2 < 0.0 || (r1 == 0.0 && r2 == 0.0) {
                        return Err(err(
                            s,
                            "cone: radii must have the same sign and not both be zero",
                        ));
                    }
                    self.cone_between(&args[0], r1, &args[2], r2, s)?;
                }
                "ring" => self.ring(args, s)?,
                "torus" => self.torus(args, s)?,
                "prism" => self.prism(args, s)?,
                _ => {
                    self.unused
                        .entry(kw.to_string())
                        .or_insert_with(|| (s.file.to_string(), s.line));
                }
            }
            i += 1;
        }
        Ok(())
    }

    /// Runs `body` once per instance transform (prepended to the one in effect).
    fn run_instances(
        &mut self,
        instances: &Instances,
        s: &Stmt,
        mut body: impl FnMut(&mut Self) -> Result<()>,
    ) -> Result<()> {
        let count = instances.count();
        if count > self.options.max_work {
            return Err(err(s, format!("array of {count} instances is too large")));
        }
        let outer = *self.xf.last().expect("identity at the bottom");
        let mut index = vec![0u64; instances.arrays.len()];
        loop {
            self.tick(s)?;
            let t = instances.transform(&index);
            self.xf.push(outer * t);
            let depth = self.xf.len();
            body(self)?;
            if self.xf.len() != depth {
                return Err(err(s, "unbalanced 'xf' inside this transform"));
            }
            self.xf.pop();
            // Next instance (odometer).
            let mut k = 0;
            loop {
                if k == index.len() {
                    return Ok(());
                }
                index[k] += 1;
                if index[k] < instances.arrays[k].1 {
                    break;
                }
                index[k] = 0;
                k += 1;
            }
        }
    }

    fn include(&mut self, args: &[String], s: &Stmt, depth: usize) -> Result<()> {
        let Some(name) = args.first() else {
            return Err(err(s, "i needs a file name"));
        };
        if name.starts_with('/') || name.starts_with('\\') || name.contains(':') {
            return Err(err(
                s,
                format!("include '{name}': MGF paths must be relative (no root, no drive)"),
            ));
        }
        if depth + 1 > MAX_INCLUDE_DEPTH {
            return Err(err(
                s,
                format!("includes nested deeper than {MAX_INCLUDE_DEPTH}"),
            ));
        }
        let key = format!("{}\u{0}{name}", s.file);
        let found = match self.include_cache.get(&key) {
            Some(v) => v.clone(),
            None => {
                let v = (self.resolve)(name, &s.file).map(|(display, text)| {
                    let stmts = tokenize(&text, Rc::from(display.as_str()));
                    (display, Rc::new(stmts))
                });
                self.include_cache.insert(key, v.clone());
                v
            }
        };
        let Some((display, stmts)) = found else {
            return Err(err(s, format!("cannot read include file '{name}'")));
        };
        if self.include_stack.contains(&display) {
            return Err(err(
                s,
                format!("include cycle: '{display}' includes itself"),
            ));
        }
        let instances = parse_xform(&args[1..], s)?;
        self.include_stack.push(display.clone());
        let result = self.run_instances(&instances, s, |r| r.run_file(&stmts, &display, depth + 1));
        self.include_stack.pop();
        result
    }

    fn vertex(&self, id: &str, s: &Stmt) -> Result<Vertex> {
        self.vertices
            .named
            .get(id)
            .copied()
            .ok_or_else(|| err(s, format!("undefined vertex '{id}'")))
    }

    fn xform(&self) -> DAffine3 {
        *self.xf.last().expect("identity at the bottom")
    }

    fn points(&self, ids: &[String], s: &Stmt) -> Result<Vec<DVec3>> {
        let t = self.xform();
        ids.iter()
            .map(|id| Ok(t.transform_point3(self.vertex(id, s)?.p)))
            .collect()
    }

    fn object(&mut self) -> ObjectId {
        let name = if self.objects.is_empty() {
            "default".to_string()
        } else {
            self.objects.join("/")
        };
        if let Some(id) = self.object_ids.get(&name) {
            return *id;
        }
        self.scene.objects.push(Object { name: name.clone() });
        let id = ObjectId((self.scene.objects.len() - 1) as u32);
        self.object_ids.insert(name, id);
        id
    }

    fn material(&mut self) -> MaterialId {
        let m = self.materials.get().clone();
        let name = self
            .materials
            .current
            .clone()
            .unwrap_or_else(|| "unnamed".to_string());
        let (rho, clamped) = reflectance(m.rd);
        let emission = (xyz_to_rgb(m.ed) / PI).max(DVec3::ZERO);
        let key = (
            name.clone(),
            [
                rho.x.to_bits(),
                rho.y.to_bits(),
                rho.z.to_bits(),
                emission.x.to_bits(),
                emission.y.to_bits(),
                emission.z.to_bits(),
            ],
        );
        if let Some(id) = self.material_ids.get(&key) {
            return *id;
        }
        if clamped {
            self.clamped_rho += 1;
        }
        // A material changed after use is a new material: give it a new name.
        let uses = self.material_names.entry(name.clone()).or_insert(0);
        *uses += 1;
        let shown = if *uses == 1 {
            name
        } else {
            format!("{name}#{uses}")
        };
        self.scene.materials.push(Material {
            name: shown,
            rho,
            emission,
        });
        let id = MaterialId((self.scene.materials.len() - 1) as u32);
        self.material_ids.insert(key, id);
        id
    }

    /// Adds a polygon (already transformed), reversing it under a mirroring transform.
    fn push_polygon(&mut self, mut pts: Vec<DVec3>, s: &Stmt) -> Result<()> {
        if pts.iter().any(|p| !p.is_finite()) {
            return Err(err(s, "a vertex is not finite after the transform"));
        }
        if self.xform().matrix3.determinant() < 0.0 {
            pts.reverse();
        }
        let (object, material) = (self.object(), self.material());
        let first = self.scene.surfaces.len();
        let added = if pts.len() <= 4 {
            self.scene.add_polygon(&pts, object, material, s.line)
        } else {
            let before = self.scene.surfaces.len();
            for t in crate::mesh::polygon::triangulate_loops(&[pts]) {
                self.scene.add_polygon(&t, object, material, s.line);
            }
            self.scene.surfaces.len() - before
        };
        if added == 0 {
            self.dropped_faces += 1;
        }
        self.mark_sides(first);
        self.check_size(s)
    }

    /// Records the surfaces from `first` on as two-sided when the material says `sides 2`.
    fn mark_sides(&mut self, first: usize) {
        let end = self.scene.surfaces.len();
        if self.materials.get().sides != 2 || end == first {
            return;
        }
        self.two_sided_faces += 1;
        match self.two_sided.last_mut() {
            Some(r) if r.end == first => r.end = end,
            _ => self.two_sided.push(first..end),
        }
    }

    fn push_loops(&mut self, mut loops: Vec<Vec<DVec3>>, s: &Stmt) -> Result<()> {
        if loops.iter().flatten().any(|p| !p.is_finite()) {
            return Err(err(s, "a vertex is not finite after the transform"));
        }
        if self.xform().matrix3.determinant() < 0.0 {
            for lp in &mut loops {
                lp.reverse();
            }
        }
        let (object, material) = (self.object(), self.material());
        let before = self.scene.surfaces.len();
        for t in crate::mesh::polygon::triangulate_loops(&loops) {
            self.scene.add_polygon(&t, object, material, s.line);
        }
        if self.scene.surfaces.len() == before {
            self.dropped_faces += 1;
        }
        self.mark_sides(before);
        self.check_size(s)
    }

    fn check_size(&self, s: &Stmt) -> Result<()> {
        if self.scene.surfaces.len() > self.options.max_surfaces {
            return Err(err(
                s,
                format!(
                    "more than {} surfaces (the reader's limit)",
                    self.options.max_surfaces
                ),
            ));
        }
        Ok(())
    }

    /// An `f`: a plain polygon, or one whose seams (edges walked both ways) hide holes.
    fn face(&mut self, pts: Vec<DVec3>, s: &Stmt) -> Result<()> {
        match seam_loops(&pts) {
            Some(loops) => self.push_loops(loops, s),
            None => self.push_polygon(pts, s),
        }
    }

    fn face_with_holes(&mut self, args: &[String], s: &Stmt) -> Result<()> {
        let mut loops = Vec::new();
        for contour in args.split(|a| a == "-") {
            if contour.len() < 3 {
                return Err(err(s, "fh: every contour needs at least three vertices"));
            }
            loops.push(self.points(contour, s)?);
        }
        if loops.is_empty() {
            return Err(err(s, "fh needs at least three vertices"));
        }
        self.push_loops(loops, s)
    }

    /// A ring of `segments` directions perpendicular to `axis`: (cos, sin) combinations.
    fn circle(&self, axis: DVec3) -> Vec<DVec3> {
        let (u, v) = crate::geometry::tangent_frame(axis);
        let m = self.options.segments;
        (0..m)
            .map(|k| {
                let a = 2.0 * PI * k as f64 / m as f64;
                a.cos() * u + a.sin() * v
            })
            .collect()
    }

    fn sphere(&mut self, args: &[String], s: &Stmt) -> Result<()> {
        if args.len() != 2 {
            return Err(err(s, "sph needs: vc radius"));
        }
        let c = self.vertex(&args[0], s)?.p;
        let r = number(&args[1], s, "radius")?;
        if r == 0.0 {
            return Err(err(s, "sph: zero radius"));
        }
        let t = self.xform();
        let ring = self.circle(DVec3::Z);
        let m = ring.len();
        let rows = (m / 2).max(2);
        let at = |i: usize, k: usize| {
            let theta = PI * i as f64 / rows as f64;
            let d = theta.cos() * DVec3::Z + theta.sin() * ring[k % m];
            t.transform_point3(c + r.abs() * d)
        };
        for i in 0..rows {
            for k in 0..m {
                // Outward: counter-clockwise seen from outside.
                let mut q = if i == 0 {
                    vec![at(0, 0), at(1, k), at(1, k + 1)]
                } else if i == rows - 1 {
                    vec![at(i, k), at(rows, 0), at(i, k + 1)]
                } else {
                    vec![at(i, k), at(i + 1, k), at(i + 1, k + 1), at(i, k + 1)]
                };
                if r < 0.0 {
                    q.reverse();
                }
                self.push_polygon(q, s)?;
            }
        }
        Ok(())
    }

    /// `cyl` and `cone`: a truncated cone from `v1` (radius `r1`) to `v2` (radius `r2`).
    fn cone_between(&mut self, v1: &str, r1: f64, v2: &str, r2: f64, s: &Stmt) -> Result<()> {
        let (a, b) = (self.vertex(v1, s)?.p, self.vertex(v2, s)?.p);
        let axis = b - a;
        if !(axis.length() > 0.0) {
            return Err(err(s, "the two end vertices coincide"));
        }
        let t = self.xform();
        let dirs = self.circle(axis.normalize());
        let m = dirs.len();
        let inward = r1 < 0.0 || r2 < 0.0;
        let (r1, r2) = (r1.abs(), r2.abs());
        for k in 0..m {
            let (d0, d1) = (dirs[k], dirs[(k + 1) % m]);
            let mut q = vec![a + r1 * d0, a + r1 * d1, b + r2 * d1, b + r2 * d0];
            if r1 == 0.0 {
                q.remove(0);
            } else if r2 == 0.0 {
                q.remove(3);
            }
            if inward {
                q.reverse();
            }
            let q = q.into_iter().map(|p| t.transform_point3(p)).collect();
            self.push_polygon(q, s)?;
        }
        Ok(())
    }

    fn ring(&mut self, args: &[String], s: &Stmt) -> Result<()> {
        if args.len() != 3 {
            return Err(err(s, "ring needs: vc rmin rmax"));
        }
        let c = self.vertex(&args[0], s)?;
        if c.n == DVec3::ZERO {
            return Err(err(s, format!("ring: vertex '{}' has no normal", args[0])));
        }
        let r0 = number(&args[1], s, "rmin")?;
        let r1 = number(&args[2], s, "rmax")?;
        if !(r0 >= 0.0 && r1 > r0) {
            return Err(err(s, "ring: need 0 <= rmin < rmax"));
        }
        let t = self.xform();
        let dirs = self.circle(c.n);
        let m = dirs.len();
        if r0 == 0.0 {
            // One disk polygon: the remesher merges it back into one region anyway.
            let q = dirs
                .iter()
                .map(|d| t.transform_point3(c.p + r1 * *d))
                .collect();
            return self.push_polygon(q, s);
        }
        for k in 0..m {
            let (d0, d1) = (dirs[k], dirs[(k + 1) % m]);
            let q = [c.p + r0 * d0, c.p + r1 * d0, c.p + r1 * d1, c.p + r0 * d1]
                .into_iter()
                .map(|p| t.transform_point3(p))
                .collect();
            self.push_polygon(q, s)?;
        }
        Ok(())
    }

    fn torus(&mut self, args: &[String], s: &Stmt) -> Result<()> {
        if args.len() != 3 {
            return Err(err(s, "torus needs: vc rmin rmax"));
        }
        let c = self.vertex(&args[0], s)?;
        if c.n == DVec3::ZERO {
            return Err(err(s, format!("torus: vertex '{}' has no normal", args[0])));
        }
        let r0 = number(&args[1], s, "rmin")?;
        let r1 = number(&args[2], s, "rmax")?;
        let inward = r1 < 0.0;
        if r0 * r1 < 0.0 || !(r1.abs() > r0.abs()) {
            return Err(err(
                s,
                "torus: radii must share their sign and |rmax| > |rmin|",
            ));
        }
        let (big, small) = ((r0.abs() + r1.abs()) / 2.0, (r1.abs() - r0.abs()) / 2.0);
        let t = self.xform();
        let dirs = self.circle(c.n);
        let m = dirs.len();
        let at = |i: usize, j: usize| {
            let d = dirs[i % m];
            let phi = 2.0 * PI * j as f64 / m as f64;
            t.transform_point3(c.p + (big + small * phi.cos()) * d + small * phi.sin() * c.n)
        };
        for i in 0..m {
            for j in 0..m {
                let mut q = vec![at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                if inward {
                    q.reverse();
                }
                self.push_polygon(q, s)?;
            }
        }
        Ok(())
    }

    fn prism(&mut self, args: &[String], s: &Stmt) -> Result<()> {
        if args.len() < 4 {
            return Err(err(s, "prism needs at least three vertices and a length"));
        }
        let (ids, len) = args.split_at(args.len() - 1);
        let length = number(&len[0], s, "length")?;
        let base: Vec<DVec3> = ids
            .iter()
            .map(|id| Ok(self.vertex(id, s)?.p))
            .collect::<Result<_>>()?;
        let n = crate::geometry::vector_area(&base);
        if !(n.length() > 0.0) {
            return Err(err(s, "prism: the end face has no area"));
        }
        let off = -length * n.normalize();
        let t = self.xform();
        let tp = |p: DVec3| t.transform_point3(p);
        self.push_polygon(base.iter().map(|p| tp(*p)).collect(), s)?;
        self.push_polygon(base.iter().rev().map(|p| tp(*p + off)).collect(), s)?;
        let m = base.len();
        for k in 0..m {
            let (a, b) = (base[k], base[(k + 1) % m]);
            self.push_polygon(vec![tp(a), tp(a + off), tp(b + off), tp(b)], s)?;
        }
        Ok(())
    }
}

/// The loops of a polygon with seams: when some edge is walked both ways, those edge pairs are
/// removed and the rest is chained into closed loops (outer boundary first: the loop of largest
/// area). `None` when the polygon has no seam.
fn seam_loops(pts: &[DVec3]) -> Option<Vec<Vec<DVec3>>> {
    let m = pts.len();
    let key = |p: DVec3| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
    let mut ids: HashMap<[u64; 3], usize> = HashMap::new();
    let idx: Vec<usize> = pts
        .iter()
        .map(|p| {
            let n = ids.len();
            *ids.entry(key(*p)).or_insert(n)
        })
        .collect();
    if ids.len() == m {
        return None;
    }
    let mut edges: Vec<(usize, usize)> = (0..m)
        .map(|k| (idx[k], idx[(k + 1) % m]))
        .filter(|(a, b)| a != b)
        .collect();
    // Remove edges walked both ways (one pair per occurrence).
    let mut removed = vec![false; edges.len()];
    let mut found_seam = false;
    for i in 0..edges.len() {
        if removed[i] {
            continue;
        }
        if let Some(j) = (0..edges.len())
            .find(|&j| j != i && !removed[j] && edges[j] == (edges[i].1, edges[i].0))
        {
            removed[i] = true;
            removed[j] = true;
            found_seam = true;
        }
    }
    if !found_seam {
        return None;
    }
    let mut k = 0;
    edges.retain(|_| {
        k += 1;
        !removed[k - 1]
    });
    let mut point = vec![DVec3::ZERO; ids.len()];
    for (p, &i) in pts.iter().zip(&idx) {
        point[i] = *p;
    }
    let ends: Vec<(u32, u32)> = edges.iter().map(|&(a, b)| (a as u32, b as u32)).collect();
    let mut loops: Vec<Vec<DVec3>> = crate::mesh::remesh::chain(&ends)
        .into_iter()
        .map(|lp| lp.into_iter().map(|v| point[v as usize]).collect())
        .collect();
    if loops.is_empty() {
        return Some(Vec::new());
    }
    let big = (0..loops.len())
        .max_by(|&a, &b| {
            crate::geometry::area(&loops[a]).total_cmp(&crate::geometry::area(&loops[b]))
        })
        .unwrap_or(0);
    loops.swap(0, big);
    Some(loops)
}

/// The instance transforms of an `xf`/`i` argument list: a fixed part and arrays.
#[derive(Clone, Debug)]
struct Instances {
    /// (transform before the array's step, array count, the step): instance `k` of array
    /// `a` applies `step^k`.
    arrays: Vec<(DAffine3, u64, DAffine3)>,
    /// The transform after the last array.
    tail: DAffine3,
}

impl Instances {
    fn count(&self) -> u64 {
        self.arrays
            .iter()
            .fold(1u64, |acc, a| acc.saturating_mul(a.1))
    }

    /// The transform of instance `index` (one counter per array).
    fn transform(&self, index: &[u64]) -> DAffine3 {
        let mut t = DAffine3::IDENTITY;
        for (k, (before, _, step)) in self.arrays.iter().enumerate() {
            t = *before * t;
            t = power(*step, index[k]) * t;
        }
        self.tail * t
    }
}

fn power(t: DAffine3, mut n: u64) -> DAffine3 {
    let (mut result, mut base) = (DAffine3::IDENTITY, t);
    while n > 0 {
        if n & 1 == 1 {
            result = base * result;
        }
        base = base * base;
        n >>= 1;
    }
    result
}

/// Parses transform arguments. Each argument acts on the objects as transformed by the ones
/// before it, so the total is `A_n ... A_1`; `-i N` repeats the arguments up to the next `-i`
/// or `-a` N times; `-a N` makes N instances of the same.
fn parse_xform(args: &[String], s: &Stmt) -> Result<Instances> {
    let mut arrays = Vec::new();
    let mut current = DAffine3::IDENTITY;
    // The segment being read: (kind, count, transform so far).
    let mut segment: Option<(bool, u64)> = None;
    let mut seg = DAffine3::IDENTITY;
    let mut k = 0;
    let close = |segment: Option<(bool, u64)>,
                 seg: DAffine3,
                 current: &mut DAffine3,
                 arrays: &mut Vec<(DAffine3, u64, DAffine3)>| {
        match segment {
            None => *current = seg * *current,
            Some((false, n)) => *current = power(seg, n) * *current,
            Some((true, n)) => {
                arrays.push((*current, n, seg));
                *current = DAffine3::IDENTITY;
            }
        }
    };
    while k < args.len() {
        let a = args[k].as_str();
        let need = |c: usize| -> Result<Vec<f64>> {
            if k + c >= args.len() {
                return Err(err(s, format!("transform '{a}' needs {c} value(s)")));
            }
            args[k + 1..=k + c]
                .iter()
                .map(|t| number(t, s, a))
                .collect()
        };
        let op = match a {
            "-t" => {
                let v = need(3)?;
                k += 3;
                DAffine3::from_translation(DVec3::new(v[0], v[1], v[2]))
            }
            "-rx" | "-ry" | "-rz" => {
                let v = need(1)?;
                k += 1;
                let r = v[0].to_radians();
                DAffine3::from_mat3(match a {
                    "-rx" => DMat3::from_rotation_x(r),
                    "-ry" => DMat3::from_rotation_y(r),
                    _ => DMat3::from_rotation_z(r),
                })
            }
            "-s" => {
                let v = need(1)?;
                k += 1;
                if v[0] == 0.0 {
                    return Err(err(s, "transform '-s 0': zero scale"));
                }
                DAffine3::from_scale(DVec3::splat(v[0]))
            }
            "-mx" => DAffine3::from_scale(DVec3::new(-1.0, 1.0, 1.0)),
            "-my" => DAffine3::from_scale(DVec3::new(1.0, -1.0, 1.0)),
            "-mz" => DAffine3::from_scale(DVec3::new(1.0, 1.0, -1.0)),
            "-i" | "-a" => {
                let v = need(1)?;
                k += 1;
                let n = v[0];
                if !(n >= 1.0 && n.fract() == 0.0 && n <= MAX_REPEAT as f64) {
                    return Err(err(
                        s,
                        format!(
                            "transform '{a} {n}': count must be a whole number 1..={MAX_REPEAT}"
                        ),
                    ));
                }
                close(segment, seg, &mut current, &mut arrays);
                segment = Some((a == "-a", n as u64));
                seg = DAffine3::IDENTITY;
                k += 1;
                continue;
            }
            _ => return Err(err(s, format!("unknown transform argument '{a}'"))),
        };
        seg = op * seg;
        k += 1;
    }
    close(segment, seg, &mut current, &mut arrays);
    Ok(Instances {
        arrays,
        tail: current,
    })
}

fn number(t: &str, s: &Stmt, what: &str) -> Result<f64> {
    let v: f64 = t
        .parse()
        .map_err(|_| err(s, format!("{what}: '{t}' is not a number")))?;
    if !v.is_finite() {
        return Err(err(s, format!("{what}: {v} is not finite")));
    }
    Ok(v)
}

fn numbers<const N: usize>(args: &[String], s: &Stmt, what: &str) -> Result<[f64; N]> {
    if args.len() != N {
        return Err(err(
            s,
            format!("{what} needs {N} value(s), got {}", args.len()),
        ));
    }
    let mut out = [0.0; N];
    for (o, a) in out.iter_mut().zip(args) {
        *o = number(a, s, what)?;
    }
    Ok(out)
}

fn vec3(args: &[String], s: &Stmt, what: &str) -> Result<DVec3> {
    Ok(DVec3::from_array(numbers::<3>(args, s, what)?))
}

/// XYZ scaled to Y = 1, `None` for a colour without luminance.
fn normalise(xyz: DVec3) -> Option<Color> {
    (xyz.y > 0.0 && xyz.is_finite() && xyz.min_element() >= 0.0).then(|| Color(xyz / xyz.y))
}

/// The colour of a `cspec` and how many negative samples were clipped to 0 (measured spectra
/// such as Glassner's illuminants carry small negative noise).
fn cspec(args: &[String], s: &Stmt) -> Result<(Color, usize)> {
    if args.len() < 3 {
        return Err(err(s, "cspec needs: l_min l_max v1 v2 ..."));
    }
    let lo = number(&args[0], s, "cspec")?;
    let hi = number(&args[1], s, "cspec")?;
    if !(hi > lo && lo >= 0.0) {
        return Err(err(s, "cspec: need 0 <= l_min < l_max"));
    }
    let mut values: Vec<f64> = args[2..]
        .iter()
        .map(|a| number(a, s, "cspec"))
        .collect::<Result<_>>()?;
    let clipped = values.iter().filter(|v| **v < 0.0).count();
    values.iter_mut().for_each(|v| *v = v.max(0.0));
    let m = values.len();
    let at = |l: f64| {
        if l < lo || l > hi {
            return 0.0;
        }
        if m == 1 {
            return values[0];
        }
        let x = (l - lo) / (hi - lo) * (m - 1) as f64;
        let i = (x.floor() as usize).min(m - 2);
        let f = x - i as f64;
        values[i] * (1.0 - f) + values[i + 1] * f
    };
    normalise(spectrum_xyz(380.0, 780.0, 401, at))
        .map(|c| (c, clipped))
        .ok_or_else(|| err(s, "cspec: the spectrum has no visible light"))
}

/// XYZ of a spectrum sampled at `n` wavelengths in `[lo, hi]` nm (trapezoid rule).
fn spectrum_xyz(lo: f64, hi: f64, n: usize, f: impl Fn(f64) -> f64) -> DVec3 {
    let dl = (hi - lo) / (n - 1) as f64;
    (0..n)
        .map(|k| {
            let l = lo + k as f64 * dl;
            let w = if k == 0 || k == n - 1 { 0.5 } else { 1.0 };
            w * dl * f(l) * cie_xyz(l)
        })
        .sum()
}

/// CIE 1931 2-degree colour matching functions, the multi-lobe fit of Wyman, Sloan & Shirley,
/// "Simple analytic approximations to the CIE XYZ color matching functions" (JCGT 2013).
fn cie_xyz(l: f64) -> DVec3 {
    let g = |mu: f64, s1: f64, s2: f64| {
        let t = (l - mu) / if l < mu { s1 } else { s2 };
        (-0.5 * t * t).exp()
    };
    DVec3::new(
        1.056 * g(599.8, 37.9, 31.0) + 0.362 * g(442.0, 16.0, 26.7) - 0.065 * g(501.1, 20.4, 26.2),
        0.821 * g(568.8, 46.9, 40.5) + 0.286 * g(530.9, 16.3, 31.1),
        1.217 * g(437.0, 11.8, 36.0) + 0.681 * g(459.0, 26.0, 13.8),
    )
}

/// Planck's law at wavelength `l` nm and temperature `t` K (relative units).
fn planck(l: f64, t: f64) -> f64 {
    let x = l * 1e-9;
    let c2 = 1.438_776_877e-2;
    1.0 / (x.powi(5) * ((c2 / (x * t)).exp_m1()))
}

/// CIE XYZ -> linear RGB: Rec. 709 primaries, equal-energy white (so X = Y = Z maps to
/// R = G = B).
fn xyz_to_rgb(xyz: DVec3) -> DVec3 {
    let prim = |x: f64, y: f64| DVec3::new(x / y, 1.0, (1.0 - x - y) / y);
    let m = DMat3::from_cols(prim(0.64, 0.33), prim(0.30, 0.60), prim(0.15, 0.06));
    // Scale the primaries so that R = G = B = 1 gives the white point XYZ = (1, 1, 1).
    let scale = m.inverse() * DVec3::ONE;
    let rgb_to_xyz = DMat3::from_cols(m.x_axis * scale.x, m.y_axis * scale.y, m.z_axis * scale.z);
    rgb_to_xyz.inverse() * xyz
}

/// RGB reflectance of `rd * colour` (XYZ), clamped to [0, 0.999]; whether it was clamped.
fn reflectance(rd_xyz: DVec3) -> (DVec3, bool) {
    let rgb = xyz_to_rgb(rd_xyz);
    let clamped = rgb.clamp(DVec3::ZERO, DVec3::splat(0.999));
    (clamped, (clamped - rgb).abs().max_element() > 1e-9)
}

#[cfg(test)]
mod tests;
