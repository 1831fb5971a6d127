//! Thermal radiation: grey-body exchange between diffuse, opaque surfaces with known
//! temperatures, known net heat fluxes or no net flux (insulated, "reradiating"), optionally
//! open to an environment at a known temperature.
//!
//! # Method
//!
//! The net-radiation method (Hottel & Sarofim 1967; Incropera & DeWitt, *Fundamentals of Heat
//! and Mass Transfer*, ch. 13): the radiosity `J_i` (W/m^2) of every element obeys the same
//! equation the lighting solvers iterate, with emission `eps_i sigma T_i^4` and reflectance
//! `1 - eps_i`:
//!
//! ```text
//! J_i = eps_i sigma T_i^4 + (1 - eps_i) H_i,   H_i = sum_j F_ij J_j + F_i,env sigma T_env^4
//! q_i = J_i - H_i              (net loss, W/m^2; Q_i = q_i A_i in W)
//! ```
//!
//! Each element has exactly one known quantity: `T_i` (the first equation), or `q_i` (then
//! `J_i - sum_j F_ij J_j = q_i + F_i,env sigma T_env^4`; insulated is `q_i = 0`). Both are rows
//! of one linear system `J_i - c_i sum_j F_ij J_j = d_i` ([`solve`]), solved by LU (faer,
//! partial pivoting) up to [`ExchangeParams::dense_max`] elements and by Gauss-Seidel on `J`
//! above. Then `q_i = J_i - H_i` everywhere, and where the flux was given the temperature
//! follows from `sigma T_i^4 = J_i + q_i (1 - eps_i) / eps_i`.
//!
//! The environment (optional) is a black body at `T_env` that receives everything leaving the
//! scene: `F_i,env = 1 - sum_j F_ij` (open domains, sky). Without one, that fraction is lost
//! (an environment at 0 K) and [`Checks`] says how large it is. The environment's `power` is
//! its net loss, so `sum_i Q_i + Q_env = 0` (energy balance) for any reciprocal factors.
//!
//! # Boundary conditions (`bc.json`, [`Conditions`])
//!
//! ```json
//! {"objects": {"heater": {"emissivity": 0.8, "temperature": 1200.0},
//!              "panel":  {"emissivity": 0.4, "temperature": 500.0},
//!              "side":   {"emissivity": 0.9, "heat_flux": 0.0}},
//!  "environment": {"temperature": 300.0},
//!  "sigma": 5.670374419e-8}
//! ```
//!
//! Per object: `emissivity` (grey, diffuse, opaque: `0 < eps <= 1`; may be left out for a
//! View3D `.vs3` scene, whose emittances are used) and exactly one of `temperature` (K, > 0),
//! `heat_flux` (W/m^2, positive = net loss) or `"insulated": true` (`q = 0`). An object named
//! `"default"` applies to every object not listed. `environment` and `sigma` (default
//! [`SIGMA`], CODATA 2018) are optional. Unknown keys, missing or doubled conditions, objects
//! not in the scene and values out of range are [`Error::Parse`] errors naming the file and
//! line.
//!
//! # Results
//!
//! Per element and per object: radiosity `J`, net flux `q`, power `Q = q A` and temperature `T`.
//! An object's `q` is `Q / A`, its `J` the area mean, its `T` the given one or, where the flux
//! was given, `(sum A_e T_e^4 / A)^(1/4)` (the temperature of the mean emissive power).
//!
//! # Files
//!
//! - [`solve`]: the mixed solve (dense LU, Gauss-Seidel).
//! - [`gebhart`]: Gebhart factors, script-F, radiative conductances for network solvers.
//! - [`checks`]: reciprocity and closure checks, and the repairs (NormAF, least squares, open
//!   domain).
//! - [`run`]: the pipeline (scene or factor file -> factors -> repair -> checks -> solve).
//! - [`sparse`]: CSR factors for large scenes (ray-discovered pairs, exact kernel), never a
//!   dense matrix.
//!
//! Units are SI throughout: K, W, m, W/m^2.

pub mod checks;
pub mod gebhart;
pub mod run;
pub mod solve;
pub mod sparse;

pub use checks::{check, Checks, Repair};
pub use gebhart::{Exchange, ExchangeFormat};
pub use run::{from_factors, from_scene, Options, Report, Store};
pub use solve::{solve, ExchangeParams, Solution};
pub use sparse::{Csr, SparseParams};

use crate::error::{Error, Result};
use crate::form_factor::GroupedFactors;
use std::path::Path;

/// The Stefan-Boltzmann constant, W m^-2 K^-4 (CODATA 2018, exact in SI since 2019).
pub const SIGMA: f64 = 5.670374419e-8;

/// The one known quantity of a surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Condition {
    /// Known temperature, K.
    Temperature(f64),
    /// Known net heat flux, W/m^2, positive = net loss.
    HeatFlux(f64),
    /// No net flux (`q = 0`, reradiating).
    Insulated,
}

impl Condition {
    /// The known flux, if the flux is what is known.
    pub fn flux(&self) -> Option<f64> {
        match *self {
            Condition::Temperature(_) => None,
            Condition::HeatFlux(q) => Some(q),
            Condition::Insulated => Some(0.0),
        }
    }
}

/// Emissivity and condition of one object, as `bc.json` gives them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectCondition {
    /// Grey emissivity in (0, 1]; `None` to take the scene's (View3D emittance).
    pub emissivity: Option<f64>,
    /// The known quantity.
    pub condition: Condition,
    /// Line of `bc.json` where the object is given (for messages).
    pub line: usize,
}

/// Boundary conditions of a thermal problem (`bc.json`; see the module header).
#[derive(Clone, Debug, PartialEq)]
pub struct Conditions {
    /// Where they came from (file name), for messages.
    pub source: String,
    /// Objects by name (sorted by name).
    pub objects: Vec<(String, ObjectCondition)>,
    /// The `"default"` entry, for objects not listed.
    pub default: Option<ObjectCondition>,
    /// Environment temperature, K.
    pub environment: Option<f64>,
    /// Stefan-Boltzmann constant to use.
    pub sigma: f64,
}

/// Emissivity and condition of every object of a problem, resolved against its names.
#[derive(Clone, Debug, PartialEq)]
pub struct Resolved {
    /// Emissivity per object.
    pub emissivity: Vec<f64>,
    /// Condition per object.
    pub condition: Vec<Condition>,
}

/// 1-based line of the first occurrence of `"key"` in `text` (0 if absent).
fn line_of(text: &str, key: &str) -> usize {
    let pat = format!("\"{key}\"");
    text.find(&pat)
        .map(|at| text[..at].matches('\n').count() + 1)
        .unwrap_or(0)
}

impl Conditions {
    /// Reads `bc.json` from disk.
    pub fn load(path: &Path) -> Result<Conditions> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Conditions::parse(&text, &path.display().to_string())
    }

    /// Parses the text of a `bc.json`; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Conditions> {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| Error::parse(file, e.line(), e.to_string()))?;
        let err = |key: &str, msg: String| Error::parse(file, line_of(text, key), msg);
        let top = v
            .as_object()
            .ok_or_else(|| Error::parse(file, 1, "expected a JSON object at the top"))?;
        for k in top.keys() {
            if !matches!(k.as_str(), "objects" | "environment" | "sigma") {
                return Err(err(
                    k,
                    format!("unknown key '{k}' (valid: objects, environment, sigma)"),
                ));
            }
        }
        let sigma = match top.get("sigma") {
            None => SIGMA,
            Some(s) => match s.as_f64() {
                Some(x) if x > 0.0 && x.is_finite() => x,
                _ => {
                    return Err(err(
                        "sigma",
                        format!("sigma must be a positive number, got {s}"),
                    ))
                }
            },
        };
        let environment = match top.get("environment") {
            None | Some(serde_json::Value::Null) => None,
            Some(e) => {
                let o = e.as_object().ok_or_else(|| {
                    err(
                        "environment",
                        "environment must be {\"temperature\": K}".into(),
                    )
                })?;
                for k in o.keys() {
                    if k != "temperature" {
                        return Err(err(
                            k,
                            format!("unknown key '{k}' in environment (valid: temperature)"),
                        ));
                    }
                }
                match o.get("temperature").and_then(|t| t.as_f64()) {
                    Some(t) if t >= 0.0 && t.is_finite() => Some(t),
                    _ => {
                        return Err(err(
                            "environment",
                            "environment needs a temperature >= 0 K".into(),
                        ))
                    }
                }
            }
        };
        let objs = top
            .get("objects")
            .and_then(|o| o.as_object())
            .ok_or_else(|| Error::parse(file, 1, "missing \"objects\": {name: {...}, ...}"))?;
        let mut objects = Vec::new();
        let mut default = None;
        for (name, spec) in objs {
            let line = line_of(text, name);
            let at = |msg: String| Error::parse(file, line, format!("object '{name}': {msg}"));
            let o = spec
                .as_object()
                .ok_or_else(|| at("expected {\"emissivity\": ..., \"temperature\": ...}".into()))?;
            let mut emissivity = None;
            let mut conds = Vec::new();
            for (k, x) in o {
                let num = || {
                    x.as_f64()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| at(format!("{k} must be a finite number, got {x}")))
                };
                match k.as_str() {
                    "emissivity" => {
                        let e = num()?;
                        if !(e > 0.0 && e <= 1.0) {
                            return Err(at(format!("emissivity must be in (0, 1], got {e}")));
                        }
                        emissivity = Some(e);
                    }
                    "temperature" => {
                        let t = num()?;
                        if t <= 0.0 {
                            return Err(at(format!("temperature must be > 0 K, got {t}")));
                        }
                        conds.push(Condition::Temperature(t));
                    }
                    "heat_flux" => conds.push(Condition::HeatFlux(num()?)),
                    "insulated" => match x.as_bool() {
                        Some(true) => conds.push(Condition::Insulated),
                        Some(false) => {}
                        None => {
                            return Err(at(format!("insulated must be true or false, got {x}")))
                        }
                    },
                    _ => {
                        return Err(at(format!(
                            "unknown key '{k}' (valid: emissivity, temperature, heat_flux, \
                             insulated)"
                        )))
                    }
                }
            }
            let condition = match conds.as_slice() {
                [c] => *c,
                [] => {
                    return Err(at(
                        "needs one of temperature, heat_flux or \"insulated\": true".into(),
                    ))
                }
                _ => {
                    return Err(at(
                        "give exactly one of temperature, heat_flux, insulated".into()
                    ))
                }
            };
            let oc = ObjectCondition {
                emissivity,
                condition,
                line,
            };
            if name == "default" {
                default = Some(oc);
            } else {
                objects.push((name.clone(), oc));
            }
        }
        Ok(Conditions {
            source: file.to_string(),
            objects,
            default,
            environment,
            sigma,
        })
    }

    /// Emissivity and condition of every object `names[k]`; `scene_emissivity` (View3D
    /// emittances) fills emissivities the file leaves out. Errors: an object of the file that
    /// is not in `names`, an object with no condition and no `"default"`, no emissivity.
    pub fn resolve(&self, names: &[String], scene_emissivity: Option<&[f64]>) -> Result<Resolved> {
        for (name, oc) in &self.objects {
            if !names.contains(name) {
                return Err(Error::parse(
                    &self.source,
                    oc.line,
                    format!(
                        "object '{name}' is not in the scene (objects: {})",
                        names.join(", ")
                    ),
                ));
            }
        }
        let mut emissivity = Vec::with_capacity(names.len());
        let mut condition = Vec::with_capacity(names.len());
        for (k, name) in names.iter().enumerate() {
            let oc = self
                .objects
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, c)| *c)
                .or(self.default)
                .ok_or_else(|| {
                    Error::parse(
                        &self.source,
                        0,
                        format!("object '{name}' has no condition (and there is no \"default\")"),
                    )
                })?;
            let eps = oc
                .emissivity
                .or_else(|| scene_emissivity.and_then(|e| e.get(k).copied()))
                .ok_or_else(|| {
                    Error::parse(
                        &self.source,
                        oc.line,
                        format!("object '{name}' has no emissivity (the scene gives none)"),
                    )
                })?;
            if !(eps > 0.0 && eps <= 1.0) {
                return Err(Error::parse(
                    &self.source,
                    oc.line,
                    format!("object '{name}': emissivity must be in (0, 1], got {eps}"),
                ));
            }
            emissivity.push(eps);
            condition.push(oc.condition);
        }
        Ok(Resolved {
            emissivity,
            condition,
        })
    }
}

/// A factor matrix the exchange can use: dense (object factors) or sparse ([`Csr`]).
pub trait Factors: Sync {
    /// Number of surfaces.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Area of surface `i`, m^2.
    fn area(&self, i: usize) -> f64;
    /// Calls `f(j, F_ij)` for every stored (non-zero) factor of row `i`.
    fn for_each(&self, i: usize, f: &mut dyn FnMut(usize, f64));
    /// F_ij (0 when not stored).
    fn get(&self, i: usize, j: usize) -> f64;
    /// Stored entries.
    fn nnz(&self) -> usize;
    /// Sum of row `i`.
    fn row_sum(&self, i: usize) -> f64 {
        let mut s = 0.0;
        self.for_each(i, &mut |_, f| s += f);
        s
    }
}

/// A dense row-major factor matrix with areas (object factors, small meshes).
#[derive(Clone, Debug, PartialEq)]
pub struct Dense {
    /// Size.
    pub n: usize,
    /// Areas, m^2.
    pub area: Vec<f64>,
    /// `data[i * n + j]` = F_ij.
    pub data: Vec<f64>,
}

impl Dense {
    /// From grouped factors (the `view-factors` JSON: names, areas, matrix). Errors: a
    /// non-square matrix, lengths that differ, an area that is not positive, a factor that is
    /// negative or not finite.
    pub fn from_grouped(g: &GroupedFactors) -> Result<Dense> {
        let n = g.names.len();
        if g.areas.len() != n || g.matrix.len() != n || g.matrix.iter().any(|r| r.len() != n) {
            return Err(Error::InvalidArgument(format!(
                "factors: {} names, {} areas and a {} x {} matrix must all have one size",
                n,
                g.areas.len(),
                g.matrix.len(),
                g.matrix.first().map_or(0, Vec::len)
            )));
        }
        if let Some(k) = g.areas.iter().position(|a| !(*a > 0.0 && a.is_finite())) {
            return Err(Error::InvalidArgument(format!(
                "factors: area of '{}' is {}, must be > 0",
                g.names[k], g.areas[k]
            )));
        }
        let data: Vec<f64> = g.matrix.iter().flatten().copied().collect();
        if let Some(k) = data.iter().position(|f| !(*f >= 0.0 && f.is_finite())) {
            return Err(Error::InvalidArgument(format!(
                "factors: F from '{}' to '{}' is {}, must be finite and >= 0",
                g.names[k / n],
                g.names[k % n],
                data[k]
            )));
        }
        Ok(Dense {
            n,
            area: g.areas.clone(),
            data,
        })
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.n..(i + 1) * self.n]
    }
}

impl Factors for Dense {
    fn len(&self) -> usize {
        self.n
    }
    fn area(&self, i: usize) -> f64 {
        self.area[i]
    }
    fn for_each(&self, i: usize, f: &mut dyn FnMut(usize, f64)) {
        for (j, x) in self.row(i).iter().enumerate() {
            if *x != 0.0 {
                f(j, *x);
            }
        }
    }
    fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.n + j]
    }
    fn nnz(&self) -> usize {
        self.data.iter().filter(|x| **x != 0.0).count()
    }
}

/// Reads grouped factors from the JSON `view-factors` writes (`names`, `areas`, `matrix`).
pub fn read_factors_json(path: &Path) -> Result<GroupedFactors> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let file = path.display().to_string();
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Raw {
        names: Vec<String>,
        areas: Vec<f64>,
        matrix: Vec<Vec<f64>>,
    }
    let raw: Raw =
        serde_json::from_str(&text).map_err(|e| Error::parse(&file, e.line(), e.to_string()))?;
    let g = GroupedFactors {
        names: raw.names,
        areas: raw.areas,
        matrix: raw.matrix,
    };
    Dense::from_grouped(&g).map_err(|e| Error::parse(&file, 0, e.to_string()))?;
    Ok(g)
}

/// One object's (or element's) result.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SurfaceResult {
    /// Name.
    pub name: String,
    /// Area, m^2.
    pub area: f64,
    /// Emissivity.
    pub emissivity: f64,
    /// Temperature, K.
    pub temperature: f64,
    /// Net heat flux, W/m^2 (positive = net loss).
    pub heat_flux: f64,
    /// Net power, W (positive = net loss).
    pub power: f64,
    /// Radiosity J, W/m^2.
    pub radiosity: f64,
}

/// Per-object results from per-element ones: `group[e]` is the object of element `e`.
/// Areas and powers add; `J` is the area mean; `T` is the given temperature where every
/// element of the object had it, else `(sum A T^4 / A)^(1/4)`.
pub fn group_results(
    names: &[String],
    emissivity: &[f64],
    group: &[usize],
    factors: &dyn Factors,
    sol: &Solution,
) -> Vec<SurfaceResult> {
    let k = names.len();
    let mut area = vec![0.0; k];
    let mut power = vec![0.0; k];
    let mut aj = vec![0.0; k];
    let mut at4 = vec![0.0; k];
    for (e, &o) in group.iter().enumerate() {
        let a = factors.area(e);
        area[o] += a;
        power[o] += sol.power[e];
        aj[o] += a * sol.radiosity[e];
        at4[o] += a * sol.temperature[e].powi(4);
    }
    (0..k)
        .map(|o| {
            let a = area[o];
            let (q, j, t) = if a > 0.0 {
                (power[o] / a, aj[o] / a, (at4[o] / a).powf(0.25))
            } else {
                (0.0, 0.0, 0.0)
            };
            SurfaceResult {
                name: names[o].clone(),
                area: a,
                emissivity: emissivity[o],
                temperature: t,
                heat_flux: q,
                power: power[o],
                radiosity: j,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const BC: &str = r#"{"objects": {"heater": {"emissivity": 0.8, "temperature": 1200.0},
             "panel":  {"emissivity": 0.4, "temperature": 500.0},
             "side":   {"emissivity": 0.9, "heat_flux": 0.0}},
 "environment": {"temperature": 300.0}}"#;

    #[test]
    fn issue_example_parses() {
        let c = Conditions::parse(BC, "bc.json").unwrap();
        assert_eq!(c.objects.len(), 3);
        assert_eq!(c.environment, Some(300.0));
        assert_eq!(c.sigma, SIGMA);
        assert_eq!(c.objects[0].1.condition, Condition::Temperature(1200.0));
        assert_eq!(c.objects[2].1.condition, Condition::HeatFlux(0.0));
        assert_eq!(c.objects[1].1.line, 2);
        let names: Vec<String> = ["side", "heater", "panel"].map(String::from).to_vec();
        let r = c.resolve(&names, None).unwrap();
        assert_eq!(r.emissivity, vec![0.9, 0.8, 0.4]);
    }

    fn parse_err(text: &str) -> (usize, String) {
        match Conditions::parse(text, "bc.json").unwrap_err() {
            Error::Parse {
                file,
                line,
                message,
            } => {
                assert_eq!(file, "bc.json");
                (line, message)
            }
            e => panic!("not a parse error: {e}"),
        }
    }

    #[test]
    fn bad_input_is_a_typed_error_with_line() {
        let (line, m) =
            parse_err("{\"objects\": {\n \"a\": {\"emissivity\": 1.5, \"temperature\": 3}}}");
        assert_eq!(line, 2);
        assert!(m.contains("emissivity"), "{m}");
        let (line, m) =
            parse_err("{\"objects\": {\n\n \"a\": {\"temperature\": 3, \"heat_flux\": 1}}}");
        assert_eq!(line, 3);
        assert!(m.contains("exactly one"), "{m}");
        let (_, m) = parse_err("{\"objects\": {\"a\": {\"emisivity\": 0.5, \"insulated\": true}}}");
        assert!(m.contains("unknown key 'emisivity'"), "{m}");
        let (_, m) = parse_err("{\"objects\": {\"a\": {\"temperature\": -4}}}");
        assert!(m.contains("> 0 K"), "{m}");
        let (line, _) = parse_err("{\"objects\":\n {\"a\": }");
        assert_eq!(line, 2);
        let c =
            Conditions::parse("{\"objects\": {\"a\": {\"insulated\": true}}}", "bc.json").unwrap();
        let e = c.resolve(&["a".into()], None).unwrap_err();
        assert!(e.to_string().contains("no emissivity"), "{e}");
        let e = c.resolve(&["b".into()], None).unwrap_err();
        assert!(e.to_string().contains("not in the scene"), "{e}");
        // The scene's emittance (View3D) fills the gap.
        let r = c.resolve(&["a".into()], Some(&[0.3])).unwrap();
        assert_eq!(r.emissivity, vec![0.3]);
    }

    #[test]
    fn default_entry_covers_unlisted_objects() {
        let c = Conditions::parse(
            r#"{"objects": {"default": {"emissivity": 0.5, "insulated": true},
                            "a": {"emissivity": 1, "temperature": 400}}, "sigma": 5.67e-8}"#,
            "bc.json",
        )
        .unwrap();
        assert_eq!(c.sigma, 5.67e-8);
        let r = c.resolve(&["b".into(), "a".into()], None).unwrap();
        assert_eq!(
            r.condition,
            vec![Condition::Insulated, Condition::Temperature(400.0)]
        );
        assert_eq!(r.emissivity, vec![0.5, 1.0]);
    }
}
