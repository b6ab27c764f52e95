//! Minimal OBJ and STL readers: triangles only (polygons are fan-triangulated), winding kept as in the
//! file (counter-clockwise seen from outside is the convention of both formats).

/// A triangle soup: vertices and index triples, in file order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportedMesh {
    /// Vertex positions in file units.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

/// Read an OBJ (`v` and `f` records; texture / normal indices and other records are ignored).
pub fn parse_obj(text: &str) -> Result<ImportedMesh, String> {
    let mut mesh = ImportedMesh::default();
    for (line_no, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut words = line.split_whitespace();
        let Some(tag) = words.next() else { continue };
        let at = |msg: String| format!("line {}: {msg}", line_no + 1);
        match tag {
            "v" => {
                let mut p = [0.0; 3];
                for (k, slot) in p.iter_mut().enumerate() {
                    let w = words.next().ok_or_else(|| at(format!("vertex needs 3 coordinates, found {k}")))?;
                    *slot = w.parse::<f64>().map_err(|_| at(format!("`{w}` is not a number")))?;
                    if !slot.is_finite() {
                        return Err(at(format!("`{w}` is not a finite number")));
                    }
                }
                mesh.vertices.push(p);
            }
            "f" => {
                let mut corners = Vec::new();
                for w in words {
                    let first = w.split('/').next().unwrap_or("");
                    let i: i64 = first.parse().map_err(|_| at(format!("`{w}` is not a vertex index")))?;
                    let n = mesh.vertices.len() as i64;
                    let idx = if i > 0 { i - 1 } else { n + i };
                    if i == 0 || idx < 0 || idx >= n {
                        return Err(at(format!("vertex index {i} out of range (1..={n} defined so far)")));
                    }
                    corners.push(idx as u32);
                }
                if corners.len() < 3 {
                    return Err(at(format!("face needs at least 3 vertices, found {}", corners.len())));
                }
                for k in 1..corners.len() - 1 {
                    mesh.triangles.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            "vt" | "vn" | "vp" | "o" | "g" | "s" | "usemtl" | "mtllib" | "l" | "p" => {}
            other => return Err(at(format!("unknown record `{other}`"))),
        }
    }
    if mesh.triangles.is_empty() {
        return Err("no faces".to_string());
    }
    Ok(mesh)
}

/// Read an STL file, binary or ASCII (decided by content: ASCII starts with `solid` and has `facet`).
pub fn parse_stl(bytes: &[u8]) -> Result<ImportedMesh, String> {
    let head = &bytes[..bytes.len().min(512)];
    let looks_ascii = head.starts_with(b"solid") && String::from_utf8_lossy(head).contains("facet");
    let binary_size_ok = bytes.len() >= 84 && {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        bytes.len() == 84 + 50 * n
    };
    if looks_ascii && !binary_size_ok {
        let text = std::str::from_utf8(bytes).map_err(|e| format!("ASCII STL is not UTF-8: {e}"))?;
        parse_stl_ascii(text)
    } else {
        parse_stl_binary(bytes)
    }
}

fn parse_stl_binary(bytes: &[u8]) -> Result<ImportedMesh, String> {
    if bytes.len() < 84 {
        return Err(format!("binary STL needs at least 84 bytes, file has {}", bytes.len()));
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    if bytes.len() != 84 + 50 * n {
        return Err(format!("binary STL header says {n} triangles ({} bytes) but file has {} bytes", 84 + 50 * n, bytes.len()));
    }
    let mut mesh = ImportedMesh::default();
    for t in 0..n {
        let base = 84 + 50 * t + 12; // skip the stored normal
        let mut tri = [0u32; 3];
        for (k, slot) in tri.iter_mut().enumerate() {
            let mut p = [0.0; 3];
            for (c, v) in p.iter_mut().enumerate() {
                let o = base + 12 * k + 4 * c;
                *v = f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as f64;
                if !v.is_finite() {
                    return Err(format!("triangle {t}: coordinate is not finite"));
                }
            }
            mesh.vertices.push(p);
            *slot = (mesh.vertices.len() - 1) as u32;
        }
        mesh.triangles.push(tri);
    }
    if mesh.triangles.is_empty() {
        return Err("no triangles".to_string());
    }
    Ok(mesh)
}

fn parse_stl_ascii(text: &str) -> Result<ImportedMesh, String> {
    let mut mesh = ImportedMesh::default();
    let mut pending: Vec<u32> = Vec::new();
    for (line_no, raw) in text.lines().enumerate() {
        let mut words = raw.split_whitespace();
        let at = |msg: String| format!("line {}: {msg}", line_no + 1);
        match words.next() {
            Some("vertex") => {
                let mut p = [0.0; 3];
                for (k, slot) in p.iter_mut().enumerate() {
                    let w = words.next().ok_or_else(|| at(format!("vertex needs 3 coordinates, found {k}")))?;
                    *slot = w.parse::<f64>().map_err(|_| at(format!("`{w}` is not a number")))?;
                    if !slot.is_finite() {
                        return Err(at(format!("`{w}` is not a finite number")));
                    }
                }
                mesh.vertices.push(p);
                pending.push((mesh.vertices.len() - 1) as u32);
            }
            Some("endloop") => {
                if pending.len() != 3 {
                    return Err(at(format!("facet has {} vertices; STL facets are triangles", pending.len())));
                }
                mesh.triangles.push([pending[0], pending[1], pending[2]]);
                pending.clear();
            }
            Some("solid" | "facet" | "outer" | "endfacet" | "endsolid") | None => {}
            Some(other) => return Err(at(format!("unknown keyword `{other}`"))),
        }
    }
    if !pending.is_empty() {
        return Err("file ends inside a facet".to_string());
    }
    if mesh.triangles.is_empty() {
        return Err("no facets".to_string());
    }
    Ok(mesh)
}

/// Write a mesh as ASCII OBJ (for tests and tools).
pub fn write_obj(mesh: &ImportedMesh) -> String {
    let mut s = String::new();
    for v in &mesh.vertices {
        s.push_str(&format!("v {} {} {}\n", v[0], v[1], v[2]));
    }
    for t in &mesh.triangles {
        s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    s
}

/// Write a mesh as binary STL (for tests and tools); normals from the winding.
pub fn write_stl_binary(mesh: &ImportedMesh) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-30);
        for x in n {
            out.extend_from_slice(&((x / len) as f32).to_le_bytes());
        }
        for p in [a, b, c] {
            for x in p {
                out.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> ImportedMesh {
        ImportedMesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    #[test]
    fn obj_round_trip() {
        let m = tetrahedron();
        assert_eq!(parse_obj(&write_obj(&m)).expect("valid"), m);
    }

    #[test]
    fn obj_polygons_slashes_and_negative_indices() {
        let text = "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\nf -4 -3 -2\n";
        let m = parse_obj(text).expect("valid");
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
    }

    #[test]
    fn obj_errors_name_the_line() {
        assert!(parse_obj("v 0 0 0\nv 1 0\n").unwrap_err().contains("line 2"));
        assert!(parse_obj("v 0 0 0\nf 1 2 3\n").unwrap_err().contains("out of range"));
        assert!(parse_obj("v 0 0 x\n").unwrap_err().contains("`x` is not a number"));
        assert!(parse_obj("v 0 0 0\n").unwrap_err().contains("no faces"));
    }

    #[test]
    fn stl_binary_and_ascii_round_trip() {
        let m = tetrahedron();
        let bin = parse_stl(&write_stl_binary(&m)).expect("valid");
        assert_eq!(bin.triangles.len(), 4);
        for (t_in, t_out) in m.triangles.iter().zip(&bin.triangles) {
            for k in 0..3 {
                assert_eq!(m.vertices[t_in[k] as usize], bin.vertices[t_out[k] as usize]);
            }
        }
        let ascii = "solid t\nfacet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 0 1 0\n endloop\nendfacet\nendsolid t\n";
        let a = parse_stl(ascii.as_bytes()).expect("valid");
        assert_eq!(a.vertices, vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    }

    #[test]
    fn stl_truncated_binary_is_an_error() {
        let mut bytes = write_stl_binary(&tetrahedron());
        bytes.truncate(120);
        assert!(parse_stl(&bytes).unwrap_err().contains("header says 4 triangles"));
    }
}
