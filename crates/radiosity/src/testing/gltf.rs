//! glTF files built in code, for the tests of the glTF reader and of the glb export: a small
//! document builder ([`GltfBuilder`]: buffers, accessors, meshes, nodes, materials, as `.glb`
//! bytes or `.gltf` JSON with a data URI) and [`scene_to_glb`], which writes a [`Scene`] as the
//! glb a modelling tool would export (one node per object under a transformed root).
//!
//! Base64 for data URIs is written here (a dozen lines) rather than taken from a crate: only
//! this test helper needs to encode.

use crate::scene::Scene;
use glam::{DMat4, DVec3};
use serde_json::{json, Value};

/// A glTF document under construction: the JSON and its one binary buffer.
#[derive(Clone, Debug)]
pub struct GltfBuilder {
    /// The JSON document (without `buffers`, added on output).
    pub json: Value,
    /// The binary buffer.
    pub bin: Vec<u8>,
}

impl Default for GltfBuilder {
    fn default() -> Self {
        Self::new()
    }
}

/// One primitive: world or local positions, optional indices, glTF mode (4 = triangles, 5 =
/// strip, 6 = fan, 0 = points, 1 = lines), optional material index.
#[derive(Clone, Debug, Default)]
pub struct Prim {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Indices (none: 0, 1, 2, ...).
    pub indices: Option<Vec<u32>>,
    /// glTF primitive mode.
    pub mode: u32,
    /// Material index.
    pub material: Option<usize>,
}

impl GltfBuilder {
    /// An empty document (`asset` only).
    pub fn new() -> Self {
        GltfBuilder {
            json: json!({"asset": {"version": "2.0", "generator": "radiosity tests"}}),
            bin: Vec::new(),
        }
    }

    fn push(&mut self, key: &str, v: Value) -> usize {
        let arr = self.json[key].as_array_mut();
        match arr {
            Some(a) => {
                a.push(v);
                a.len() - 1
            }
            None => {
                self.json[key] = json!([v]);
                0
            }
        }
    }

    /// Appends bytes as a buffer view (4-byte aligned); returns its index.
    pub fn view(&mut self, bytes: &[u8]) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let start = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.push(
            "bufferViews",
            json!({"buffer": 0, "byteOffset": start, "byteLength": bytes.len()}),
        )
    }

    /// Adds a material (raw JSON); returns its index.
    pub fn material(&mut self, m: Value) -> usize {
        self.push("materials", m)
    }

    /// Adds a mesh of primitives; returns its index.
    pub fn mesh(&mut self, name: Option<&str>, prims: &[Prim]) -> usize {
        let mut out = Vec::new();
        for p in prims {
            let bytes: Vec<u8> = p
                .positions
                .iter()
                .flatten()
                .flat_map(|f| f.to_le_bytes())
                .collect();
            let view = self.view(&bytes);
            let (lo, hi) = p.positions.iter().fold(
                ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
                |(mut lo, mut hi), q| {
                    for k in 0..3 {
                        lo[k] = lo[k].min(q[k]);
                        hi[k] = hi[k].max(q[k]);
                    }
                    (lo, hi)
                },
            );
            let pos = self.push(
                "accessors",
                json!({"bufferView": view, "componentType": 5126, "count": p.positions.len(),
                       "type": "VEC3", "min": lo, "max": hi}),
            );
            let mut prim = json!({"attributes": {"POSITION": pos}, "mode": p.mode});
            if let Some(idx) = &p.indices {
                let bytes: Vec<u8> = idx.iter().flat_map(|i| i.to_le_bytes()).collect();
                let view = self.view(&bytes);
                let acc = self.push(
                    "accessors",
                    json!({"bufferView": view, "componentType": 5125, "count": idx.len(),
                           "type": "SCALAR"}),
                );
                prim["indices"] = json!(acc);
            }
            if let Some(m) = p.material {
                prim["material"] = json!(m);
            }
            out.push(prim);
        }
        let mut m = json!({"primitives": out});
        if let Some(n) = name {
            m["name"] = json!(n);
        }
        self.push("meshes", m)
    }

    /// Adds a node (raw JSON: `name`, `mesh`, `children`, `matrix` or TRS, `camera`, ...).
    pub fn node(&mut self, n: Value) -> usize {
        self.push("nodes", n)
    }

    /// Sets the scene's root nodes.
    pub fn scene(&mut self, roots: &[usize]) {
        self.json["scenes"] = json!([{"nodes": roots}]);
        self.json["scene"] = json!(0);
    }

    fn with_buffer(&self, uri: Option<String>) -> Value {
        let mut j = self.json.clone();
        let mut b = json!({"byteLength": self.bin.len()});
        if let Some(u) = uri {
            b["uri"] = json!(u);
        }
        if !self.bin.is_empty() {
            j["buffers"] = json!([b]);
        }
        j
    }

    /// The document as `.glb` bytes.
    pub fn glb(&self) -> Vec<u8> {
        let json = serde_json::to_vec(&self.with_buffer(None)).unwrap_or_default();
        let glb = gltf::binary::Glb {
            header: gltf::binary::Header {
                magic: *b"glTF",
                version: 2,
                length: 0,
            },
            json: json.into(),
            bin: (!self.bin.is_empty()).then(|| self.bin.clone().into()),
        };
        glb.to_vec().unwrap_or_default()
    }

    /// The document as `.gltf` JSON with the buffer in a base64 data URI.
    pub fn gltf_data_uri(&self) -> String {
        let uri = format!("data:application/octet-stream;base64,{}", base64(&self.bin));
        serde_json::to_string_pretty(&self.with_buffer(Some(uri))).unwrap_or_default()
    }

    /// The document as `.gltf` JSON whose buffer is the external file `bin_name`.
    pub fn gltf_external(&self, bin_name: &str) -> String {
        serde_json::to_string_pretty(&self.with_buffer(Some(bin_name.to_string())))
            .unwrap_or_default()
    }
}

/// Standard base64 with padding.
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = ((c[0] as u32) << 16)
            | ((*c.get(1).unwrap_or(&0) as u32) << 8)
            | (*c.get(2).unwrap_or(&0) as u32);
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// `scene` as the glb a modelling tool would export: a root node with transform `root` (its
/// inverse applied to the vertices, so the world positions stay the scene's, up to f32), one
/// child node per object (named after it) with one triangle primitive per material (quads split
/// 0-1-2, 0-2-3), materials with `baseColorFactor = rho` and the emitted radiance as
/// `emissiveFactor x KHR_materials_emissive_strength` (factor scaled to at most 1, as glTF
/// requires). Materials named in `double_sided` get `doubleSided: true` and are written once
/// (their surfaces must be one-sided in `scene`).
pub fn scene_to_glb(scene: &Scene, root: DMat4, double_sided: &[&str]) -> Vec<u8> {
    let mut b = GltfBuilder::new();
    let inv = root.inverse();
    let mut uses_strength = false;
    for m in &scene.materials {
        let strength = m.emission.max_element().max(1.0);
        let f = m.emission / strength;
        let mut j = json!({
            "name": m.name,
            "pbrMetallicRoughness": {"baseColorFactor": [m.rho.x, m.rho.y, m.rho.z, 1.0],
                                     "metallicFactor": 0.0},
            "emissiveFactor": [f.x, f.y, f.z],
        });
        if strength > 1.0 {
            j["extensions"] =
                json!({"KHR_materials_emissive_strength": {"emissiveStrength": strength}});
            uses_strength = true;
        }
        if double_sided.contains(&m.name.as_str()) {
            j["doubleSided"] = json!(true);
        }
        b.material(j);
    }
    let mut children = Vec::new();
    for (o, obj) in scene.objects.iter().enumerate() {
        let mut prims: Vec<Prim> = Vec::new();
        for s in scene.surfaces.iter().filter(|s| s.object.index() == o) {
            let k = match prims
                .iter()
                .position(|p| p.material == Some(s.material.index()))
            {
                Some(k) => k,
                None => {
                    prims.push(Prim {
                        mode: 4,
                        material: Some(s.material.index()),
                        ..Default::default()
                    });
                    prims.len() - 1
                }
            };
            let local = |p: DVec3| inv.transform_point3(p).as_vec3().to_array();
            let v = &s.vertices;
            for t in 1..v.len() - 1 {
                prims[k]
                    .positions
                    .extend([local(v[0]), local(v[t]), local(v[t + 1])]);
            }
        }
        if prims.is_empty() {
            continue;
        }
        let mesh = b.mesh(Some(&format!("{}_mesh", obj.name)), &prims);
        children.push(b.node(json!({"name": obj.name, "mesh": mesh})));
    }
    let m = root.to_cols_array();
    let r = b.node(json!({"name": "root", "matrix": m, "children": children}));
    b.scene(&[r]);
    if uses_strength {
        b.json["extensionsUsed"] = json!(["KHR_materials_emissive_strength"]);
    }
    b.glb()
}
