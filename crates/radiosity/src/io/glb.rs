//! Baked glTF 2.0 export (`.glb`): the lit element mesh, so that any glTF viewer (Blender,
//! three.js, model-viewer) shows the radiosity solution as it is.
//!
//! Layout: one node and one mesh per object (named after it), one triangle primitive per
//! material of the object (quads split along their 0-2 diagonal, counter-clockwise from the
//! front, `doubleSided` false: a two-sided surface is two faces, one per side, each with its own
//! radiance). Vertices are the mesh's (shared within a surface, so creases stay sharp).
//! Attributes per vertex:
//!
//! - `POSITION` (float VEC3, with its min and max);
//! - `COLOR_0` (float VEC3): the linear radiance `L = B / pi` at the vertex (the area-weighted
//!   mean of the elements sharing it, [`crate::render::vertex_radiosity`]) times `2^EV`,
//!   clamped to 1 (glTF requires colours in [0, 1]: emitters usually clamp, as in a photo).
//!   `EV` is the given exposure, or by default the automatic one of the PNG writer (log-mean
//!   luminance to 0.18, area weighted); the scale `2^EV` is stored in the asset's `extras`
//!   (`{"radiance_scale": s}`), so `L = COLOR_0 / s` wherever it is below 1;
//! - `_RADIOSITY` (float VEC3, an application attribute): the radiosity `B` itself, unscaled.
//!
//! Materials: `KHR_materials_unlit` (listed in `extensionsUsed`) with a white `baseColorFactor`,
//! so the displayed colour is `COLOR_0` itself (glTF multiplies the two); the original base
//! colour (the reflectance `rho`) and emitted radiance are kept in the material's `extras`
//! (`{"rho": [r, g, b], "emission": [r, g, b]}`) and its name. Viewers without the unlit
//! extension fall back to a matte PBR material. Written with the `gltf` crate's GLB container
//! ([`gltf::binary::Glb`]) through [`crate::io::write_atomic`]. Cost: O(vertices + elements).
//! Tests check every file they write with the Khronos glTF validator (`tools/gltf-validator`).

use crate::error::{Error, Result};
use crate::io::image::auto_exposure_weighted;
use crate::io::write_atomic;
use crate::mesh::{Mesh, NO_VERTEX};
use glam::DVec3;
use serde_json::{json, Value};
use std::f64::consts::PI;
use std::path::Path;

/// glTF component type FLOAT.
const FLOAT: u32 = 5126;
/// glTF component type UNSIGNED_INT.
const UNSIGNED_INT: u32 = 5125;
/// Buffer view target ARRAY_BUFFER.
const ARRAY_BUFFER: u32 = 34962;
/// Buffer view target ELEMENT_ARRAY_BUFFER.
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// Writes `mesh` with element radiosity `b` (one per element) to `path` as a baked `.glb`;
/// `exposure` (EV) scales `COLOR_0` by `2^EV` (default: automatic, see the module header).
pub fn write_glb(path: &Path, mesh: &Mesh, b: &[DVec3], exposure: Option<f64>) -> Result<()> {
    let bytes = glb_bytes(mesh, b, exposure)?;
    write_atomic(path, |w| std::io::Write::write_all(w, &bytes))
}

/// The `.glb` file [`write_glb`] writes, as bytes.
pub fn glb_bytes(mesh: &Mesh, b: &[DVec3], exposure: Option<f64>) -> Result<Vec<u8>> {
    let vb = crate::render::vertex_radiosity(mesh, b)?;
    let ev = exposure.unwrap_or_else(|| {
        auto_exposure_weighted(
            b.iter()
                .zip(&mesh.area)
                .map(|(v, a)| ((*v / PI).as_vec3().to_array(), *a)),
        )
    });
    let scale = 2f64.powf(ev);
    if !scale.is_finite() {
        return Err(Error::InvalidArgument(format!(
            "exposure {exposure:?} gives no finite scale"
        )));
    }
    // Primitives: (object, material) -> element list, in object order.
    let mut groups: Vec<Vec<(u32, Vec<usize>)>> = vec![Vec::new(); mesh.objects.len()];
    for (s, range) in mesh.surface_elements.iter().enumerate() {
        let (o, m) = (mesh.surface_object[s].index(), mesh.surface_material[s].0);
        let list = &mut groups[o];
        let k = match list.iter().position(|(mm, _)| *mm == m) {
            Some(k) => k,
            None => {
                list.push((m, Vec::new()));
                list.len() - 1
            }
        };
        list[k].1.extend(range.start as usize..range.end as usize);
    }
    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut accessors: Vec<Value> = Vec::new();
    let mut meshes: Vec<Value> = Vec::new();
    let mut nodes: Vec<Value> = Vec::new();
    let mut used_materials: Vec<u32> = Vec::new();
    let mut local = vec![u32::MAX; mesh.positions.len()];
    for (o, list) in groups.iter().enumerate() {
        let mut prims = Vec::new();
        for (m, elements) in list {
            if elements.is_empty() {
                continue;
            }
            // Local vertex numbering of this primitive.
            let mut verts: Vec<u32> = Vec::new();
            let mut idx: Vec<u32> = Vec::new();
            for &e in elements {
                let el = mesh.elements[e];
                let n = if el[3] == NO_VERTEX { 3 } else { 4 };
                let mut l = [0u32; 4];
                for k in 0..n {
                    let g = el[k] as usize;
                    if local[g] == u32::MAX {
                        local[g] = verts.len() as u32;
                        verts.push(g as u32);
                    }
                    l[k] = local[g];
                }
                idx.extend_from_slice(&[l[0], l[1], l[2]]);
                if n == 4 {
                    idx.extend_from_slice(&[l[0], l[2], l[3]]);
                }
            }
            for &g in &verts {
                local[g as usize] = u32::MAX;
            }
            let pos: Vec<[f32; 3]> = verts
                .iter()
                .map(|&g| mesh.positions[g as usize].as_vec3().to_array())
                .collect();
            let color: Vec<[f32; 3]> = verts
                .iter()
                .map(|&g| {
                    (vb[g as usize] / PI * scale)
                        .clamp(DVec3::ZERO, DVec3::ONE)
                        .as_vec3()
                        .to_array()
                })
                .collect();
            let rad: Vec<[f32; 3]> = verts
                .iter()
                .map(|&g| vb[g as usize].as_vec3().to_array())
                .collect();
            let (lo, hi) = pos.iter().fold(
                ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
                |(mut lo, mut hi), p| {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                    (lo, hi)
                },
            );
            let mut vec3 = |data: &[[f32; 3]], minmax: bool| {
                let view = push_view(&mut bin, &mut views, data.iter().flatten(), ARRAY_BUFFER);
                let mut a = json!({
                    "bufferView": view,
                    "componentType": FLOAT,
                    "count": data.len(),
                    "type": "VEC3",
                });
                if minmax {
                    a["min"] = json!(lo);
                    a["max"] = json!(hi);
                }
                accessors.push(a);
                accessors.len() - 1
            };
            let p_acc = vec3(&pos, true);
            let c_acc = vec3(&color, false);
            let r_acc = vec3(&rad, false);
            let view = {
                let start = bin.len();
                for i in &idx {
                    bin.extend_from_slice(&i.to_le_bytes());
                }
                views.push(json!({
                    "buffer": 0,
                    "byteOffset": start,
                    "byteLength": bin.len() - start,
                    "target": ELEMENT_ARRAY_BUFFER,
                }));
                views.len() - 1
            };
            accessors.push(json!({
                "bufferView": view,
                "componentType": UNSIGNED_INT,
                "count": idx.len(),
                "type": "SCALAR",
                "min": [idx.iter().min().copied().unwrap_or(0)],
                "max": [idx.iter().max().copied().unwrap_or(0)],
            }));
            let material = match used_materials.iter().position(|x| x == m) {
                Some(k) => k,
                None => {
                    used_materials.push(*m);
                    used_materials.len() - 1
                }
            };
            prims.push(json!({
                "attributes": {"POSITION": p_acc, "COLOR_0": c_acc, "_RADIOSITY": r_acc},
                "indices": accessors.len() - 1,
                "material": material,
                "mode": 4,
            }));
        }
        if prims.is_empty() {
            continue;
        }
        let name = &mesh.objects[o].name;
        meshes.push(json!({"name": name, "primitives": prims}));
        nodes.push(json!({"name": name, "mesh": meshes.len() - 1}));
    }
    let materials: Vec<Value> = used_materials
        .iter()
        .map(|&m| {
            let mat = &mesh.materials[m as usize];
            json!({
                "name": mat.name,
                "pbrMetallicRoughness": {
                    "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                    "metallicFactor": 0.0,
                    "roughnessFactor": 1.0,
                },
                "extensions": {"KHR_materials_unlit": {}},
                "extras": {"rho": mat.rho.to_array(), "emission": mat.emission.to_array()},
            })
        })
        .collect();
    let mut doc = json!({
        "asset": {
            "version": "2.0",
            "generator": concat!("radiosity ", env!("CARGO_PKG_VERSION")),
            "extras": {"radiance_scale": scale},
        },
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    if bin.is_empty() {
        // A buffer must not be empty: the mesh had no elements.
        return Err(Error::InvalidArgument(
            "the mesh has no elements to export".into(),
        ));
    }
    if let Some(o) = doc.as_object_mut() {
        o.retain(|_, v| !matches!(v, Value::Array(a) if a.is_empty()));
    }
    let json = serde_json::to_vec(&doc).map_err(|e| Error::InvalidArgument(e.to_string()))?;
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0, // set by the writer
        },
        json: std::borrow::Cow::Owned(json),
        bin: Some(std::borrow::Cow::Owned(bin)),
    };
    glb.to_vec()
        .map_err(|e| Error::InvalidArgument(format!("glb container: {e}")))
}

/// Appends `data` (f32s) to `bin` as a new buffer view (4-byte aligned), returning its index.
fn push_view<'a>(
    bin: &mut Vec<u8>,
    views: &mut Vec<Value>,
    data: impl Iterator<Item = &'a f32>,
    target: u32,
) -> usize {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let start = bin.len();
    for f in data {
        bin.extend_from_slice(&f.to_le_bytes());
    }
    views.push(json!({
        "buffer": 0,
        "byteOffset": start,
        "byteLength": bin.len() - start,
        "target": target,
    }));
    views.len() - 1
}
