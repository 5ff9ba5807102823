//! Mesh files: OBJ (tobj) and STL (stl_io), read into a `TriangleSoup` in millimetres.

use katoptra_optics::Vec3;
use katoptra_optics::mirror::TriangleSoup;
use std::path::Path;

/// The mesh file formats the scene format reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MeshFormat {
    /// Wavefront OBJ (faces triangulated; materials ignored).
    Obj,
    /// STL, ASCII or binary.
    Stl,
}

impl MeshFormat {
    /// The format of a file name's extension (`.obj`, `.stl`, any case).
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)?;
        match ext.as_str() {
            "obj" => Some(MeshFormat::Obj),
            "stl" => Some(MeshFormat::Stl),
            _ => None,
        }
    }
}

/// Reads a mesh file. `shown` is the name used in messages (as written in the scene);
/// `unit_mm` scales the file's coordinates to millimetres.
pub(crate) fn load_mesh(path: &Path, shown: &str, unit_mm: f64) -> Result<TriangleSoup, String> {
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(format!("file not found: {shown}"));
        }
        Err(e) => return Err(format!("cannot read {shown}: {e}")),
        Ok(m) if !m.is_file() => return Err(format!("{shown} is not a file")),
        Ok(_) => {}
    }
    let Some(format) = MeshFormat::from_path(path) else {
        return Err(format!(
            "{shown}: unsupported mesh format (expected an .obj or .stl file)"
        ));
    };
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {shown}: {e}"))?;
    parse_mesh(&bytes, format, shown, unit_mm)
}

/// Parses the bytes of a mesh file (the in-memory half of reading a scene's mesh file;
/// also the entry point of the fuzz target `mesh`). `shown` names the file in messages;
/// `unit_mm` scales the coordinates to millimetres. Never panics.
pub fn parse_mesh(
    bytes: &[u8],
    format: MeshFormat,
    shown: &str,
    unit_mm: f64,
) -> Result<TriangleSoup, String> {
    let mut soup = match format {
        MeshFormat::Obj => load_obj(bytes, shown)?,
        MeshFormat::Stl => load_stl(bytes, shown)?,
    };
    if unit_mm != 1.0 {
        for v in &mut soup.vertices {
            *v *= unit_mm;
        }
    }
    Ok(soup)
}

/// The OBJ elements a face index can refer to: `v`, `vt`, `vn`, in the order of the index's
/// slash-separated parts (`v/vt/vn`).
const OBJ_ELEMENTS: [(&str, &str); 3] = [
    ("v", "vertex"),
    ("vt", "texture coordinate"),
    ("vn", "normal"),
];

/// Checks every index of the `f` and `l` lines before tobj sees them: an OBJ index is 1-based
/// (`1..=count`) or relative (`-1` the element defined last before the line). tobj 4.0.5
/// turns an index outside these ranges into a wrapped `usize` and multiplies it by 3
/// unchecked for texture coordinates and normals, which panics in builds with overflow
/// checks (found by the `mesh` fuzz target; docs/reliability.md#fuzzing). Positive indices
/// may refer forward (tobj resolves them after reading the file), so they are checked against
/// the file's totals, relative ones against the counts up to their line. Lines that are not
/// UTF-8 or whose indices do not parse are left to tobj, which rejects them.
fn check_obj_indices(bytes: &[u8], shown: &str) -> Result<(), String> {
    let element = |tag: &str| OBJ_ELEMENTS.iter().position(|(t, _)| *t == tag);
    let lines = || {
        bytes
            .split(|&b| b == b'\n')
            .map(|l| std::str::from_utf8(l).ok())
    };
    let mut totals = [0i128; 3];
    for line in lines().flatten() {
        if let Some(k) = line.split_whitespace().next().and_then(element) {
            totals[k] += 1;
        }
    }
    let mut seen = [0i128; 3];
    for (n, line) in lines().enumerate() {
        let Some(line) = line else { continue };
        let mut words = line.split_whitespace();
        let Some(tag) = words.next() else { continue };
        if let Some(k) = element(tag) {
            seen[k] += 1;
            continue;
        }
        if tag != "f" && tag != "l" {
            continue;
        }
        for vertex in words {
            for (k, part) in vertex.split('/').enumerate().take(3) {
                let Ok(index) = part.parse::<i128>() else {
                    continue;
                };
                let (tag, what) = OBJ_ELEMENTS[k];
                let problem = if index == 0 {
                    Some("OBJ indices start at 1".to_string())
                } else if index > totals[k] {
                    Some(format!("the file has {} `{tag}` lines", totals[k]))
                } else if index < -seen[k] {
                    Some(format!("only {} `{tag}` lines come before it", seen[k]))
                } else {
                    None
                };
                if let Some(problem) = problem {
                    return Err(format!(
                        "cannot read {shown}: line {}: {what} index {index} in {vertex:?} is out \
                         of range ({problem})",
                        n + 1
                    ));
                }
            }
        }
    }
    Ok(())
}

fn load_obj(bytes: &[u8], shown: &str) -> Result<TriangleSoup, String> {
    check_obj_indices(bytes, shown)?;
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
    };
    // Materials are irrelevant to a mirror: `mtllib` lines are not followed (a missing .mtl
    // is not an error).
    let (models, _materials) =
        tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &options, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .map_err(|e| format!("cannot read {shown}: {e}"))?;
    let mut soup = TriangleSoup::default();
    let with_normals = !models.is_empty()
        && models
            .iter()
            .all(|m| !m.mesh.normals.is_empty() && m.mesh.normals.len() == m.mesh.positions.len());
    for model in &models {
        let mesh = &model.mesh;
        if mesh.positions.len() % 3 != 0 || mesh.indices.len() % 3 != 0 {
            return Err(format!("cannot read {shown}: malformed mesh data"));
        }
        let base = soup.vertices.len();
        let base32 = u32::try_from(base).map_err(|_| format!("{shown}: too many vertices"))?;
        soup.vertices.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        if with_normals {
            soup.normals.extend(
                mesh.normals
                    .chunks_exact(3)
                    .map(|n| Vec3::new(n[0], n[1], n[2])),
            );
        }
        for t in mesh.indices.chunks_exact(3) {
            let tri = [t[0], t[1], t[2]].map(|i| i.checked_add(base32));
            match tri {
                [Some(a), Some(b), Some(c)] => soup.indices.push([a, b, c]),
                _ => return Err(format!("{shown}: too many vertices")),
            }
        }
    }
    Ok(soup)
}

fn load_stl(bytes: &[u8], shown: &str) -> Result<TriangleSoup, String> {
    let mut reader = std::io::Cursor::new(bytes);
    let mesh = stl_io::read_stl(&mut reader).map_err(|e| format!("cannot read {shown}: {e}"))?;
    let mut soup = TriangleSoup {
        vertices: mesh
            .vertices
            .iter()
            .map(|v| Vec3::new(v[0] as f64, v[1] as f64, v[2] as f64))
            .collect(),
        ..TriangleSoup::default()
    };
    for face in &mesh.faces {
        let tri = face.vertices.map(u32::try_from);
        match tri {
            [Ok(a), Ok(b), Ok(c)] => soup.indices.push([a, b, c]),
            _ => return Err(format!("{shown}: too many vertices")),
        }
    }
    Ok(soup)
}
