//! `radiosity thermal`: grey-body radiative exchange (argument parsing and progress only; the
//! work is `radiosity::thermal::run`).

use crate::progress;
use clap::Args;
use radiosity::form_factor::METHOD_NAMES;
use radiosity::io;
use radiosity::thermal::{self, checks::REPAIR_NAMES, ExchangeFormat, Options, Store};
use radiosity::{Error, MeshParams};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `radiosity thermal`.
#[derive(Args, Debug)]
pub struct ThermalArgs {
    /// A scene file (.obj, .vs3, .vtk) or a built-in scene name; or give --factors.
    #[arg(required_unless_present = "factors", conflicts_with = "factors")]
    scene: Option<String>,
    /// Object factors from elsewhere: the JSON `view-factors` writes (names, areas, matrix).
    #[arg(long, value_name = "FILE.json")]
    factors: Option<PathBuf>,
    /// Boundary conditions (see the README's "Thermal" section).
    #[arg(long, value_name = "bc.json")]
    conditions: PathBuf,
    /// Result JSON (per object; --per-element adds every element).
    #[arg(short, long, value_name = "result.json")]
    output: PathBuf,
    /// Also list every element in the result.
    #[arg(long)]
    per_element: bool,
    /// Longest element edge (m).
    #[arg(long, value_name = "L", conflicts_with = "elements")]
    max_edge: Option<f64>,
    /// About this many elements in total.
    #[arg(long, value_name = "N")]
    elements: Option<usize>,
    /// Form-factor method for dense factors.
    #[arg(long, default_value = "exact", value_parser = clap::builder::PossibleValuesParser::new(METHOD_NAMES))]
    form_factors: String,
    /// Sparse element factors (automatic above --dense-max elements).
    #[arg(long, conflicts_with = "dense")]
    sparse: bool,
    /// Dense element factors whatever the size.
    #[arg(long)]
    dense: bool,
    /// Largest mesh that gets dense factors by default.
    #[arg(long, default_value_t = 4000)]
    dense_max: usize,
    /// Sparse: discovery rays per element.
    #[arg(long, default_value_t = 1024)]
    rays: usize,
    /// Stratified visibility points per element side (n x n).
    #[arg(long, default_value_t = 2)]
    rays_per_side: usize,
    /// Sparse: drop pairs whose factors are both below this.
    #[arg(long, default_value_t = 1e-6)]
    min_factor: f64,
    /// Sparse: do not evaluate pairs farther apart than this (m).
    #[arg(long, value_name = "M")]
    cutoff: Option<f64>,
    /// Seed of every sample.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Repair the factors before solving.
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(REPAIR_NAMES))]
    repair: Option<String>,
    /// What the open repair accepts (row sum above 1, reciprocity per row).
    #[arg(long, default_value_t = 0.1)]
    repair_tolerance: f64,
    /// Write the element factors used: .npz (scipy CSR) or .json (names, areas, matrix).
    #[arg(long, value_name = "FILE")]
    factors_out: Option<PathBuf>,
    /// Write object Gebhart factors, script-F and conductances: .json, .csv, .npy or .npz.
    #[arg(long, value_name = "FILE")]
    exchange_out: Option<PathBuf>,
    /// Drop conductances whose script-F is below this.
    #[arg(long, default_value_t = 0.0)]
    threshold: f64,
    /// Largest size solved by LU (above: Gauss-Seidel).
    #[arg(long, default_value_t = 2000)]
    lu_max: usize,
    /// Memory limit for a dense element matrix, MiB.
    #[arg(long, default_value_t = 4096)]
    memory_limit: u64,
    /// No progress bars and no summary line.
    #[arg(short, long)]
    quiet: bool,
}

fn ext(p: &Path) -> String {
    p.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Runs `radiosity thermal`.
pub fn thermal_cmd(a: ThermalArgs) -> radiosity::Result<()> {
    let start = Instant::now();
    let bc = thermal::Conditions::load(&a.conditions)?;
    let bar = progress::Bar::new(a.quiet);
    let mut opts = Options {
        mesh: match (a.max_edge, a.elements) {
            (Some(l), _) => MeshParams::MaxEdge(l),
            (None, Some(n)) => MeshParams::Elements(n),
            _ => MeshParams::Coarse,
        },
        method: a.form_factors.clone(),
        sparse: if a.sparse {
            Some(true)
        } else if a.dense {
            Some(false)
        } else {
            None
        },
        dense_max_elements: a.dense_max,
        repair: a.repair.as_deref().map(str::parse).transpose()?,
        repair_tolerance: a.repair_tolerance,
        memory_limit: (a.memory_limit as u128) << 20,
        ..Default::default()
    };
    opts.settings.exact.rays_per_side = a.rays_per_side;
    opts.settings.exact.seed = a.seed;
    opts.settings.adaptive.seed = a.seed;
    opts.sparse_params.rays = a.rays;
    opts.sparse_params.rays_per_side = a.rays_per_side;
    opts.sparse_params.min_factor = a.min_factor;
    opts.sparse_params.cutoff = a.cutoff;
    opts.sparse_params.seed = a.seed;
    opts.exchange.dense_max = a.lu_max;
    let report = match (&a.scene, &a.factors) {
        (_, Some(path)) => {
            let g = thermal::read_factors_json(path)?;
            thermal::from_factors(&g, &bc, &opts)?
        }
        (Some(name), None) => {
            let path = Path::new(name);
            if path.is_file() && ext(path) == "vs3" {
                let v = radiosity::scene::vs3::load(path)?;
                warn(&v.scene.warnings, a.quiet);
                thermal::from_scene(&v.scene, Some(&v.emittance), &bc, &opts, &bar)?
            } else {
                let scene = crate::load_scene(name, a.quiet)?;
                thermal::from_scene(&scene, None, &bc, &opts, &bar)?
            }
        }
        (None, None) => {
            return Err(Error::InvalidArgument(
                "give a scene or --factors FILE.json".into(),
            ))
        }
    };
    let json = report.to_json(a.per_element);
    io::write_atomic(&a.output, |w| {
        serde_json::to_writer_pretty(&mut *w, &json)?;
        std::io::Write::write_all(w, b"\n")
    })?;
    if let Some(path) = &a.factors_out {
        write_factors(path, &report)?;
    }
    if let Some(path) = &a.exchange_out {
        let format = ExchangeFormat::from_extension(&ext(path)).ok_or_else(|| {
            Error::InvalidArgument(format!(
                "{}: the extension says the format: .json, .csv, .npy or .npz",
                path.display()
            ))
        })?;
        let x = report.exchange(a.threshold)?;
        io::write_atomic(path, |w| x.write(w, format))?;
    }
    if !a.quiet {
        let c = &report.checks;
        eprintln!(
            "thermal: {} objects, {} elements, {} factors stored, {} ({} sweeps); row sums \
             {:.4}..{:.4}, reciprocity {:.1e}; {:.2} s",
            report.objects.len(),
            report.elements.len(),
            report.factors.factors().nnz(),
            report.solution.method,
            report.solution.iterations,
            c.row_sum_min,
            c.row_sum_max,
            c.reciprocity,
            start.elapsed().as_secs_f64()
        );
        if !c.empty.is_empty() {
            eprintln!(
                "warning: {} surfaces see nothing (faces turned the wrong way?)",
                c.empty.len()
            );
        }
        if !c.overfull.is_empty() {
            eprintln!(
                "warning: {} factor rows sum above 1 (try --repair)",
                c.overfull.len()
            );
        }
    }
    Ok(())
}

fn warn(w: &[String], quiet: bool) {
    if !quiet {
        for w in w {
            eprintln!("warning: {w}");
        }
    }
}

fn write_factors(path: &Path, r: &thermal::Report) -> radiosity::Result<()> {
    match ext(path).as_str() {
        "npz" => {
            let csr = match &r.factors {
                Store::Sparse(c) => c.clone(),
                Store::Dense(d) => thermal::Csr::from_dense(d),
            };
            io::write_atomic(path, |w| csr.write_npz(w))
        }
        "json" => {
            let f = r.factors.factors();
            if f.len() > 20_000 {
                return Err(Error::InvalidArgument(format!(
                    "{}: {} elements is too many for a dense JSON matrix; write .npz",
                    path.display(),
                    f.len()
                )));
            }
            let names: Vec<&str> = r.elements.iter().map(|e| e.name.as_str()).collect();
            let matrix: Vec<Vec<f64>> = (0..f.len())
                .map(|i| (0..f.len()).map(|j| f.get(i, j)).collect())
                .collect();
            let areas: Vec<f64> = (0..f.len()).map(|i| f.area(i)).collect();
            let v = serde_json::json!({"names": names, "areas": areas, "matrix": matrix});
            io::write_atomic(path, |w| serde_json::to_writer(&mut *w, &v))
        }
        _ => Err(Error::InvalidArgument(format!(
            "{}: --factors-out writes .npz or .json",
            path.display()
        ))),
    }
}
