//! `mesh`: a triangle mesh read from an OBJ (`tobj`) or glTF/GLB (`gltf`) file, scaled,
//! turned and placed, as a shape: its signed distance sampled on a grid of `voxel`
//! spacing (`mesh_to_sdf`). A closed (watertight) mesh is solid inside; an open one has no
//! inside, so it becomes a shell of `thickness` around its surface (`gasfx check` says
//! which). Emitters can emit from its surface or volume (their `mesh` input). Meshes are
//! read once per file content and parameters, not at every recompilation.

use super::param::{BIG, shape_output};
use super::{Cx, RESET, Value};
use crate::graph::{ErrorKind, GraphError, Node, NodeSpec};
use crate::sim::motion::euler_deg;
use crate::sim::shapes::{MeshSdf, Shape};
use glam::{Mat4, Vec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, LazyLock, Mutex};

pub const KIND: &str = "mesh";

params! {
    pub struct Params {
        file: String = text("assets/tube.obj", "OBJ, glTF or GLB file, relative to the graph file's folder (or to the working folder)"),
        scale: f32 = f(1.0, 1e-6, 1e6, "", RESET, "uniform scale of the file's units into metres"),
        rotation: Vec3 = v3([0.0, 0.0, 0.0], -360.0, 360.0, "deg", RESET, "Euler angles, applied X then Y then Z, after the scale"),
        translate: Vec3 = v3([0.5, 0.5, 0.5], -BIG, BIG, "m", RESET, "where the file's origin goes"),
        voxel: f32 = f(0.005, 1e-4, 1.0, "m", RESET, "spacing of the distance samples (about the grid's dx or finer)"),
        thickness: f32 = f(0.01, 0.0, 10.0, "m", RESET, "wall thickness of an open mesh's shell (a closed mesh is solid inside)"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "shapes",
        description: "A triangle mesh from an OBJ, glTF or GLB file as a solid: closed meshes are solid inside, open ones a shell of the given thickness.",
        inputs: vec![],
        outputs: shape_output(),
        params: Params::specs(),
    }
}

type Key = (u64, [u32; 9]);
/// Meshes already sampled, by content hash and parameters.
static CACHE: LazyLock<Mutex<HashMap<Key, Arc<MeshSdf>>>> =
    LazyLock::new(|| Mutex::new(HashMap::new()));
type Seen = (PathBuf, (u64, std::time::SystemTime), [u32; 9]);
/// The same, by file, size, modification time and parameters (no read at all).
static SEEN: LazyLock<Mutex<HashMap<Seen, Arc<MeshSdf>>>> =
    LazyLock::new(|| Mutex::new(HashMap::new()));

/// The file as the graph names it: relative to the graph's folder, else to the working
/// one, else (a built-in scene opened from the GUI's list, which has no folder) to the
/// shipped graphs' folder of this build.
fn resolve(graph_file: &str, name: &str) -> PathBuf {
    let p = Path::new(name);
    if p.is_absolute() {
        return p.to_path_buf();
    }
    let shipped = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/graphs"));
    let candidates = [
        Path::new(graph_file).parent().map(|d| d.join(p)),
        Some(p.to_path_buf()),
        Some(shipped.join(p)),
    ];
    candidates
        .into_iter()
        .flatten()
        .find(|c| c.exists())
        .unwrap_or_else(|| p.to_path_buf())
}

/// The triangles of every mesh in the file, in the file's own units (glTF: each mesh
/// placed by its node's transform in the default scene).
pub fn read_triangles(path: &Path, bytes: &[u8]) -> Result<Vec<[Vec3; 3]>, String> {
    read_mesh(path, bytes).map(|(t, _)| t)
}

/// [`read_triangles`], with the hash of the data the file refers to (a glTF file's
/// buffers; 0 for an OBJ), which identifies the mesh together with the file's own bytes.
pub fn read_mesh(path: &Path, bytes: &[u8]) -> Result<(Vec<[Vec3; 3]>, u64), String> {
    let mut extra = 0u64;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let mut tris = Vec::new();
    match ext.as_deref() {
        Some("obj") => {
            let (models, _) = tobj::load_obj_buf(
                &mut std::io::Cursor::new(bytes),
                &tobj::GPU_LOAD_OPTIONS,
                |_| Ok(Default::default()),
            )
            .map_err(|e| format!("not a readable OBJ file: {e}"))?;
            for m in models {
                let (pos, idx) = (&m.mesh.positions, &m.mesh.indices);
                let v = |i: u32| -> Option<Vec3> {
                    let i = i as usize * 3;
                    Some(Vec3::new(*pos.get(i)?, *pos.get(i + 1)?, *pos.get(i + 2)?))
                };
                for t in idx.chunks_exact(3) {
                    let (a, b, c) = (v(t[0]), v(t[1]), v(t[2]));
                    let (Some(a), Some(b), Some(c)) = (a, b, c) else {
                        return Err("a face refers to a vertex the file does not have".into());
                    };
                    tris.push([a, b, c]);
                }
            }
        }
        Some("gltf" | "glb") => {
            let (doc, buffers, _) =
                gltf::import(path).map_err(|e| format!("not a readable glTF file: {e}"))?;
            for b in &buffers {
                extra = extra.rotate_left(7) ^ xxhash_rust::xxh3::xxh3_64(&b.0);
            }
            let scene = doc
                .default_scene()
                .or_else(|| doc.scenes().next())
                .ok_or("the glTF file has no scene")?;
            let mut stack: Vec<(gltf::Node, Mat4)> =
                scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
            while let Some((node, parent)) = stack.pop() {
                let m = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
                if let Some(mesh) = node.mesh() {
                    for prim in mesh.primitives() {
                        if prim.mode() != gltf::mesh::Mode::Triangles {
                            continue;
                        }
                        let r = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
                        let Some(pos) = r.read_positions() else {
                            continue;
                        };
                        let pos: Vec<Vec3> =
                            pos.map(|p| m.transform_point3(Vec3::from(p))).collect();
                        let idx: Vec<u32> = match r.read_indices() {
                            Some(i) => i.into_u32().collect(),
                            None => (0..pos.len() as u32).collect(),
                        };
                        for t in idx.chunks_exact(3) {
                            let g = |i: u32| pos.get(i as usize).copied();
                            let (Some(a), Some(b), Some(c)) = (g(t[0]), g(t[1]), g(t[2])) else {
                                return Err("a primitive's index is out of range".into());
                            };
                            tris.push([a, b, c]);
                        }
                    }
                }
                stack.extend(node.children().map(|c| (c, m)));
            }
        }
        _ => return Err("use an .obj, .gltf or .glb file".into()),
    }
    if tris.is_empty() {
        return Err("the file has no triangles".into());
    }
    if tris.iter().flatten().any(|v| !v.is_finite()) {
        return Err("the file has vertices that are not finite numbers".into());
    }
    Ok((tris, extra))
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let path = resolve(cx.file, &p.file);
    let fail = |msg: String| {
        GraphError::new(ErrorKind::Io, cx.file, msg)
            .node(&n.id)
            .param("file")
            .hint("give an .obj, .gltf or .glb file, relative to the graph file's folder")
    };
    let bits = [
        p.scale,
        p.rotation.x,
        p.rotation.y,
        p.rotation.z,
        p.translate.x,
        p.translate.y,
        p.translate.z,
        p.voxel,
        p.thickness,
    ]
    .map(f32::to_bits);
    // a graph with keys is recompiled at every substep: an unchanged file (same path,
    // size and time) is not read again
    let stamp = std::fs::metadata(&path)
        .and_then(|m| Ok((m.len(), m.modified()?)))
        .map_err(|e| fail(format!("cannot read mesh `{}`: {e}", path.display())))?;
    let seen = (path.clone(), stamp, bits);
    if let Some(m) = SEEN.lock().ok().and_then(|c| c.get(&seen).cloned()) {
        return Ok(Value::Shape(Shape::Mesh(m)));
    }
    let bytes = std::fs::read(&path)
        .map_err(|e| fail(format!("cannot read mesh `{}`: {e}", path.display())))?;
    let (tris, extra) =
        read_mesh(&path, &bytes).map_err(|e| fail(format!("mesh `{}`: {e}", path.display())))?;
    // identified by content, not by where it was read from (checkpoints stay valid when
    // the graph is run from another folder)
    let hash = xxhash_rust::xxh3::xxh3_64(&bytes) ^ extra.rotate_left(1);
    let key = (hash, bits);
    let cached = CACHE.lock().ok().and_then(|c| c.get(&key).cloned());
    let m = match cached {
        Some(m) => m,
        None => {
            let r = euler_deg(p.rotation);
            let place = |v: Vec3| r * (v * p.scale) + p.translate;
            let tris: Vec<[Vec3; 3]> = tris.into_iter().map(|t| t.map(place)).collect();
            if tris.iter().flatten().any(|v| !v.is_finite()) {
                return Err(fail(format!(
                    "mesh `{}` placed by scale {} is too large to represent",
                    path.display(),
                    p.scale
                ))
                .param("scale")
                .hint("use a smaller scale"));
            }
            let samples = MeshSdf::sample_count(&tris, p.voxel, p.thickness);
            if samples.is_nan() || samples > 16e6 {
                // the placed mesh's size: what scale and voxel together decide
                let (lo, hi) = tris.iter().flatten().fold(
                    (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
                    |(lo, hi), v| (lo.min(*v), hi.max(*v)),
                );
                let size = hi - lo;
                return Err(fail(format!(
                    "mesh `{}`, {:.3} × {:.3} × {:.3} m after its scale {}, at voxel {} m needs {samples:.0} distance samples (at most 16 million)",
                    path.display(),
                    size.x,
                    size.y,
                    size.z,
                    p.scale,
                    p.voxel
                ))
                .param("voxel")
                .hint("use a larger voxel, a smaller scale or a smaller thickness"));
            }
            let name = path
                .file_name()
                .map_or_else(|| p.file.clone(), |f| f.to_string_lossy().into_owned());
            let m = Arc::new(MeshSdf::build(name, hash, tris, p.voxel, p.thickness));
            if let Ok(mut c) = CACHE.lock() {
                c.insert(key, m.clone());
            }
            m
        }
    };
    if let Ok(mut c) = SEEN.lock() {
        c.insert(seen, m.clone());
    }
    Ok(Value::Shape(Shape::Mesh(m)))
}
