//! PLY (Stanford polygon format) for triangle meshes and point clouds.
//!
//! Writes `binary_little_endian` (the default: compact and exact) or `ascii`, with vertex
//! positions as `double` so world coordinates keep full precision, optional `nx ny nz` normals
//! (`float`) and `red green blue` colours (`uchar`), and triangle faces as
//! `list uchar int vertex_indices`. Reads ASCII and binary little-endian files with any scalar
//! property types, ignores properties and elements it does not know, and fan-triangulates
//! polygons. [`PointCloudWriter`] streams a cloud too large to hold.

use std::io::{self, BufRead, BufReader, Read, Seek};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    Ascii,
    BinaryLittleEndian,
}

/// Vertices with optional per-vertex normals and colours, and triangles (empty for a cloud).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyData {
    pub vertices: Vec<[f64; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    pub colors: Option<Vec<[u8; 3]>>,
    pub faces: Vec<[u32; 3]>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    /// The little-endian value at the start of `b` (at least `size()` bytes).
    fn decode(self, b: &[u8]) -> f64 {
        let a4 = || [b[0], b[1], b[2], b[3]];
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes(a4()) as f64,
            Scalar::U32 => u32::from_le_bytes(a4()) as f64,
            Scalar::F32 => f32::from_le_bytes(a4()) as f64,
            Scalar::F64 => f64::from_le_bytes(b[..8].try_into().expect("8 bytes")),
        }
    }

    fn read_binary(self, r: &mut impl Read) -> io::Result<f64> {
        let mut b = [0u8; 8];
        r.read_exact(&mut b[..self.size()])?;
        Ok(self.decode(&b))
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

fn bad(path: &Path, msg: impl std::fmt::Display) -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidData,
        format!("{}: {msg}", path.display()),
    )
}

/// Where a vertex record's fields are among its properties.
struct VertexLayout {
    xyz: [usize; 3],
    normal: Option<[usize; 3]>,
    color: Option<[usize; 3]>,
}

impl VertexLayout {
    fn push(&self, values: &[f64], out: &mut PlyData) {
        out.vertices.push(self.xyz.map(|i| values[i]));
        if let (Some(n), Some(nv)) = (self.normal, out.normals.as_mut()) {
            nv.push(n.map(|i| values[i] as f32));
        }
        if let (Some(c), Some(cv)) = (self.color, out.colors.as_mut()) {
            cv.push(c.map(|i| values[i] as u8));
        }
    }
}

/// Records a block read of a binary element holds: decoding at fixed offsets from a block is
/// several times faster than a reader call per value.
const BLOCK_RECORDS: usize = 1 << 16;

/// Reads `count` records of scalar properties (`types`), calling `each` with each record's
/// values; `decode` false skips them unread.
fn read_scalar_records(
    r: &mut impl Read,
    types: &[Scalar],
    count: usize,
    decode: bool,
    mut each: impl FnMut(&[f64]),
) -> io::Result<()> {
    let record: usize = types.iter().map(|t| t.size()).sum();
    let mut block = vec![0u8; record * count.min(BLOCK_RECORDS)];
    let mut values = vec![0.0f64; types.len()];
    let mut left = count;
    while left > 0 {
        let n = left.min(BLOCK_RECORDS);
        r.read_exact(&mut block[..n * record])?;
        if decode {
            for rec in block[..n * record].chunks_exact(record) {
                let mut at = 0;
                for (v, t) in values.iter_mut().zip(types) {
                    *v = t.decode(&rec[at..]);
                    at += t.size();
                }
                each(&values);
            }
        }
        left -= n;
    }
    Ok(())
}

impl PlyData {
    /// Reads a mesh or a cloud: its vertices with their normals and colours where it has
    /// them, and its faces.
    pub fn read(path: &Path) -> io::Result<PlyData> {
        Self::read_with(path, true)
    }

    /// A cloud's vertex positions only (what scoring needs): a cloud of tens of millions of
    /// points without the normals and colours it does not use.
    pub fn read_vertices(path: &Path) -> io::Result<Vec<[f64; 3]>> {
        Ok(Self::read_with(path, false)?.vertices)
    }

    /// [`Self::parse`], every error naming the file.
    fn read_with(path: &Path, attributes: bool) -> io::Result<PlyData> {
        Self::parse(path, attributes).map_err(|e| {
            let name = path.display().to_string();
            if e.to_string().starts_with(&name) {
                e
            } else {
                io::Error::new(e.kind(), format!("{name}: {e}"))
            }
        })
    }

    fn parse(path: &Path, attributes: bool) -> io::Result<PlyData> {
        let file = std::fs::File::open(path)?;
        let file_len = file.metadata()?.len();
        let mut r = BufReader::new(file);
        let mut line = String::new();
        r.read_line(&mut line)?;
        if line.trim_end() != "ply" {
            return Err(bad(path, "not a PLY file (first line is not \"ply\")"));
        }
        let mut format = None;
        let mut elements: Vec<Element> = Vec::new();
        loop {
            line.clear();
            if r.read_line(&mut line)? == 0 {
                return Err(bad(path, "header has no end_header"));
            }
            let t: Vec<&str> = line.split_whitespace().collect();
            match t.as_slice() {
                ["format", "ascii", _] => format = Some(PlyFormat::Ascii),
                ["format", "binary_little_endian", _] => {
                    format = Some(PlyFormat::BinaryLittleEndian)
                }
                ["format", f, _] => {
                    return Err(bad(
                        path,
                        format!(
                            "PLY format {f} is not supported (use ascii or binary_little_endian)"
                        ),
                    ));
                }
                ["comment", ..] | ["obj_info", ..] | [] => {}
                ["element", name, count] => elements.push(Element {
                    name: name.to_string(),
                    count: count
                        .parse()
                        .map_err(|_| bad(path, format!("bad element count {count}")))?,
                    properties: vec![],
                }),
                ["property", "list", count, item, name] => {
                    let el = elements
                        .last_mut()
                        .ok_or_else(|| bad(path, "property before element"))?;
                    el.properties.push(Property::List {
                        name: name.to_string(),
                        count: Scalar::parse(count)
                            .ok_or_else(|| bad(path, format!("unknown type {count}")))?,
                        item: Scalar::parse(item)
                            .ok_or_else(|| bad(path, format!("unknown type {item}")))?,
                    });
                }
                ["property", ty, name] => {
                    let el = elements
                        .last_mut()
                        .ok_or_else(|| bad(path, "property before element"))?;
                    el.properties.push(Property::Scalar {
                        name: name.to_string(),
                        ty: Scalar::parse(ty)
                            .ok_or_else(|| bad(path, format!("unknown type {ty}")))?,
                    });
                }
                ["end_header"] => break,
                _ => {
                    return Err(bad(
                        path,
                        format!("unexpected header line {:?}", line.trim_end()),
                    ));
                }
            }
        }
        let format = format.ok_or_else(|| bad(path, "header has no format line"))?;

        let mut out = PlyData::default();
        let mut ascii_tokens: Vec<String> = Vec::new();
        let mut ascii_pos = 0usize;
        if format == PlyFormat::Ascii {
            let mut rest = String::new();
            r.read_to_string(&mut rest)?;
            ascii_tokens = rest.split_whitespace().map(str::to_string).collect();
        }
        let mut next = |ty: Scalar, r: &mut BufReader<std::fs::File>| -> io::Result<f64> {
            match format {
                PlyFormat::BinaryLittleEndian => ty.read_binary(r),
                PlyFormat::Ascii => {
                    let tok = ascii_tokens
                        .get(ascii_pos)
                        .ok_or_else(|| bad(path, "file ends before its data"))?;
                    ascii_pos += 1;
                    tok.parse::<f64>()
                        .map_err(|_| bad(path, format!("cannot parse number {tok:?}")))
                }
            }
        };

        let mut vertices_read = false;
        for el in &elements {
            let is_vertex = el.name == "vertex";
            let is_face = el.name == "face" && attributes;
            if vertices_read && !attributes {
                break; // what follows the vertices is not wanted
            }
            vertices_read |= is_vertex;
            let names: Vec<&str> = el
                .properties
                .iter()
                .map(|p| match p {
                    Property::Scalar { name, .. } | Property::List { name, .. } => name.as_str(),
                })
                .collect();
            let at = |n: &str| names.iter().position(|x| *x == n);
            let three = |a: &str, b: &str, c: &str| Some([at(a)?, at(b)?, at(c)?]);
            let layout = if is_vertex {
                let Some(xyz) = three("x", "y", "z") else {
                    return Err(bad(path, "vertex element lacks x, y, z"));
                };
                let layout = VertexLayout {
                    xyz,
                    normal: three("nx", "ny", "nz").filter(|_| attributes),
                    color: three("red", "green", "blue").filter(|_| attributes),
                };
                // No more than the file can hold (3 bytes a vertex at least): a damaged count
                // is an error below, not an allocation that aborts.
                let capacity = el.count.min(file_len as usize / 3);
                out.normals = layout.normal.map(|_| Vec::with_capacity(capacity));
                out.colors = layout.color.map(|_| Vec::with_capacity(capacity));
                out.vertices.reserve(capacity);
                Some(layout)
            } else {
                None
            };
            let scalars: Option<Vec<Scalar>> = el
                .properties
                .iter()
                .map(|p| match p {
                    Property::Scalar { ty, .. } => Some(*ty),
                    Property::List { .. } => None,
                })
                .collect();
            if let (PlyFormat::BinaryLittleEndian, Some(types)) = (format, &scalars) {
                let record: u64 = types.iter().map(|t| t.size() as u64).sum();
                let left = file_len.saturating_sub(r.stream_position()?);
                if (el.count as u64).saturating_mul(record) > left {
                    return Err(bad(
                        path,
                        format!(
                            "the header declares {} {} records of {record} bytes, but {left} bytes follow it: the file is cut short or its header is wrong; write it again",
                            el.count, el.name
                        ),
                    ));
                }
                read_scalar_records(&mut r, types, el.count, layout.is_some(), |values| {
                    if let Some(l) = &layout {
                        l.push(values, &mut out);
                    }
                })
                .map_err(|e| match e.kind() {
                    io::ErrorKind::UnexpectedEof => bad(
                        path,
                        format!(
                            "file ends inside its {} {} records; write it again",
                            el.count, el.name
                        ),
                    ),
                    _ => e,
                })?;
                continue;
            }
            let mut values = vec![0.0f64; el.properties.len()];
            let mut list: Vec<f64> = Vec::new();
            for _ in 0..el.count {
                for (k, p) in el.properties.iter().enumerate() {
                    match p {
                        Property::Scalar { ty, .. } => values[k] = next(*ty, &mut r)?,
                        Property::List { name, count, item } => {
                            let n = next(*count, &mut r)? as usize;
                            list.clear();
                            for _ in 0..n {
                                list.push(next(*item, &mut r)?);
                            }
                            if is_face && (name == "vertex_indices" || name == "vertex_index") {
                                if n < 3 {
                                    return Err(bad(path, "face with fewer than 3 vertices"));
                                }
                                for i in 1..n - 1 {
                                    out.faces.push([
                                        list[0] as u32,
                                        list[i] as u32,
                                        list[i + 1] as u32,
                                    ]);
                                }
                            }
                        }
                    }
                }
                if let Some(l) = &layout {
                    l.push(&values, &mut out);
                }
            }
        }
        let nv = out.vertices.len() as u32;
        if let Some(f) = out.faces.iter().find(|f| f.iter().any(|&i| i >= nv)) {
            return Err(bad(
                path,
                format!("face {f:?} refers to a vertex past the {nv} vertices"),
            ));
        }
        Ok(out)
    }

    /// Serialises to PLY bytes.
    pub fn to_bytes(&self, format: PlyFormat) -> Vec<u8> {
        let h = header(
            format,
            self.vertices.len(),
            self.normals.is_some(),
            self.colors.is_some(),
            self.faces.len(),
        );
        let mut b = h.into_bytes();
        match format {
            PlyFormat::BinaryLittleEndian => {
                for (i, v) in self.vertices.iter().enumerate() {
                    for c in v {
                        b.extend(c.to_le_bytes());
                    }
                    if let Some(n) = &self.normals {
                        for c in n[i] {
                            b.extend(c.to_le_bytes());
                        }
                    }
                    if let Some(c) = &self.colors {
                        b.extend(c[i]);
                    }
                }
                for f in &self.faces {
                    b.push(3);
                    for i in f {
                        b.extend((*i as i32).to_le_bytes());
                    }
                }
            }
            PlyFormat::Ascii => {
                let mut s = String::new();
                for (i, v) in self.vertices.iter().enumerate() {
                    s.push_str(&format!("{:?} {:?} {:?}", v[0], v[1], v[2]));
                    if let Some(n) = &self.normals {
                        s.push_str(&format!(" {:?} {:?} {:?}", n[i][0], n[i][1], n[i][2]));
                    }
                    if let Some(c) = &self.colors {
                        s.push_str(&format!(" {} {} {}", c[i][0], c[i][1], c[i][2]));
                    }
                    s.push('\n');
                }
                for f in &self.faces {
                    s.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
                }
                b.extend(s.into_bytes());
            }
        }
        b
    }

    /// Writes atomically (temporary name, then rename).
    pub fn write(&self, path: &Path, format: PlyFormat) -> io::Result<()> {
        crate::colmap::write_atomic(path, &self.to_bytes(format))
    }
}

/// The header of a file with `vertices` (and their optional normals and colours) and
/// `faces`: the one place its layout is written.
fn header(format: PlyFormat, vertices: usize, normals: bool, colors: bool, faces: usize) -> String {
    let mut h = String::from("ply\n");
    h.push_str(match format {
        PlyFormat::Ascii => "format ascii 1.0\n",
        PlyFormat::BinaryLittleEndian => "format binary_little_endian 1.0\n",
    });
    h.push_str(&format!("element vertex {vertices}\n"));
    h.push_str("property double x\nproperty double y\nproperty double z\n");
    if normals {
        h.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if colors {
        h.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    if faces > 0 {
        h.push_str(&format!("element face {faces}\n"));
        h.push_str("property list uchar int vertex_indices\n");
    }
    h.push_str("end_header\n");
    h
}

/// A binary point cloud with normals and colours written as it is made, so that memory does
/// not grow with the cloud: the vertices go to a body file beside `path`, and
/// [`PointCloudWriter::finish`] writes the header with their count, appends the body and
/// renames into place. The bytes are [`PlyData::to_bytes`]'s for the same points; a writer
/// dropped unfinished removes its body and leaves `path` as it was.
pub struct PointCloudWriter {
    path: std::path::PathBuf,
    body_path: std::path::PathBuf,
    body: Option<io::BufWriter<std::fs::File>>,
    count: usize,
}

impl PointCloudWriter {
    pub fn create(path: &Path) -> io::Result<PointCloudWriter> {
        let mut body_path = path.as_os_str().to_owned();
        body_path.push(".body.tmp");
        let body_path = std::path::PathBuf::from(body_path);
        let body = io::BufWriter::new(std::fs::File::create(&body_path)?);
        Ok(PointCloudWriter {
            path: path.to_path_buf(),
            body_path,
            body: Some(body),
            count: 0,
        })
    }

    pub fn push(&mut self, xyz: [f64; 3], normal: [f32; 3], color: [u8; 3]) -> io::Result<()> {
        use io::Write;
        let mut b = [0u8; 39];
        for (i, c) in xyz.iter().enumerate() {
            b[8 * i..8 * i + 8].copy_from_slice(&c.to_le_bytes());
        }
        for (i, c) in normal.iter().enumerate() {
            b[24 + 4 * i..28 + 4 * i].copy_from_slice(&c.to_le_bytes());
        }
        b[36..].copy_from_slice(&color);
        self.body.as_mut().expect("not finished").write_all(&b)?;
        self.count += 1;
        Ok(())
    }

    /// The file `finish` writes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Points pushed so far.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Header, then the body, written to a temporary name and renamed to `path`; returns the
    /// number of points.
    pub fn finish(mut self) -> io::Result<usize> {
        use io::Write;
        let mut body = self.body.take().expect("not finished");
        body.flush()?;
        drop(body);
        let h = header(PlyFormat::BinaryLittleEndian, self.count, true, true, 0);
        let mut tmp = self.path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = std::path::PathBuf::from(tmp);
        let written = (|| {
            let mut out = std::fs::File::create(&tmp)?;
            out.write_all(h.as_bytes())?;
            io::copy(&mut std::fs::File::open(&self.body_path)?, &mut out)?;
            out.flush()?;
            std::fs::rename(&tmp, &self.path)
        })();
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written.map(|()| self.count)
    }
}

impl Drop for PointCloudWriter {
    /// The body is scratch: removed whether or not the cloud was finished.
    fn drop(&mut self) {
        drop(self.body.take());
        let _ = std::fs::remove_file(&self.body_path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mesh() -> PlyData {
        PlyData {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [1.0 / 3.0, 0.0, 1e-9],
                [0.0, 123456.789, -2.0],
                [1.0, 1.0, 1.0],
            ],
            normals: Some(vec![[0.0, 0.0, 1.0]; 4]),
            colors: Some(vec![[1, 2, 3], [255, 0, 0], [0, 255, 0], [9, 9, 9]]),
            faces: vec![[0, 1, 2], [1, 3, 2]],
        }
    }

    #[test]
    fn round_trip_both_formats() {
        for (fmt, name) in [
            (PlyFormat::BinaryLittleEndian, "bin"),
            (PlyFormat::Ascii, "ascii"),
        ] {
            let p = std::env::temp_dir()
                .join(format!("geometry-ply-{name}-{}.ply", std::process::id()));
            let m = mesh();
            m.write(&p, fmt).unwrap();
            assert_eq!(PlyData::read(&p).unwrap(), m, "{name}");
            let cloud = PlyData {
                faces: vec![],
                normals: None,
                colors: None,
                ..mesh()
            };
            cloud.write(&p, fmt).unwrap();
            assert_eq!(PlyData::read(&p).unwrap(), cloud, "{name} cloud");
        }
    }

    #[test]
    fn a_streamed_cloud_is_the_same_bytes_and_an_abandoned_one_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("geometry-ply-stream-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cloud = PlyData {
            faces: vec![],
            ..mesh()
        };
        let path = dir.join("dense.ply");
        let mut w = PointCloudWriter::create(&path).unwrap();
        for (i, v) in cloud.vertices.iter().enumerate() {
            w.push(
                *v,
                cloud.normals.as_ref().unwrap()[i],
                cloud.colors.as_ref().unwrap()[i],
            )
            .unwrap();
        }
        assert_eq!(w.count(), 4);
        assert_eq!(w.finish().unwrap(), 4);
        assert_eq!(
            std::fs::read(&path).unwrap(),
            cloud.to_bytes(PlyFormat::BinaryLittleEndian)
        );
        // Dropped before finishing: the old file stays and no scratch is left beside it.
        let mut w = PointCloudWriter::create(&path).unwrap();
        w.push([9.0; 3], [0.0, 0.0, 1.0], [1, 1, 1]).unwrap();
        drop(w);
        assert_eq!(PlyData::read(&path).unwrap(), cloud);
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("dense.ply")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn reads_float_vertices_quads_and_unknown_properties() {
        let p = std::env::temp_dir().join(format!("geometry-ply-quad-{}.ply", std::process::id()));
        std::fs::write(
            &p,
            "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty float intensity\nelement face 1\nproperty list uchar uint vertex_index\nend_header\n0 0 0 9\n1 0 0 9\n1 1 0 9\n0 1 0 9\n4 0 1 2 3\n",
        )
        .unwrap();
        let m = PlyData::read(&p).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
        assert!(m.normals.is_none() && m.colors.is_none());
    }

    /// A binary cloud as other tools write them: mixed scalar types, a property before the
    /// position, positions in `float` and `double`, and a face element after the vertices.
    fn foreign_binary(n: usize) -> (Vec<u8>, Vec<[f64; 3]>) {
        let mut b = format!("ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty uchar flag\nproperty float x\nproperty double y\nproperty float z\nproperty short extra\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n").into_bytes();
        let mut xyz = Vec::new();
        for i in 0..n {
            let p = [
                i as f32 as f64 * 0.5,
                -(i as f64) / 3.0,
                2.0 + i as f32 as f64,
            ];
            b.push(7);
            b.extend((p[0] as f32).to_le_bytes());
            b.extend(p[1].to_le_bytes());
            b.extend((p[2] as f32).to_le_bytes());
            b.extend((-3i16).to_le_bytes());
            b.extend([(i % 256) as u8, 1, 2]);
            xyz.push(p);
        }
        b.push(3);
        for v in [0i32, 1, 2] {
            b.extend(v.to_le_bytes());
        }
        (b, xyz)
    }

    #[test]
    fn reads_a_foreign_binary_cloud_across_blocks_and_its_positions_alone() {
        let p =
            std::env::temp_dir().join(format!("geometry-ply-foreign-{}.ply", std::process::id()));
        let n = BLOCK_RECORDS + 3;
        let (bytes, xyz) = foreign_binary(n);
        std::fs::write(&p, &bytes).unwrap();
        let m = PlyData::read(&p).unwrap();
        assert_eq!(m.vertices, xyz);
        assert_eq!(m.faces, vec![[0, 1, 2]]);
        assert_eq!(
            m.colors.as_ref().unwrap()[n - 1],
            [((n - 1) % 256) as u8, 1, 2]
        );
        assert!(m.normals.is_none());
        assert_eq!(PlyData::read_vertices(&p).unwrap(), xyz);
        // Cut inside the last vertex: an error naming the file and the element.
        std::fs::write(&p, &bytes[..bytes.len() - 20]).unwrap();
        for e in [
            PlyData::read(&p).unwrap_err(),
            PlyData::read_vertices(&p).unwrap_err(),
        ] {
            let msg = e.to_string();
            assert_eq!(msg.matches(&p.display().to_string()).count(), 1, "{msg}");
            assert!(
                msg.contains(&format!("declares {n} vertex records")),
                "{msg}"
            );
        }
        // A count no file could hold is the same error, not an allocation that aborts.
        let end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let header = String::from_utf8(bytes[..end].to_vec()).unwrap().replace(
            &format!("element vertex {n}\n"),
            "element vertex 999999999999999\n",
        );
        std::fs::write(&p, header).unwrap();
        let msg = PlyData::read_vertices(&p).unwrap_err().to_string();
        assert!(
            msg.contains("declares 999999999999999 vertex records"),
            "{msg}"
        );
        // The positions alone of an ASCII cloud, and of a binary file with faces first.
        std::fs::write(&p, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n1 2 3 4 5 6\n-1 -2 -3.5 0 0 0\n").unwrap();
        assert_eq!(
            PlyData::read_vertices(&p).unwrap(),
            vec![[1.0, 2.0, 3.0], [-1.0, -2.0, -3.5]]
        );
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nend_header\n".to_vec();
        b.push(3);
        for v in [0i32, 1, 2] {
            b.extend(v.to_le_bytes());
        }
        for k in 0..9 {
            b.extend((k as f64).to_le_bytes());
        }
        std::fs::write(&p, &b).unwrap();
        let xyz = vec![[0.0, 1.0, 2.0], [3.0, 4.0, 5.0], [6.0, 7.0, 8.0]];
        assert_eq!(PlyData::read_vertices(&p).unwrap(), xyz);
        let m = PlyData::read(&p).unwrap();
        assert_eq!((m.vertices, m.faces), (xyz, vec![[0, 1, 2]]));
        std::fs::remove_file(&p).unwrap();
    }

    #[test]
    fn rejects_big_endian_and_bad_indices() {
        let p = std::env::temp_dir().join(format!("geometry-ply-be-{}.ply", std::process::id()));
        std::fs::write(&p, "ply\nformat binary_big_endian 1.0\nend_header\n").unwrap();
        assert!(
            PlyData::read(&p)
                .unwrap_err()
                .to_string()
                .contains("not supported")
        );
        std::fs::write(&p, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 1 2\n").unwrap();
        assert!(
            PlyData::read(&p)
                .unwrap_err()
                .to_string()
                .contains("past the 1 vertices")
        );
    }
}
