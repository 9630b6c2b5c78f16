//! Wavefront OBJ reader: `v`, `f` (with `a`, `a/b`, `a//c`, `a/b/c`, negative
//! indices, polygons fan-triangulated); `vn`, `vt`, groups, materials and other
//! statements are read past. One file is one pose.

use super::ImportError;
use crate::math::Point;
use crate::mesh::TriMesh;

/// Parses OBJ text. `file` names the input in errors.
pub fn parse_obj(file: &str, bytes: &[u8]) -> Result<TriMesh, ImportError> {
    parse_obj_limited(file, bytes, usize::MAX)
}

/// [`parse_obj`], refusing polygons of more than `max_polygon` corners.
pub fn parse_obj_limited(
    file: &str,
    bytes: &[u8],
    max_polygon: usize,
) -> Result<TriMesh, ImportError> {
    let text = String::from_utf8_lossy(bytes);
    let mut reader = ObjReader {
        file,
        max_polygon,
        positions: Vec::new(),
        triangles: Vec::new(),
        max_index: None,
        corners: Vec::with_capacity(8),
    };
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut tokens = line.split_ascii_whitespace();
        match tokens.next() {
            Some("v") => reader.vertex(n + 1, tokens)?,
            Some("f") => reader.face(n + 1, tokens)?,
            _ => {}
        }
    }
    reader.finish()
}

/// The state of a parse: what is read so far.
struct ObjReader<'a> {
    file: &'a str,
    max_polygon: usize,
    positions: Vec<Point>,
    triangles: Vec<[u32; 3]>,
    /// (line, triangle, index) of the face whose positive index runs furthest past the
    /// vertices read so far: it is checked once all vertices are known.
    max_index: Option<(usize, usize, u64)>,
    /// The face being read (reused).
    corners: Vec<u32>,
}

impl ObjReader<'_> {
    fn err(&self, line: usize, what: String) -> ImportError {
        ImportError::Obj {
            file: self.file.to_string(),
            line,
            what,
        }
    }

    /// `v x y z` (further values, e.g. colours, are ignored).
    fn vertex<'t>(
        &mut self,
        line_no: usize,
        mut tokens: impl Iterator<Item = &'t str>,
    ) -> Result<(), ImportError> {
        let vertex = self.positions.len();
        let mut xyz = [0.0f64; 3];
        for (k, c) in xyz.iter_mut().enumerate() {
            let tok = tokens.next().ok_or_else(|| {
                self.err(
                    line_no,
                    format!("vertex {vertex} has {k} coordinates, needs 3"),
                )
            })?;
            *c = tok.parse::<f64>().map_err(|_| {
                self.err(line_no, format!("vertex {vertex}: '{tok}' is not a number"))
            })?;
            if !c.is_finite() {
                return Err(ImportError::NonFinite {
                    file: self.file.to_string(),
                    pose: format!("line {line_no}"),
                    vertex,
                    value: *c,
                });
            }
            // Frames are written as f32: a coordinate past its range would come back
            // as infinity (bare `inf` in ndjson, `null` bounds in a glb).
            if c.abs() > f32::MAX as f64 {
                return Err(self.err(
                    line_no,
                    format!(
                        "vertex {vertex}: coordinate {tok} is outside the range of a 32-bit float (±3.4e38)"
                    ),
                ));
            }
        }
        if vertex >= u32::MAX as usize {
            return Err(self.err(line_no, "more than 2^32-1 vertices".into()));
        }
        self.positions.push(Point::new(xyz[0], xyz[1], xyz[2]));
        Ok(())
    }

    /// `f a b c …` (`v`, `v/vt`, `v//vn`, `v/vt/vn`; negative indices count back),
    /// fanned into triangles.
    fn face<'t>(
        &mut self,
        line_no: usize,
        tokens: impl Iterator<Item = &'t str>,
    ) -> Result<(), ImportError> {
        self.corners.clear();
        for tok in tokens {
            let index = self.corner(line_no, tok)?;
            if self.corners.len() == self.max_polygon {
                return Err(ImportError::Limit {
                    file: self.file.to_string(),
                    what: format!(
                        "line {line_no}: face has more than {} corners (--max-polygon)",
                        self.max_polygon
                    ),
                });
            }
            self.corners.push(index);
        }
        let c = &self.corners;
        if c.len() < 3 {
            return Err(self.err(
                line_no,
                format!("face has {} corners, needs at least 3", c.len()),
            ));
        }
        for k in 1..c.len() - 1 {
            self.triangles.push([c[0], c[k], c[k + 1]]);
        }
        Ok(())
    }

    /// A face corner's 0-based vertex index.
    fn corner(&mut self, line_no: usize, tok: &str) -> Result<u32, ImportError> {
        let first = tok.split('/').next().unwrap_or("");
        let i: i64 = first
            .parse()
            .map_err(|_| self.err(line_no, format!("face corner '{tok}' has no vertex index")))?;
        let count = self.positions.len() as i64;
        let index = if i > 0 {
            i - 1
        } else if i < 0 {
            if i.unsigned_abs() > count as u64 {
                return Err(self.err(
                    line_no,
                    format!("relative vertex index {i} reaches before the first vertex ({count} read so far)"),
                ));
            }
            count + i
        } else {
            return Err(self.err(line_no, "vertex index 0 (OBJ indices start at 1)".into()));
        };
        if index >= u32::MAX as i64 {
            return Err(self.err(line_no, format!("vertex index {i} is too large")));
        }
        if index >= count && self.max_index.is_none_or(|(_, _, m)| (index as u64) > m) {
            self.max_index = Some((line_no, self.triangles.len(), index as u64));
        }
        Ok(index as u32)
    }

    /// The mesh, once every face's vertices exist and there is a face.
    fn finish(self) -> Result<TriMesh, ImportError> {
        if let Some((line, triangle, index)) = self.max_index {
            if index as usize >= self.positions.len() {
                return Err(ImportError::Obj {
                    file: self.file.to_string(),
                    line,
                    what: format!(
                        "face (triangle {triangle}) refers to vertex {} but the file has {} vertices",
                        index + 1,
                        self.positions.len()
                    ),
                });
            }
        }
        if self.triangles.is_empty() {
            return Err(ImportError::content(
                self.file,
                "no faces: the OBJ holds no triangles",
            ));
        }
        Ok(TriMesh {
            positions: self.positions,
            triangles: self.triangles,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_all_face_forms_negative_indices_polygons_and_crlf() {
        let src = "# a quad and a triangle\r\nv 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\n\r\nvn 0 0 1\nvt 0 0\n\
                   f 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 -3//1 -1//1\nf 1/1 2/1 4/1\ng x\nusemtl m\n";
        let m = parse_obj("t.obj", src.as_bytes()).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(
            m.triangles,
            vec![[0, 1, 2], [0, 2, 3], [0, 1, 3], [0, 1, 3]]
        );
    }

    #[test]
    fn missing_vertex_names_file_line_and_vertex() {
        let e = parse_obj("bad.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("bad.obj") && msg.contains("line 5") && msg.contains("vertex 9"),
            "{msg}"
        );
    }

    #[test]
    fn non_finite_and_malformed_coordinates_are_refused() {
        let e = parse_obj("n.obj", b"v 0 nan 0\n").unwrap_err();
        assert!(matches!(e, ImportError::NonFinite { vertex: 0, .. }), "{e}");
        let e = parse_obj("n.obj", b"v 0 1e999 0\n").unwrap_err();
        assert!(matches!(e, ImportError::NonFinite { .. }), "{e}");
        let e = parse_obj("n.obj", b"v 0 x 0\n").unwrap_err();
        assert!(e.to_string().contains("'x' is not a number"), "{e}");
        let e = parse_obj("n.obj", b"v 0 0\n").unwrap_err();
        assert!(e.to_string().contains("needs 3"), "{e}");
        let e = parse_obj("n.obj", b"v 0 0 0\nf 1 0 1\n").unwrap_err();
        assert!(e.to_string().contains("index 0"), "{e}");
        let e = parse_obj("n.obj", b"v 0 0 0\nf 1 1\n").unwrap_err();
        assert!(e.to_string().contains("at least 3"), "{e}");
        let e = parse_obj("n.obj", b"v 0 0 0\nf 1 1 -9223372036854775808\n").unwrap_err();
        assert!(
            e.to_string()
                .contains("relative vertex index -9223372036854775808 reaches before"),
            "{e}"
        );
        let e = parse_obj_limited("n.obj", b"v 0 0 0\nf 1 1 1 1 1\n", 4).unwrap_err();
        assert!(e.to_string().contains("more than 4 corners"), "{e}");
        let e = parse_obj("n.obj", b"# nothing\n").unwrap_err();
        assert!(e.to_string().contains("no triangles"), "{e}");
    }
}
