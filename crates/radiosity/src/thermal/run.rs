//! The thermal pipeline the CLI (and any binding) calls: factors from a scene or from a file,
//! optional repair, checks, the mixed solve, and results per element and per object.
//!
//! From a scene: the scene is meshed ([`Options::mesh`], default one element per surface);
//! up to [`Options::dense_max_elements`] elements (default 4,000) the factors are the dense
//! matrix of the chosen form-factor method (`exact` by default); above it, or with
//! [`Options::sparse`], the sparse factors of [`super::sparse`] (the dense matrix is never
//! formed). Each element takes its object's emissivity and condition (a known flux is the same
//! per unit area on every element of the object). From grouped factors (`view-factors` JSON):
//! one surface per group.

use super::checks::{check, repair, Checks, Repair};
use super::gebhart::Exchange;
use super::solve::{solve, ExchangeParams, Solution};
use super::sparse::{sparse_factors, Csr, SparseParams, SparseStats};
use super::{group_results, Conditions, Dense, Factors, SurfaceResult};
use crate::error::Result;
use crate::form_factor::{self, GroupedFactors, MethodSettings, Occluders};
use crate::ids::ElementId;
use crate::mesh::{Mesh, MeshParams};
use crate::progress::Progress;
use crate::scene::Scene;
use std::time::Instant;

/// Options of a thermal run.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// How to mesh a scene.
    pub mesh: MeshParams,
    /// Form-factor method for dense factors (`exact`, `adaptive`, `hemicube`).
    pub method: String,
    /// Its settings.
    pub settings: MethodSettings,
    /// `Some(true)`: sparse factors; `Some(false)`: dense; `None`: by size.
    pub sparse: Option<bool>,
    /// Sparse factor parameters.
    pub sparse_params: SparseParams,
    /// Above this many elements, sparse factors (when `sparse` is `None`).
    pub dense_max_elements: usize,
    /// Repair to apply before solving.
    pub repair: Option<Repair>,
    /// What `open` repair accepts, and how far above 1 a row may sum before it is overfull.
    pub repair_tolerance: f64,
    /// Solver parameters.
    pub exchange: ExchangeParams,
    /// Memory limit for a dense element matrix, bytes.
    pub memory_limit: u128,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            mesh: MeshParams::Coarse,
            method: "exact".into(),
            settings: MethodSettings::default(),
            sparse: None,
            sparse_params: SparseParams::default(),
            dense_max_elements: 4000,
            repair: None,
            repair_tolerance: 0.1,
            exchange: ExchangeParams::default(),
            memory_limit: form_factor::DEFAULT_MATRIX_LIMIT_BYTES,
        }
    }
}

/// Factors as stored.
#[derive(Clone, Debug, PartialEq)]
pub enum Store {
    /// Dense.
    Dense(Dense),
    /// Sparse.
    Sparse(Csr),
}

impl Store {
    /// As the trait the solvers take.
    pub fn factors(&self) -> &dyn Factors {
        match self {
            Store::Dense(d) => d,
            Store::Sparse(c) => c,
        }
    }
}

/// Seconds spent per phase.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Timings {
    /// Meshing and factors.
    pub factors_s: f64,
    /// Repair and checks.
    pub checks_s: f64,
    /// The exchange solve.
    pub solve_s: f64,
}

/// Everything a thermal run produced.
#[derive(Clone, Debug)]
pub struct Report {
    /// Per object.
    pub objects: Vec<SurfaceResult>,
    /// Per element (one per object for grouped factors).
    pub elements: Vec<SurfaceResult>,
    /// Object of each element.
    pub group: Vec<usize>,
    /// Object names.
    pub names: Vec<String>,
    /// Emissivity per object.
    pub emissivity: Vec<f64>,
    /// Environment temperature, if any.
    pub environment: Option<f64>,
    /// sigma used.
    pub sigma: f64,
    /// The element solution.
    pub solution: Solution,
    /// Checks of the factors the solve used (after any repair).
    pub checks: Checks,
    /// Sparse factor statistics, when sparse.
    pub sparse: Option<SparseStats>,
    /// The factors the solve used.
    pub factors: Store,
    /// Time per phase.
    pub timings: Timings,
}

/// Runs from a scene; `scene_emissivity` per object (View3D emittances) fills what `bc` leaves
/// out.
pub fn from_scene(
    scene: &Scene,
    scene_emissivity: Option<&[f64]>,
    bc: &Conditions,
    opts: &Options,
    progress: &dyn Progress,
) -> Result<Report> {
    let t0 = Instant::now();
    let names: Vec<String> = scene.objects.iter().map(|o| o.name.clone()).collect();
    let resolved = bc.resolve(&names, scene_emissivity)?;
    let mesh = Mesh::subdivide(scene, opts.mesh)?;
    let occ = Occluders::from_mesh(&mesh);
    let sparse = opts.sparse.unwrap_or(mesh.len() > opts.dense_max_elements);
    let (store, stats) = if sparse {
        let (c, s) = sparse_factors(&mesh, &occ, &opts.sparse_params, progress)?;
        (Store::Sparse(c), Some(s))
    } else {
        let method = form_factor::method_by_name(&opts.method, &mesh, &occ, &opts.settings)?;
        let m = method.matrix(opts.memory_limit, progress)?;
        let d = Dense {
            n: m.n,
            area: mesh.area.clone(),
            data: m.data.iter().map(|x| *x as f64).collect(),
        };
        (Store::Dense(d), None)
    };
    let group: Vec<usize> = (0..mesh.len())
        .map(|e| mesh.object(ElementId::from(e)).index())
        .collect();
    let factors_s = t0.elapsed().as_secs_f64();
    let mut counters = vec![0usize; names.len()];
    let element_names: Vec<String> = group
        .iter()
        .map(|&o| {
            counters[o] += 1;
            format!("{}#{}", names[o], counters[o] - 1)
        })
        .collect();
    finish(
        store,
        stats,
        group,
        names,
        element_names,
        resolved.emissivity,
        resolved.condition,
        bc,
        opts,
        factors_s,
    )
}

/// Runs from grouped factors (the `view-factors` JSON).
pub fn from_factors(g: &GroupedFactors, bc: &Conditions, opts: &Options) -> Result<Report> {
    let resolved = bc.resolve(&g.names, None)?;
    let d = Dense::from_grouped(g)?;
    let n = d.n;
    finish(
        Store::Dense(d),
        None,
        (0..n).collect(),
        g.names.clone(),
        g.names.clone(),
        resolved.emissivity,
        resolved.condition,
        bc,
        opts,
        0.0,
    )
}

#[allow(clippy::too_many_arguments)]
fn finish(
    mut store: Store,
    sparse: Option<SparseStats>,
    group: Vec<usize>,
    names: Vec<String>,
    element_names: Vec<String>,
    emissivity: Vec<f64>,
    condition: Vec<super::Condition>,
    bc: &Conditions,
    opts: &Options,
    factors_s: f64,
) -> Result<Report> {
    let t1 = Instant::now();
    if let Some(how) = opts.repair {
        let mut c = match store {
            Store::Dense(d) => Csr::from_dense(&d),
            Store::Sparse(c) => c,
        };
        repair(&mut c, how, opts.repair_tolerance, &element_names)?;
        store = Store::Sparse(c);
    }
    let f = store.factors();
    let checks = check(f, 1e-3);
    let checks_s = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let eps_e: Vec<f64> = group.iter().map(|&o| emissivity[o]).collect();
    let cond_e: Vec<super::Condition> = group.iter().map(|&o| condition[o]).collect();
    let solution = solve(f, &eps_e, &cond_e, bc.environment, bc.sigma, &opts.exchange)?;
    let solve_s = t2.elapsed().as_secs_f64();
    let objects = group_results(&names, &emissivity, &group, f, &solution);
    let elements = (0..f.len())
        .map(|e| SurfaceResult {
            name: element_names[e].clone(),
            area: f.area(e),
            emissivity: eps_e[e],
            temperature: solution.temperature[e],
            heat_flux: solution.heat_flux[e],
            power: solution.power[e],
            radiosity: solution.radiosity[e],
        })
        .collect();
    Ok(Report {
        objects,
        elements,
        group,
        names,
        emissivity,
        environment: bc.environment,
        sigma: bc.sigma,
        solution,
        checks,
        sparse,
        factors: store,
        timings: Timings {
            factors_s,
            checks_s,
            solve_s,
        },
    })
}

impl Report {
    /// Object-to-object factors (area weighted) of the factors used.
    pub fn object_factors(&self) -> Dense {
        let k = self.names.len();
        let f = self.factors.factors();
        let mut area = vec![0.0; k];
        let mut g = vec![0.0; k * k];
        for e in 0..f.len() {
            let a = self.group[e];
            let ae = f.area(e);
            area[a] += ae;
            f.for_each(e, &mut |j, x| g[a * k + self.group[j]] += ae * x);
        }
        for a in 0..k {
            for b in 0..k {
                g[a * k + b] /= area[a];
            }
        }
        Dense {
            n: k,
            area,
            data: g,
        }
    }

    /// Gebhart factors, script-F and conductances between objects.
    pub fn exchange(&self, threshold: f64) -> Result<Exchange> {
        Exchange::new(
            &self.object_factors(),
            &self.names,
            &self.emissivity,
            self.environment.is_some(),
            self.sigma,
            threshold,
        )
    }

    /// The `result.json` value; with `per_element`, an `elements` array too.
    pub fn to_json(&self, per_element: bool) -> serde_json::Value {
        let mut v = serde_json::json!({
            "objects": self.objects,
            "environment": self.environment.map(|t| serde_json::json!({
                "temperature": t,
                "power": self.solution.environment_power,
            })),
            "lost_power": self.solution.lost_power,
            "checks": self.checks,
            "solve": {
                "method": self.solution.method,
                "iterations": self.solution.iterations,
                "residual": self.solution.residual,
                "elements": self.elements.len(),
                "factors_stored": self.factors.factors().nnz(),
            },
            "sparse": self.sparse,
            "timings": self.timings,
            "sigma": self.sigma,
        });
        if per_element {
            v["elements"] = serde_json::to_value(&self.elements).unwrap_or_default();
        }
        v
    }
}
