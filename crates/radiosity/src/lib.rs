//! # radiosity
//!
//! Global illumination of diffuse scenes by the radiosity method. The pipeline:
//!
//! `Scene::load` -> `Mesh::subdivide` -> `Visibility::build` -> form factors -> solve -> render
//! / export.
//!
//! ```
//! use radiosity::form_factor::{self, MethodSettings, Occluders};
//! use radiosity::progress::NoProgress;
//! use radiosity::solve::{self, SolveParams, SolverKind, System};
//! use radiosity::transport::DenseTransport;
//! use radiosity::{Mesh, MeshParams, Scene};
//!
//! let scene = Scene::load("cornell")?;
//! let mesh = Mesh::subdivide(&scene, MeshParams::Elements(200))?;
//! let occ = Occluders::from_mesh(&mesh);
//! let method = form_factor::method_by_name("exact", &mesh, &occ, &MethodSettings::default())?;
//! let f = method.matrix(1 << 30, &NoProgress)?;
//! let (rho, e) = (mesh.rho(), mesh.emission());
//! let system = System::new(&mesh.area, &rho, &e);
//! let transport = DenseTransport::new(f)?;
//! let solution = solve::solve(
//!     SolverKind::GaussSeidel,
//!     &system,
//!     &transport,
//!     &SolveParams::default(),
//!     &NoProgress,
//! )?;
//! assert!(solution.converged);
//!
//! let vis = radiosity::pipeline::element_visibility(&mesh);
//! let mut params = radiosity::render::RenderParams::default();
//! (params.width, params.height) = (32, 32);
//! let image = radiosity::render::render(&mesh, &vis, &solution.b, &params, &NoProgress)?;
//! assert_eq!(image.data.len(), 32 * 32);
//! # Ok::<(), radiosity::Error>(())
//! ```

pub mod error;
pub mod exposure;
pub mod form_factor;
pub mod geometry;
pub mod ids;
pub mod io;
pub mod mesh;
pub mod options;
pub mod pipeline;
pub mod progress;
pub mod render;
pub mod sampling;
pub mod scene;
pub mod simd;
pub mod solve;
pub mod testing;
pub mod thermal;
pub mod transport;
pub mod visibility;

pub use error::{Error, Result};
pub use ids::{ElementId, MaterialId, ObjectId, SurfaceId};
pub use mesh::{Mesh, MeshParams};
pub use scene::{Camera, Material, Scene};
pub use visibility::Visibility;
