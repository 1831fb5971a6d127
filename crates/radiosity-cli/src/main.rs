//! The `radiosity` command line: argument parsing and progress, nothing else. Every command
//! makes the same library calls as the crate docs: load, mesh, visibility, form factors, solve,
//! render / export.

mod progress;
mod render_cmd;
mod thermal_cmd;

use clap::{Args, Parser, Subcommand, ValueEnum};
use radiosity::form_factor::{self, MethodSettings, Occluders, METHOD_NAMES};
use radiosity::io::{self, factors::FactorFormat};
use radiosity::{Mesh, MeshParams, Scene};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Global illumination of diffuse scenes by the radiosity method.
#[derive(Parser, Debug)]
#[command(name = "radiosity", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Solve the scene and render an image (the main job).
    Render(render_cmd::RenderArgs),
    /// Solve the scene and write each object's radiosity as JSON.
    Solve(render_cmd::SolveCmdArgs),
    /// Solve the scene and export the lit element mesh (PLY, or baked glTF .glb).
    Export(render_cmd::ExportArgs),
    /// View (form) factors between objects or elements.
    ViewFactors(ViewFactorsArgs),
    /// Summary of a scene: objects, surfaces, triangles, area, emitters, bounds.
    Info(InfoArgs),
    /// Grey-body radiative exchange: temperatures, heat fluxes, Gebhart factors.
    Thermal(thermal_cmd::ThermalArgs),
}

#[derive(Args, Debug, Clone)]
struct MeshArgs {
    /// Longest element edge, in scene units.
    #[arg(long, value_name = "L", conflicts_with = "elements")]
    max_edge: Option<f64>,
    /// About this many elements in total.
    #[arg(long, value_name = "N")]
    elements: Option<usize>,
}

impl MeshArgs {
    fn params(&self) -> Option<MeshParams> {
        match (self.max_edge, self.elements) {
            (Some(l), _) => Some(MeshParams::MaxEdge(l)),
            (None, Some(n)) => Some(MeshParams::Elements(n)),
            (None, None) => None,
        }
    }
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
enum GroupBy {
    /// Object to object (OBJ `o`/`g` names), area weighted.
    Object,
    /// Element to element.
    Element,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
enum Format {
    Json,
    Csv,
    Npy,
}

#[derive(Args, Debug)]
struct ViewFactorsArgs {
    /// A scene file (.obj) or a built-in scene name (cornell).
    #[arg(default_value = "cornell")]
    scene: String,
    /// Form-factor method.
    #[arg(long, default_value = "exact", value_parser = clap::builder::PossibleValuesParser::new(METHOD_NAMES))]
    form_factors: String,
    #[command(flatten)]
    mesh: MeshArgs,
    /// Report factors between objects or between elements.
    #[arg(long, value_enum, default_value_t = GroupBy::Object)]
    group_by: GroupBy,
    /// Output format (default: from the extension of -o, else json).
    #[arg(long, value_enum)]
    format: Option<Format>,
    /// Output file (default: standard output; required for npy).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Stratified visibility samples per element side (n x n points per element).
    #[arg(long, default_value_t = 3)]
    rays: usize,
    /// Seed of the visibility samples.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Hemicube resolution (pixels across the top face; even).
    #[arg(long, default_value_t = 128)]
    hemicube_res: usize,
    /// Rotate each element's hemicube about its normal by a pseudo-random angle (from
    /// --seed): aliasing of the pixel grid turns from a bias into noise.
    #[arg(long)]
    hemicube_jitter: bool,
    /// How the hemicube draws the mesh (the answers agree up to pixels on element edges).
    #[arg(long, value_enum, default_value_t = render_cmd::HemicubeRaster::Auto)]
    hemicube_raster: render_cmd::HemicubeRaster,
    /// Ignore occlusion (unoccluded factors, exact for convex enclosures).
    #[arg(long)]
    no_occlusion: bool,
    /// Object factors without a mesh flag: refine until no factor changes by more than this.
    #[arg(long, default_value_t = 1e-3)]
    tolerance: f64,
    /// Largest mesh the automatic refinement may use.
    #[arg(long, default_value_t = 20_000)]
    max_elements: usize,
    /// Memory limit for a dense element matrix, MiB.
    #[arg(long, default_value_t = 4096)]
    memory_limit: u64,
    /// No progress bars.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct InfoArgs {
    /// A scene file (.obj) or a built-in scene name (cornell).
    #[arg(default_value = "cornell")]
    scene: String,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) => render_cmd::render_cmd(a),
        Command::Solve(a) => render_cmd::solve_cmd(a),
        Command::Export(a) => render_cmd::export_cmd(a),
        Command::ViewFactors(a) => view_factors(a),
        Command::Info(a) => info(a),
        Command::Thermal(a) => thermal_cmd::thermal_cmd(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

pub(crate) fn load_scene(name: &str, quiet: bool) -> radiosity::Result<Scene> {
    let scene = Scene::load(name)?;
    if !quiet {
        for w in &scene.warnings {
            eprintln!("warning: {w}");
        }
    }
    Ok(scene)
}

fn view_factors(a: ViewFactorsArgs) -> radiosity::Result<()> {
    let start = Instant::now();
    let scene = load_scene(&a.scene, a.quiet)?;
    let bar = progress::Bar::new(a.quiet);
    let mut settings = MethodSettings::default();
    if a.rays == 0 {
        return Err(radiosity::Error::InvalidArgument(
            "--rays must be at least 1".into(),
        ));
    }
    settings.exact.rays_per_side = a.rays;
    settings.exact.seed = a.seed;
    settings.exact.occlusion = !a.no_occlusion;
    settings.hemicube.res = a.hemicube_res;
    settings.hemicube.jitter = a.hemicube_jitter.then_some(a.seed);
    settings.hemicube.raster = a.hemicube_raster.into();
    settings.adaptive.occlusion = !a.no_occlusion;
    settings.adaptive.seed = a.seed;
    let format = match (a.format, a.output.as_ref().and_then(|p| p.extension())) {
        (Some(Format::Json), _) => FactorFormat::Json,
        (Some(Format::Csv), _) => FactorFormat::Csv,
        (Some(Format::Npy), _) => FactorFormat::Npy,
        (None, Some(ext)) if ext == "csv" => FactorFormat::Csv,
        (None, Some(ext)) if ext == "npy" => FactorFormat::Npy,
        _ => FactorFormat::Json,
    };
    let (factors, elements, note) = match (a.group_by, a.mesh.params()) {
        (GroupBy::Object, None) => {
            let r = form_factor::object_factors_refined(
                &scene,
                &a.form_factors,
                &settings,
                a.tolerance,
                a.max_elements,
                &bar,
            )?;
            let note = if r.converged {
                format!(
                    "converged: last refinement changed factors by {:.2e}",
                    r.change
                )
            } else {
                format!(
                    "not converged within {} elements: last change {:.2e} > {:.1e}",
                    a.max_elements, r.change, a.tolerance
                )
            };
            (r.factors, r.elements, note)
        }
        (group, params) => {
            let mesh = Mesh::subdivide(&scene, params.unwrap_or(MeshParams::Coarse))?;
            let occ = Occluders::from_mesh(&mesh);
            let method = form_factor::method_by_name(&a.form_factors, &mesh, &occ, &settings)?;
            let f = match group {
                GroupBy::Object => form_factor::group_by_object(method.as_ref(), &mesh, &bar),
                GroupBy::Element => {
                    let m = method.matrix((a.memory_limit as u128) << 20, &bar)?;
                    element_factors(&mesh, &m)
                }
            };
            (f, mesh.len(), String::new())
        }
    };
    match &a.output {
        Some(path) => io::write_atomic(path, |w| io::factors::write_factors(w, &factors, format))?,
        None => {
            if format == FactorFormat::Npy {
                return Err(radiosity::Error::InvalidArgument(
                    "npy output needs -o FILE".into(),
                ));
            }
            let mut out = std::io::stdout().lock();
            io::factors::write_factors(&mut out, &factors, format).map_err(|e| {
                radiosity::Error::Write {
                    path: "<stdout>".into(),
                    message: e.to_string(),
                }
            })?;
        }
    }
    if !a.quiet {
        eprintln!(
            "view factors: {} {} from {} elements, method {}, {:.2} s{}{}",
            factors.names.len(),
            if a.group_by == GroupBy::Object {
                "objects"
            } else {
                "elements"
            },
            elements,
            a.form_factors,
            start.elapsed().as_secs_f64(),
            if note.is_empty() { "" } else { "; " },
            note
        );
    }
    Ok(())
}

fn element_factors(mesh: &Mesh, m: &form_factor::FormFactorMatrix) -> form_factor::GroupedFactors {
    let mut counters = vec![0usize; mesh.objects.len()];
    let names = (0..mesh.len())
        .map(|e| {
            let o = mesh.object(radiosity::ElementId::from(e)).index();
            counters[o] += 1;
            format!("{}#{}", mesh.objects[o].name, counters[o] - 1)
        })
        .collect();
    form_factor::GroupedFactors {
        names,
        areas: mesh.area.clone(),
        matrix: (0..m.n)
            .map(|i| m.row(i).iter().map(|f| *f as f64).collect())
            .collect(),
    }
}

fn info(a: InfoArgs) -> radiosity::Result<()> {
    let scene = load_scene(&a.scene, a.json)?;
    let triangles: usize = scene.surfaces.iter().map(|s| s.vertices.len() - 2).sum();
    let bounds = scene.bounds();
    let emitters: Vec<_> = scene
        .materials
        .iter()
        .enumerate()
        .filter(|(_, m)| m.emission.max_element() > 0.0)
        .map(|(k, m)| {
            let area: f64 = scene
                .surfaces
                .iter()
                .filter(|s| s.material.index() == k)
                .map(|s| s.area())
                .sum();
            (m.name.clone(), m.emission, area)
        })
        .collect();
    let objects: Vec<_> = scene
        .objects
        .iter()
        .enumerate()
        .map(|(k, o)| {
            let surfs: Vec<_> = scene
                .surfaces
                .iter()
                .filter(|s| s.object.index() == k)
                .collect();
            (
                o.name.clone(),
                surfs.len(),
                surfs.iter().map(|s| s.area()).sum::<f64>(),
            )
        })
        .collect();
    if a.json {
        let v = serde_json::json!({
            "scene": scene.source,
            "objects": objects.iter().map(|(n, s, ar)| serde_json::json!({"name": n, "surfaces": s, "area": ar})).collect::<Vec<_>>(),
            "surfaces": scene.surfaces.len(),
            "triangles": triangles,
            "total_area": scene.total_area(),
            "emitters": emitters.iter().map(|(n, e, ar)| serde_json::json!({"material": n, "radiance": [e.x, e.y, e.z], "area": ar})).collect::<Vec<_>>(),
            "bounds": bounds.map(|b| serde_json::json!({"min": [b.min.x, b.min.y, b.min.z], "max": [b.max.x, b.max.y, b.max.z]})),
            "camera": scene.camera.is_some(),
            "warnings": scene.warnings,
        });
        print_stdout(&(serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"));
        return Ok(());
    }
    use std::fmt::Write as _;
    let mut out = String::new();
    // Lines into `out`, written at once by `print_stdout` (a closed pipe is not an error).
    macro_rules! out_line {
        ($($t:tt)*) => {
            let _ = writeln!(out, $($t)*);
        };
    }
    out_line!("scene:      {}", scene.source);
    out_line!("objects:    {}", scene.objects.len());
    for (n, s, ar) in &objects {
        out_line!("  {n:<24} {s:>6} surfaces  area {ar:.6}");
    }
    out_line!("surfaces:   {}", scene.surfaces.len());
    out_line!("triangles:  {triangles}");
    out_line!("total area: {:.6}", scene.total_area());
    out_line!("emitters:   {}", emitters.len());
    for (n, e, ar) in &emitters {
        out_line!("  {n:<24} L_e = ({}, {}, {})  area {ar:.6}", e.x, e.y, e.z);
    }
    if let Some(b) = bounds {
        out_line!(
            "bounds:     ({}, {}, {}) .. ({}, {}, {})",
            b.min.x,
            b.min.y,
            b.min.z,
            b.max.x,
            b.max.y,
            b.max.z
        );
    }
    out_line!(
        "camera:     {}",
        if scene.camera.is_some() { "yes" } else { "no" }
    );
    print_stdout(&out);
    Ok(())
}

/// Writes `s` to stdout; a reader that closed the pipe early (`radiosity info x | head`) ends
/// the output quietly instead of panicking as `println!` does.
fn print_stdout(s: &str) {
    use std::io::Write as _;
    let mut stdout = std::io::stdout().lock();
    if let Err(e) = stdout.write_all(s.as_bytes()).and_then(|()| stdout.flush()) {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("error: writing to stdout: {e}");
        }
    }
}
