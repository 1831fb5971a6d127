//! `render`, `solve` and `export`: the main job and its siblings.

use crate::progress::Bar;
use clap::{Args, ValueEnum};
use glam::DVec3;
use radiosity::form_factor::hemicube::Raster;
use radiosity::form_factor::METHOD_NAMES;
use radiosity::io::{self, Display, Tonemap};
use radiosity::options::SolveRequest;
use radiosity::pipeline::{self, Quality, SolveOptions, Timings};
use radiosity::render::{self, RenderParams, Shading};
use radiosity::{Camera, Error, MeshParams, Result, Scene};
use std::path::PathBuf;
use std::time::Instant;

/// Options shared by every command that solves.
#[derive(Args, Debug, Clone)]
pub struct SolveArgs {
    /// A scene file (.obj) or a built-in scene name (cornell).
    #[arg(default_value = "cornell")]
    pub scene: String,
    /// Solver: direct, jacobi, gauss-seidel, southwell, mc-shooting, mc-gathering; `auto`
    /// (the default) picks exact form factors with gauss-seidel on small meshes and Monte Carlo
    /// on large ones, and says which.
    #[arg(long, default_value = "auto")]
    pub solver: String,
    /// Form-factor method (not used by the Monte Carlo solvers).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(METHOD_NAMES))]
    pub form_factors: Option<String>,
    /// Longest element edge, in scene units (overrides the quality's mesh).
    #[arg(long, value_name = "L", conflicts_with = "elements")]
    pub max_edge: Option<f64>,
    /// About this many elements (overrides the quality's mesh).
    #[arg(long, value_name = "N")]
    pub elements: Option<usize>,
    /// Quality preset: mesh size, visibility samples, tolerance, image samples.
    #[arg(long, default_value = "default", value_parser = ["preview", "default", "high"])]
    pub quality: String,
    /// Stop when the relative residual (southwell: unshot power fraction; mc-*: the estimated
    /// relative RMS error of the element radiosities) is below this.
    #[arg(long)]
    pub tolerance: Option<f64>,
    /// Monte Carlo solvers: a fixed total of rays instead of a tolerance.
    #[arg(long, value_name = "N")]
    pub rays: Option<u64>,
    /// Monte Carlo solvers: Owen-scrambled Sobol points or independent random ones.
    #[arg(long, default_value = "sobol", value_parser = ["random", "sobol"])]
    pub sampler: String,
    /// Most solver steps.
    #[arg(long, default_value_t = 1000)]
    pub max_iterations: usize,
    /// Overrelaxation factor in (0, 2); 1 is off. Default: 1.15 for southwell (fewer shots),
    /// 1 for the others.
    #[arg(long)]
    pub overrelaxation: Option<f64>,
    /// Exact and adaptive form factors: visibility samples per element side (overrides the
    /// quality's).
    #[arg(long, value_name = "K")]
    pub visibility_rays: Option<usize>,
    /// Hemicube resolution (pixels across the top face; even).
    #[arg(long, default_value_t = 128)]
    pub hemicube_res: usize,
    /// Rotate each element's hemicube about its normal by a pseudo-random angle (from
    /// --seed): aliasing of the pixel grid turns from a bias into noise.
    #[arg(long)]
    pub hemicube_jitter: bool,
    /// How the hemicube draws the mesh (the answers agree up to pixels on element edges).
    #[arg(long, value_enum, default_value_t = HemicubeRaster::Auto)]
    pub hemicube_raster: HemicubeRaster,
    /// Seed of every random sample.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write phase timings, counts and solver statistics to this JSON file.
    #[arg(long, value_name = "FILE.json")]
    pub stats: Option<PathBuf>,
    /// Write every element's radiosity as an (n, 3) float64 .npy, in mesh order.
    #[arg(long, value_name = "B.npy")]
    pub elements_out: Option<PathBuf>,
    /// No progress bars and no summary line.
    #[arg(short, long)]
    pub quiet: bool,
    /// Make every surface two-sided (each side its own elements), for formats without a
    /// two-sided flag such as OBJ; glTF `doubleSided` materials are two-sided anyway.
    #[arg(long)]
    pub two_sided: bool,
}

impl SolveArgs {
    fn quality(&self) -> Result<Quality> {
        Quality::from_name(&self.quality)
    }

    /// The options, built by the core's named options (as Python's are).
    fn options(&self) -> Result<SolveOptions> {
        let mesh = match (self.max_edge, self.elements) {
            (Some(l), _) => Some(MeshParams::MaxEdge(l)),
            (None, Some(n)) => Some(MeshParams::Elements(n)),
            (None, None) => None,
        };
        SolveRequest {
            quality: self.quality.clone(),
            solver: self.solver.clone(),
            form_factors: self.form_factors.clone(),
            mesh,
            tolerance: self.tolerance,
            rays: self.rays,
            sampler: self.sampler.clone(),
            max_iterations: self.max_iterations,
            overrelaxation: self.overrelaxation,
            visibility_rays: self.visibility_rays,
            hemicube_res: self.hemicube_res,
            hemicube_jitter: self.hemicube_jitter,
            hemicube_raster: self.hemicube_raster.name().into(),
            seed: self.seed,
        }
        .options()
    }
}

fn set_threads(n: Option<usize>) -> Result<()> {
    if let Some(n) = n {
        if n == 0 {
            return Err(Error::InvalidArgument(
                "--threads must be at least 1".into(),
            ));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::InvalidArgument(format!("--threads: {e}")))?;
    }
    Ok(())
}

struct Run {
    scene: Scene,
    solved: pipeline::Solved,
    bar: Bar,
    start: Instant,
}

fn run_solve(a: &SolveArgs, indirect: bool) -> Result<Run> {
    set_threads(a.threads)?;
    let start = Instant::now();
    let mut opts = a.options()?;
    opts.indirect = indirect;
    let t = Instant::now();
    let mut scene = crate::load_scene(&a.scene, a.quiet)?;
    if a.two_sided {
        scene.make_two_sided();
    }
    let load = t.elapsed().as_secs_f64();
    let bar = Bar::new(a.quiet);
    let mut solved = pipeline::solve_scene(&scene, &opts, &bar)?;
    solved.timings.load = load;
    if let Some(path) = &a.elements_out {
        let b = &solved.solution.b;
        io::write_atomic(path, |w| io::factors::write_vec3_npy(w, b))?;
    }
    if !a.quiet && !solved.solution.converged {
        eprintln!(
            "warning: {} stopped after {} steps at residual {:.2e} (tolerance {:.1e})",
            solved.solution.solver,
            solved.solution.iterations,
            solved.solution.residual,
            opts.solve.tolerance
        );
    }
    Ok(Run {
        scene,
        solved,
        bar,
        start,
    })
}

fn stats_json(run: &Run, timings: &Timings, extra: serde_json::Value) -> serde_json::Value {
    let s = &run.solved;
    let mut v = serde_json::json!({
        "timings_s": timings,
        "total_s": run.start.elapsed().as_secs_f64(),
        "elements": s.mesh.len(),
        "surfaces": run.scene.surfaces.len(),
        "shadow_rays": s.shadow_rays,
        "stored_matrix": s.stored_matrix,
        "solver": s.solution.solver,
        "iterations": s.solution.iterations,
        "residual": s.solution.residual,
        "converged": s.solution.converged,
        "residual_history": s.solution.history,
        "auto_solver": s.auto,
    });
    if let (Some(obj), Some(mc)) = (v.as_object_mut(), &s.monte_carlo) {
        obj.insert(
            "estimated_relative_error".into(),
            mc.estimated_relative_error.into(),
        );
        obj.insert("rays".into(), mc.rays.into());
        obj.insert("rays_per_second".into(), mc.rays_per_second.into());
        obj.insert("batches".into(), mc.batches.into());
        obj.insert("sampler".into(), mc.sampler.into());
    }
    if let (Some(obj), Some(h)) = (v.as_object_mut(), &s.hierarchy) {
        obj.insert(
            "hierarchy".into(),
            serde_json::to_value(h).unwrap_or_default(),
        );
    }
    if let (Some(obj), serde_json::Value::Object(more)) = (v.as_object_mut(), extra) {
        obj.extend(more);
    }
    v
}

fn write_json(path: &std::path::Path, v: &serde_json::Value) -> Result<()> {
    io::write_atomic(path, |w| serde_json::to_writer_pretty(&mut *w, v))
}

fn summary(run: &Run, what: &str, timings: &Timings) {
    let s = &run.solved;
    let how = match (&s.monte_carlo, &s.hierarchy) {
        (_, Some(h)) => format!(
            "hierarchical {} passes, {} links ({:.1} MB), {} sweeps, RMS change {:.2}%",
            h.passes,
            h.links,
            h.link_bytes as f64 / 1e6,
            h.sweeps,
            100.0 * s.solution.residual
        ),
        (Some(mc), _) => format!(
            "{} {} batches, {} rays ({:.1} Mrays/s, sampler {}), estimated error {:.2}%",
            s.solution.solver,
            mc.batches,
            mc.rays,
            mc.rays_per_second / 1e6,
            mc.sampler,
            100.0 * mc.estimated_relative_error
        ),
        (None, None) => format!(
            "{} form factors, {} {} steps (residual {:.1e})",
            s.method, s.solution.solver, s.solution.iterations, s.solution.residual
        ),
    };
    eprintln!(
        "{what}: {} elements, {how}{}, form factors {:.2} s, solve {:.2} s{}, total {:.2} s",
        s.mesh.len(),
        if s.auto {
            " (chosen by --solver auto)"
        } else {
            ""
        },
        timings.form_factors,
        timings.solve,
        if timings.render > 0.0 {
            format!(", render {:.2} s", timings.render)
        } else {
            String::new()
        },
        run.start.elapsed().as_secs_f64()
    );
}

fn parse_vec3(s: &str) -> std::result::Result<DVec3, String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(format!("expected x,y,z, got '{s}'"));
    }
    let mut v = [0.0; 3];
    for (k, p) in parts.iter().enumerate() {
        v[k] = p
            .trim()
            .parse::<f64>()
            .map_err(|_| format!("'{p}' is not a number"))?;
        if !v[k].is_finite() {
            return Err(format!("'{p}' is not finite"));
        }
    }
    Ok(DVec3::from_array(v))
}

/// `radiosity render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Output image: .png (tone mapped), .exr, .hdr or .pfm (linear radiance).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Image width, pixels.
    #[arg(long, default_value_t = 512)]
    pub width: usize,
    /// Image height, pixels.
    #[arg(long, default_value_t = 512)]
    pub height: usize,
    /// Samples per pixel (default: the quality's).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Samples for pixels that straddle a silhouette or border (adaptive antialiasing; 0: off).
    #[arg(long, default_value_t = 64)]
    pub edge_spp: u32,
    /// Camera position x,y,z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub camera_origin: Option<DVec3>,
    /// Point the camera looks at x,y,z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub camera_target: Option<DVec3>,
    /// Camera up direction x,y,z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub camera_up: Option<DVec3>,
    /// Horizontal field of view, degrees.
    #[arg(long)]
    pub fov: Option<f64>,
    /// Exposure in EV (default: automatic from the mean log luminance).
    #[arg(long, allow_hyphen_values = true)]
    pub exposure: Option<f64>,
    /// Tone curve for PNG.
    #[arg(long, default_value = "aces", value_parser = ["linear", "reinhard", "aces"])]
    pub tonemap: String,
    /// Smooth (Gouraud) or flat (constant elements) shading.
    #[arg(long, default_value = "smooth", value_parser = ["smooth", "flat"])]
    pub shading: String,
    /// Direct light: `pixel` recomputes it at every pixel sample (exact shadows; the element
    /// solution gives the indirect light), `mesh` shows the element solution alone.
    #[arg(long, default_value = "pixel", value_parser = ["pixel", "mesh"])]
    pub direct: String,
    /// Shadow rays per emitting surface per pixel sample with `--direct pixel` (a square).
    #[arg(long, default_value_t = 4)]
    pub light_samples: u32,
    /// Emitting surfaces each pixel sample picks from the light tree with `--direct pixel`
    /// (scenes with at most this many visit every one; 0, the default: always visit every one).
    #[arg(long, default_value_t = radiosity::render::direct::DEFAULT_LIGHT_PICKS)]
    pub light_picks: usize,
    /// Final gather: this many cosine-distributed rays per pixel sample read the solution's
    /// reflected radiosity where they hit, so the first indirect bounce is computed per pixel
    /// (needs `--direct pixel`; 0: indirect light from the elements).
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub final_gather: usize,
}

fn camera_for(a: &RenderArgs, scene: &Scene) -> Result<Camera> {
    let base = match scene.camera {
        Some(c) => c,
        None => {
            if a.camera_origin.is_none() || a.camera_target.is_none() {
                let cam =
                    render::camera::scene_camera(scene, a.width as f64 / a.height.max(1) as f64)
                        .ok_or_else(|| Error::InvalidArgument("the scene is empty".into()))?;
                if !a.solve.quiet {
                    eprintln!(
                        "note: {} has no camera; using an automatic view (inside, if it is an \
                         interior; set --camera-origin, --camera-target, --camera-up, --fov to \
                         choose one)",
                        scene.source
                    );
                }
                cam
            } else {
                Camera {
                    origin: DVec3::ZERO,
                    target: DVec3::Z,
                    up: DVec3::Y,
                    fov_deg: 40.0,
                }
            }
        }
    };
    Ok(Camera {
        origin: a.camera_origin.unwrap_or(base.origin),
        target: a.camera_target.unwrap_or(base.target),
        up: a.camera_up.unwrap_or(base.up),
        fov_deg: a.fov.unwrap_or(base.fov_deg),
    })
}

/// Runs `radiosity render`.
pub fn render_cmd(a: RenderArgs) -> Result<()> {
    // Check the output and camera before the long work.
    io::ImageFormat::from_path(&a.output)?;
    let display = Display {
        exposure: a.exposure,
        tonemap: Tonemap::from_name(&a.tonemap)?,
    };
    let shading = Shading::from_name(&a.shading)?;
    let per_pixel = a.direct == "pixel";
    if per_pixel && a.light_samples == 0 {
        return Err(Error::InvalidArgument(
            "--light-samples must be at least 1".into(),
        ));
    }
    if a.final_gather > 0 && !per_pixel {
        return Err(Error::InvalidArgument(
            "--final-gather needs --direct pixel".into(),
        ));
    }
    let run = run_solve(&a.solve, per_pixel)?;
    let mut timings = run.solved.timings;
    let t = Instant::now();
    let vis = pipeline::element_visibility(&run.solved.mesh);
    timings.bvh += t.elapsed().as_secs_f64();
    let params = RenderParams {
        width: a.width,
        height: a.height,
        spp: a.spp.unwrap_or(a.solve.quality()?.spp()),
        camera: camera_for(&a, &run.scene)?,
        shading,
        seed: a.solve.seed,
        edge_spp: a.edge_spp,
    };
    let t = Instant::now();
    let direct = match &run.solved.indirect {
        Some(ind) if per_pixel => Some(
            render::DirectLight::new(&run.solved.mesh, ind, a.light_samples)?
                .with_picks(a.light_picks)
                .with_final_gather(a.final_gather),
        ),
        _ => None,
    };
    let (image, light_rays) = render::render_with(
        &run.solved.mesh,
        &vis,
        &run.solved.solution.b,
        direct.as_ref(),
        &params,
        &run.bar,
    )?;
    image.write(&a.output, &display)?;
    timings.render = t.elapsed().as_secs_f64();
    if let Some(p) = &a.solve.stats {
        let extra = serde_json::json!({
            "width": a.width, "height": a.height, "spp": params.spp,
            "primary_rays": (a.width * a.height) as u64 * params.spp as u64,
            "direct": a.direct, "light_shadow_rays": light_rays,
            "light_picks": a.light_picks, "final_gather": a.final_gather,
        });
        write_json(p, &stats_json(&run, &timings, extra))?;
    }
    if !a.solve.quiet {
        summary(&run, &format!("rendered {}", a.output.display()), &timings);
    }
    Ok(())
}

/// `radiosity solve`.
#[derive(Args, Debug)]
pub struct SolveCmdArgs {
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Output JSON: each object's area-mean radiosity and the statistics.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Add every element's radiosity.
    #[arg(long)]
    pub per_element: bool,
}

/// Runs `radiosity solve`.
pub fn solve_cmd(a: SolveCmdArgs) -> Result<()> {
    let run = run_solve(&a.solve, false)?;
    let timings = run.solved.timings;
    let objects = run.solved.object_radiosity();
    let mut v = serde_json::json!({
        "objects": objects,
        "stats": stats_json(&run, &timings, serde_json::json!({})),
    });
    if a.per_element {
        let mesh = &run.solved.mesh;
        let elements: Vec<_> = (0..mesh.len())
            .map(|e| {
                let id = radiosity::ElementId::from(e);
                serde_json::json!({
                    "object": mesh.objects[mesh.object(id).index()].name,
                    "area": mesh.area[e],
                    "exposed_area": run.solved.areas[e],
                    "centroid": mesh.centroid[e].to_array(),
                    "radiosity": run.solved.solution.b[e].to_array(),
                })
            })
            .collect();
        v["elements"] = serde_json::Value::Array(elements);
    }
    write_json(&a.output, &v)?;
    if let Some(p) = &a.solve.stats {
        write_json(p, &stats_json(&run, &timings, serde_json::json!({})))?;
    }
    if !a.solve.quiet {
        summary(&run, &format!("solved -> {}", a.output.display()), &timings);
    }
    Ok(())
}

/// `radiosity export`.
#[derive(Args, Debug)]
pub struct ExportArgs {
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Output mesh: .ply with per-vertex linear radiosity and 8-bit display colours, or .glb
    /// (baked glTF: linear radiance in COLOR_0, unlit materials).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Write ASCII PLY instead of binary.
    #[arg(long)]
    pub ascii: bool,
    /// Exposure in EV for the display colours (default: automatic).
    #[arg(long, allow_hyphen_values = true)]
    pub exposure: Option<f64>,
    /// Tone curve for the display colours.
    #[arg(long, default_value = "aces", value_parser = ["linear", "reinhard", "aces"])]
    pub tonemap: String,
}

/// Runs `radiosity export`.
pub fn export_cmd(a: ExportArgs) -> Result<()> {
    let glb = match a.output.extension().and_then(|e| e.to_str()) {
        Some("ply") => false,
        Some("glb") => true,
        _ => {
            return Err(Error::InvalidArgument(format!(
                "{}: unsupported mesh format (supported: .ply, .glb)",
                a.output.display()
            )))
        }
    };
    let display = Display {
        exposure: a.exposure,
        tonemap: Tonemap::from_name(&a.tonemap)?,
    };
    let run = run_solve(&a.solve, false)?;
    let format = if a.ascii {
        io::PlyFormat::Ascii
    } else {
        io::PlyFormat::Binary
    };
    if glb {
        io::write_glb(
            &a.output,
            &run.solved.mesh,
            &run.solved.solution.b,
            a.exposure,
        )?;
    } else {
        io::write_ply(
            &a.output,
            &run.solved.mesh,
            &run.solved.solution.b,
            format,
            &display,
        )?;
    }
    let timings = run.solved.timings;
    if let Some(p) = &a.solve.stats {
        write_json(p, &stats_json(&run, &timings, serde_json::json!({})))?;
    }
    if !a.solve.quiet {
        summary(&run, &format!("exported {}", a.output.display()), &timings);
    }
    Ok(())
}

/// `--hemicube-raster`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum HemicubeRaster {
    /// Surfaces whole on fine meshes (from 0.12 res^2 elements), else elements one by one.
    Auto,
    /// Each surface as one polygon; each pixel's element found from its centre ray.
    Surfaces,
    /// Every element as its own polygon.
    Elements,
}

impl HemicubeRaster {
    /// The core's name ([`radiosity::options::RASTER_NAMES`]).
    pub fn name(self) -> &'static str {
        match self {
            HemicubeRaster::Auto => "auto",
            HemicubeRaster::Surfaces => "surfaces",
            HemicubeRaster::Elements => "elements",
        }
    }
}

impl From<HemicubeRaster> for Raster {
    fn from(r: HemicubeRaster) -> Raster {
        match r {
            HemicubeRaster::Auto => Raster::Auto,
            HemicubeRaster::Surfaces => Raster::Surfaces,
            HemicubeRaster::Elements => Raster::Elements,
        }
    }
}
