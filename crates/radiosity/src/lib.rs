//! # radiosity
//!
//! Global illumination of diffuse scenes by the radiosity method. The pipeline:
//!
//! `Scene::load` -> `Mesh::subdivide` -> `Visibility::build` -> form factors -> solve -> render
//! / export.

pub mod error;
pub mod form_factor;
pub mod geometry;
pub mod ids;
pub mod io;
pub mod mesh;
pub mod pipeline;
pub mod progress;
pub mod render;
pub mod sampling;
pub mod scene;
pub mod solve;
pub mod testing;
pub mod transport;
pub mod visibility;

pub use error::{Error, Result};
pub use ids::{ElementId, MaterialId, ObjectId, SurfaceId};
pub use mesh::{Mesh, MeshParams};
pub use scene::{Camera, Material, Scene};
pub use visibility::Visibility;
