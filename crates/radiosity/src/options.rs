//! Named options, as a user gives them (to the CLI or to Python), turned into the library's
//! settings in one place, so both front ends give the same numbers for the same words.
//!
//! - [`SolveRequest`]: `solve`/`render`/`export` options (quality preset, solver and form-factor
//!   names, mesh, tolerance, Monte Carlo rays and sampler, visibility rays, seed, hemicube
//!   settings) -> [`SolveOptions`]. The CLI and Python both build their options here. Defaults:
//!   quality `default`, solver `auto`, form factors the preset's, sampler `sobol`, 1,000
//!   steps, seed 0, hemicube 128 pixels, raster `auto`; tolerance and visibility rays from the
//!   preset; overrelaxation 1.15 for `southwell`
//!   ([`crate::solve::southwell::DEFAULT_OVERRELAXATION`]), else 1.
//! - [`FactorRequest`]: `view-factors` options -> [`MethodSettings`]. Defaults: 3 rays per
//!   element side, seed 0, occlusion on, hemicube 128 pixels, raster `auto`.
//! - [`raster_by_name`], [`RASTER_NAMES`]: the hemicube's `auto | surfaces | elements`.
//! - [`camera_or_auto`]: the scene's camera, or an automatic view of its bounds.
//!
//! Every name is checked here, with the error that lists the valid names
//! ([`Error::UnknownName`]); nothing is computed. Cost: nothing worth measuring.

use crate::error::{Error, Result};
use crate::form_factor::hemicube::Raster;
use crate::form_factor::{MethodSettings, METHOD_NAMES};
use crate::mesh::MeshParams;
use crate::pipeline::{Quality, SolveOptions};
use crate::sampling::Sampler;
use crate::scene::{Camera, Scene};
use crate::solve::SolverKind;

/// Every name `SolveRequest::solver` takes: `auto` (the default: picked by mesh size), then
/// the solvers ([`SolverKind::names`]).
pub fn solver_names() -> Vec<&'static str> {
    let mut names = vec!["auto"];
    names.extend(SolverKind::names());
    names
}

/// Names of the hemicube rasterisations ([`Raster`]).
pub const RASTER_NAMES: &[&str] = &["auto", "surfaces", "elements"];

/// The hemicube rasterisation by name (`auto`, `surfaces`, `elements`).
pub fn raster_by_name(name: &str) -> Result<Raster> {
    match name {
        "auto" => Ok(Raster::Auto),
        "surfaces" => Ok(Raster::Surfaces),
        "elements" => Ok(Raster::Elements),
        _ => Err(Error::UnknownName {
            kind: "hemicube raster",
            name: name.into(),
            valid: RASTER_NAMES.join(", "),
        }),
    }
}

/// Checks a form-factor method name against [`METHOD_NAMES`].
pub fn check_method(name: &str) -> Result<()> {
    if METHOD_NAMES.contains(&name) {
        Ok(())
    } else {
        Err(Error::UnknownName {
            kind: "form-factor method",
            name: name.into(),
            valid: METHOD_NAMES.join(", "),
        })
    }
}

/// The options of a solve, by name, with the CLI's defaults (the CLI's `solve`/`render`/
/// `export` flags and Python's `radiosity.solve` keywords are these fields).
#[derive(Clone, Debug, PartialEq)]
pub struct SolveRequest {
    /// Quality preset (`preview`, `default`, `high`).
    pub quality: String,
    /// Solver name ([`SolverKind::names`]) or `auto`: exact form factors with Gauss-Seidel on
    /// small meshes, Monte Carlo on large ones ([`crate::pipeline::auto_choice`]).
    pub solver: String,
    /// Form-factor method name ([`METHOD_NAMES`]); `None`: the preset's. Given with `auto`,
    /// it means a form-factor solver.
    pub form_factors: Option<String>,
    /// Mesh size; `None`: the preset's.
    pub mesh: Option<MeshParams>,
    /// Solver tolerance (Monte Carlo: the relative RMS error wanted); `None`: the preset's.
    pub tolerance: Option<f64>,
    /// Monte Carlo solvers: a fixed total of rays instead of a tolerance.
    pub rays: Option<u64>,
    /// Monte Carlo sampler name (`sobol`, `random`).
    pub sampler: String,
    /// Most solver steps.
    pub max_iterations: usize,
    /// Overrelaxation factor; `None`: 1.15 for southwell, 1 for the others.
    pub overrelaxation: Option<f64>,
    /// Exact and adaptive form factors: visibility samples per element side; `None`: the
    /// preset's.
    pub visibility_rays: Option<usize>,
    /// Hemicube resolution.
    pub hemicube_res: usize,
    /// Rotate each hemicube by a pseudo-random angle from `seed`.
    pub hemicube_jitter: bool,
    /// Hemicube rasterisation name ([`RASTER_NAMES`]).
    pub hemicube_raster: String,
    /// Seed of every random sample.
    pub seed: u64,
}

impl Default for SolveRequest {
    fn default() -> Self {
        SolveRequest {
            quality: "default".into(),
            solver: "auto".into(),
            form_factors: None,
            mesh: None,
            tolerance: None,
            rays: None,
            sampler: "sobol".into(),
            max_iterations: 1000,
            overrelaxation: None,
            visibility_rays: None,
            hemicube_res: 128,
            hemicube_jitter: false,
            hemicube_raster: "auto".into(),
            seed: 0,
        }
    }
}

impl SolveRequest {
    /// The quality preset.
    pub fn quality(&self) -> Result<Quality> {
        Quality::from_name(&self.quality)
    }

    /// The library's options (every name checked).
    pub fn options(&self) -> Result<SolveOptions> {
        let mut o = SolveOptions::for_quality(self.quality()?);
        if let Some(m) = self.mesh {
            o.mesh = m;
        }
        if let Some(m) = &self.form_factors {
            check_method(m)?;
            o.method = m.clone();
        }
        if self.solver.trim().eq_ignore_ascii_case("auto") {
            // An explicit form-factor method means a form-factor solver.
            o.auto_solver = self.form_factors.is_none();
        } else {
            o.solver = self.solver.parse::<SolverKind>().map_err(|e| match e {
                Error::UnknownName { kind, name, .. } => Error::UnknownName {
                    kind,
                    name,
                    valid: solver_names().join(", "),
                },
                e => e,
            })?;
        }
        if let Some(t) = self.tolerance {
            o.solve.tolerance = t;
            o.monte_carlo.tolerance = t;
            o.hierarchical.tolerance = t;
        }
        o.monte_carlo.rays = self.rays;
        o.monte_carlo.sampler = Sampler::from_name(&self.sampler)?;
        o.monte_carlo.seed = self.seed;
        o.hierarchical.seed = self.seed;
        if self.rays.is_some() && !o.solver.is_monte_carlo() && !o.auto_solver {
            return Err(Error::InvalidArgument(format!(
                "--rays is the ray budget of the Monte Carlo solvers, not of {}; use \
                 --visibility-rays for the samples per element side of exact form factors",
                o.solver
            )));
        }
        o.solve.max_iterations = self.max_iterations;
        o.solve.overrelaxation = self.overrelaxation.unwrap_or(match o.solver {
            SolverKind::Southwell => crate::solve::southwell::DEFAULT_OVERRELAXATION,
            _ => 1.0,
        });
        if let Some(r) = self.visibility_rays {
            if r == 0 {
                return Err(Error::InvalidArgument(
                    "--visibility-rays must be at least 1".into(),
                ));
            }
            o.settings.exact.rays_per_side = r;
            o.settings.adaptive.rays_per_side = r;
            o.hierarchical.rays = r * r;
        }
        o.settings.exact.seed = self.seed;
        o.settings.adaptive.seed = self.seed;
        o.settings.hemicube.res = self.hemicube_res;
        o.settings.hemicube.jitter = self.hemicube_jitter.then_some(self.seed);
        o.settings.hemicube.raster = raster_by_name(&self.hemicube_raster)?;
        Ok(o)
    }
}

/// The options of a view-factor computation, by name, with the CLI's defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct FactorRequest {
    /// Stratified visibility samples per element side (`exact`).
    pub rays: usize,
    /// Seed of the visibility samples (and of the hemicube jitter).
    pub seed: u64,
    /// Account for occlusion (`false`: unoccluded factors).
    pub occlusion: bool,
    /// Hemicube resolution.
    pub hemicube_res: usize,
    /// Rotate each hemicube by a pseudo-random angle from `seed`.
    pub hemicube_jitter: bool,
    /// Hemicube rasterisation name ([`RASTER_NAMES`]).
    pub hemicube_raster: String,
}

impl Default for FactorRequest {
    fn default() -> Self {
        FactorRequest {
            rays: 3,
            seed: 0,
            occlusion: true,
            hemicube_res: 128,
            hemicube_jitter: false,
            hemicube_raster: "auto".into(),
        }
    }
}

impl FactorRequest {
    /// The methods' settings (every name checked).
    pub fn settings(&self) -> Result<MethodSettings> {
        if self.rays == 0 {
            return Err(Error::InvalidArgument("rays must be at least 1".into()));
        }
        let mut s = MethodSettings::default();
        s.exact.rays_per_side = self.rays;
        s.exact.seed = self.seed;
        s.exact.occlusion = self.occlusion;
        s.hemicube.res = self.hemicube_res;
        s.hemicube.jitter = self.hemicube_jitter.then_some(self.seed);
        s.hemicube.raster = raster_by_name(&self.hemicube_raster)?;
        s.adaptive.occlusion = self.occlusion;
        s.adaptive.seed = self.seed;
        Ok(s)
    }
}

/// `camera` if given, else the automatic view of `scene` for an image of `aspect` (width /
/// height) ([`crate::render::camera::scene_camera`]: inside an interior, else framing its
/// bounds), as the CLI chooses it; an error for an empty scene.
pub fn camera_or_auto(camera: Option<Camera>, scene: &Scene, aspect: f64) -> Result<Camera> {
    match camera {
        Some(c) => Ok(c),
        None => crate::render::camera::scene_camera(scene, aspect)
            .ok_or_else(|| Error::InvalidArgument("the scene is empty".into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn defaults_are_the_presets() {
        let mut want = SolveOptions::for_quality(Quality::Default);
        want.auto_solver = true;
        assert_eq!(SolveRequest::default().options().unwrap(), want);
        let r = SolveRequest {
            quality: "preview".into(),
            solver: "gauss-seidel".into(),
            ..Default::default()
        };
        assert_eq!(
            r.options().unwrap(),
            SolveOptions::for_quality(Quality::Preview)
        );
    }

    #[test]
    fn overrides_reach_the_options() {
        let r = SolveRequest {
            solver: "southwell".into(),
            form_factors: Some("hemicube".into()),
            mesh: Some(MeshParams::MaxEdge(0.1)),
            tolerance: Some(1e-3),
            visibility_rays: Some(5),
            hemicube_jitter: true,
            hemicube_raster: "elements".into(),
            seed: 7,
            ..Default::default()
        };
        let o = r.options().unwrap();
        assert_eq!(o.solver, SolverKind::Southwell);
        assert_eq!(
            o.solve.overrelaxation,
            crate::solve::southwell::DEFAULT_OVERRELAXATION
        );
        assert_eq!(o.mesh, MeshParams::MaxEdge(0.1));
        assert_eq!(o.solve.tolerance, 1e-3);
        assert_eq!(o.settings.exact.rays_per_side, 5);
        assert_eq!(o.settings.adaptive.rays_per_side, 5);
        assert_eq!(o.settings.hemicube.jitter, Some(7));
        assert_eq!(o.settings.hemicube.raster, Raster::Elements);
        assert_eq!(o.method, "hemicube");
    }

    #[test]
    fn unknown_names_list_the_valid_ones() {
        let bad = |r: SolveRequest| r.options().unwrap_err().to_string();
        let e = bad(SolveRequest {
            solver: "newton".into(),
            ..Default::default()
        });
        assert!(e.contains("gauss-seidel") && e.contains("newton"), "{e}");
        let e = bad(SolveRequest {
            form_factors: Some("raytrace".into()),
            ..Default::default()
        });
        assert!(e.contains("exact, adaptive, hemicube"), "{e}");
        let e = bad(SolveRequest {
            quality: "ultra".into(),
            ..Default::default()
        });
        assert!(e.contains("preview, default, high"), "{e}");
        let e = bad(SolveRequest {
            hemicube_raster: "pixels".into(),
            ..Default::default()
        });
        assert!(e.contains("auto, surfaces, elements"), "{e}");
        assert!(SolveRequest {
            visibility_rays: Some(0),
            ..Default::default()
        }
        .options()
        .is_err());
        let e = bad(SolveRequest {
            solver: "gauss-seidel".into(),
            rays: Some(1000),
            ..Default::default()
        });
        assert!(e.contains("--visibility-rays"), "{e}");
        let e = bad(SolveRequest {
            sampler: "halton".into(),
            ..Default::default()
        });
        assert!(e.contains("sobol"), "{e}");
        assert!(FactorRequest {
            rays: 0,
            ..Default::default()
        }
        .settings()
        .is_err());
    }

    #[test]
    fn monte_carlo_options_reach_the_solver() {
        let o = SolveRequest {
            solver: "mc-gathering".into(),
            tolerance: Some(0.03),
            rays: Some(123_456),
            sampler: "random".into(),
            seed: 9,
            ..Default::default()
        }
        .options()
        .unwrap();
        assert_eq!(o.solver, SolverKind::McGathering);
        assert!(!o.auto_solver);
        assert_eq!(o.monte_carlo.tolerance, 0.03);
        assert_eq!(o.monte_carlo.rays, Some(123_456));
        assert_eq!(o.monte_carlo.sampler, Sampler::Random);
        assert_eq!(o.monte_carlo.seed, 9);
        // A form-factor method with `auto` means a form-factor solver.
        let o = SolveRequest {
            form_factors: Some("hemicube".into()),
            ..Default::default()
        }
        .options()
        .unwrap();
        assert!(!o.auto_solver);
    }

    #[test]
    fn factor_settings_follow_the_request() {
        let s = FactorRequest {
            occlusion: false,
            seed: 3,
            ..Default::default()
        }
        .settings()
        .unwrap();
        assert_eq!(s.exact.rays_per_side, 3);
        assert!(!s.exact.occlusion && !s.adaptive.occlusion);
        assert_eq!((s.exact.seed, s.adaptive.seed), (3, 3));
    }

    #[test]
    fn camera_falls_back_to_the_scene_view() {
        let room = crate::testing::closed_box(DVec3::ONE, 0.5, 1.0);
        let c = camera_or_auto(None, &room, 1.0).unwrap();
        assert_eq!(c, crate::render::camera::scene_camera(&room, 1.0).unwrap());
        assert_eq!(c.target, DVec3::splat(0.5));
        assert!(camera_or_auto(None, &Scene::default(), 1.0).is_err());
        let given = crate::scene::builtin::cornell_camera();
        assert_eq!(camera_or_auto(Some(given), &room, 1.0).unwrap(), given);
    }
}
