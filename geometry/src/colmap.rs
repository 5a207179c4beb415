//! COLMAP's sparse model, `cameras`, `images` and `points3D`, in its text (`.txt`) and binary
//! (`.bin`) formats, as `colmap model_converter` reads and writes them.
//!
//! Both writers round-trip exactly: the binary format stores IEEE doubles, the text writer prints
//! each double in the shortest form that parses back to the same bits. Images are written in
//! id order, so the same model gives byte-identical files.

use crate::camera::{Camera, CameraId, CameraModel};
use crate::transform::Rigid3;
use glam::{DQuat, DVec2, DVec3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{self, BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct ImageId(pub u32);

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Point3DId(pub u64);

/// COLMAP's marker for "no 3-D point" (`kInvalidPoint3DId`, written as -1 in text).
const INVALID_POINT3D_ID: u64 = u64::MAX;

/// A keypoint of an image, in pixels (COLMAP convention), and the 3-D point it observes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point2D {
    pub xy: DVec2,
    pub point3d_id: Option<Point3DId>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub id: ImageId,
    pub camera_id: CameraId,
    pub name: String,
    pub cam_from_world: Rigid3,
    pub points2d: Vec<Point2D>,
}

/// One observation of a 3-D point: image and index into that image's `points2d`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackElement {
    pub image_id: ImageId,
    pub point2d_idx: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Point3D {
    pub xyz: DVec3,
    pub color: [u8; 3],
    /// Mean reprojection error in pixels (COLMAP's `ERROR`); -1 when unknown.
    pub error: f64,
    pub track: Vec<TrackElement>,
}

/// A COLMAP sparse model. Maps are ordered by id so iteration and output are deterministic.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reconstruction {
    pub cameras: BTreeMap<CameraId, Camera>,
    pub images: BTreeMap<ImageId, Image>,
    pub points3d: BTreeMap<Point3DId, Point3D>,
}

/// A model file that could not be read, with the file and (for text) the line.
#[derive(Debug)]
pub struct ModelError {
    pub path: PathBuf,
    pub line: Option<usize>,
    pub message: String,
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: {}", self.path.display(), l, self.message),
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}

impl std::error::Error for ModelError {}

fn err(path: &Path, line: Option<usize>, message: impl Into<String>) -> ModelError {
    ModelError {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

/// Which of COLMAP's two model formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelFormat {
    Text,
    Binary,
}

impl Reconstruction {
    /// Reads a model folder, binary if `cameras.bin` exists, else text.
    pub fn read(dir: &Path) -> Result<Self, ModelError> {
        let (rec, ext) = if dir.join("cameras.bin").exists() {
            (Self::read_binary(dir)?, "bin")
        } else if dir.join("cameras.txt").exists() {
            (Self::read_text(dir)?, "txt")
        } else {
            Err(err(
                dir,
                None,
                "not a COLMAP model folder: it has neither cameras.bin nor cameras.txt (point at the folder holding cameras/images/points3D)",
            ))?
        };
        rec.check_finite(dir, ext)?;
        Ok(rec)
    }

    /// Every pose, point and observation finite, every rotation a unit quaternion's: a model
    /// with NaN in it is a failed run, not a result to score.
    pub fn check_finite(&self, dir: &Path, ext: &str) -> Result<(), ModelError> {
        let fail = |file: &str, m: String| Err(err(&dir.join(format!("{file}.{ext}")), None, m));
        for im in self.images.values() {
            let p = &im.cam_from_world;
            let q = p.rotation;
            if !(q.is_finite() && p.translation.is_finite() && (q.length() - 1.0).abs() < 1e-3) {
                return fail(
                    "images",
                    format!(
                        "image {} ({}) has a non-finite or non-unit pose",
                        im.id.0, im.name
                    ),
                );
            }
            if im.points2d.iter().any(|x| !x.xy.is_finite()) {
                return fail(
                    "images",
                    format!("image {} ({}) has a non-finite 2-D point", im.id.0, im.name),
                );
            }
        }
        for (id, pt) in &self.points3d {
            if !pt.xyz.is_finite() || !pt.error.is_finite() {
                return fail("points3D", format!("point {} is not finite", id.0));
            }
        }
        Ok(())
    }

    pub fn write(&self, dir: &Path, format: ModelFormat) -> io::Result<()> {
        match format {
            ModelFormat::Text => self.write_text(dir),
            ModelFormat::Binary => self.write_binary(dir),
        }
    }

    /// Camera centres of all images in world coordinates, by image id.
    pub fn camera_centers(&self) -> BTreeMap<ImageId, DVec3> {
        self.images
            .iter()
            .map(|(id, im)| (*id, im.cam_from_world.camera_center()))
            .collect()
    }

    // ---------------------------------------------------------------- text

    pub fn read_text(dir: &Path) -> Result<Self, ModelError> {
        let mut rec = Reconstruction::default();
        for camera in read_cameras_text(&dir.join("cameras.txt"))? {
            rec.cameras.insert(camera.id, camera);
        }

        let path = dir.join("images.txt");
        let text = std::fs::read_to_string(&path).map_err(|e| err(&path, None, e.to_string()))?;
        let mut lines = text.lines().enumerate();
        while let Some((i, line)) = lines.next() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let line_no = i + 1;
            let t: Vec<&str> = line.split_whitespace().collect();
            if t.len() != 10 {
                return Err(err(
                    &path,
                    Some(line_no),
                    "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME",
                ));
            }
            let id = ImageId(parse(&path, line_no, t[0], "IMAGE_ID")?);
            let q: Vec<f64> = (1..5)
                .map(|k| parse(&path, line_no, t[k], "quaternion"))
                .collect::<Result<_, _>>()?;
            let tr: Vec<f64> = (5..8)
                .map(|k| parse(&path, line_no, t[k], "translation"))
                .collect::<Result<_, _>>()?;
            let camera_id = CameraId(parse(&path, line_no, t[8], "CAMERA_ID")?);
            // The POINTS2D line follows directly and may be empty.
            let points_line = lines.next().map(|(_, l)| l).unwrap_or("");
            let v: Vec<&str> = points_line.split_whitespace().collect();
            if v.len() % 3 != 0 {
                return Err(err(
                    &path,
                    Some(line_no + 1),
                    "POINTS2D must be triples X Y POINT3D_ID",
                ));
            }
            let mut points2d = Vec::with_capacity(v.len() / 3);
            for p in v.chunks(3) {
                let x: f64 = parse(&path, line_no + 1, p[0], "X")?;
                let y: f64 = parse(&path, line_no + 1, p[1], "Y")?;
                let pid: i64 = parse(&path, line_no + 1, p[2], "POINT3D_ID")?;
                points2d.push(Point2D {
                    xy: DVec2::new(x, y),
                    point3d_id: (pid >= 0).then_some(Point3DId(pid as u64)),
                });
            }
            rec.images.insert(
                id,
                Image {
                    id,
                    camera_id,
                    name: t[9].to_string(),
                    cam_from_world: Rigid3::new(
                        DQuat::from_xyzw(q[1], q[2], q[3], q[0]),
                        DVec3::new(tr[0], tr[1], tr[2]),
                    ),
                    points2d,
                },
            );
        }

        let path = dir.join("points3D.txt");
        for (line_no, line) in data_lines(&path)? {
            let t: Vec<&str> = line.split_whitespace().collect();
            if t.len() < 8 || (t.len() - 8) % 2 != 0 {
                return Err(err(
                    &path,
                    Some(line_no),
                    "expected POINT3D_ID X Y Z R G B ERROR TRACK[]",
                ));
            }
            let id = Point3DId(parse(&path, line_no, t[0], "POINT3D_ID")?);
            let xyz = DVec3::new(
                parse(&path, line_no, t[1], "X")?,
                parse(&path, line_no, t[2], "Y")?,
                parse(&path, line_no, t[3], "Z")?,
            );
            let color = [
                parse(&path, line_no, t[4], "R")?,
                parse(&path, line_no, t[5], "G")?,
                parse(&path, line_no, t[6], "B")?,
            ];
            let error = parse(&path, line_no, t[7], "ERROR")?;
            let track = t[8..]
                .chunks(2)
                .map(|c| {
                    Ok(TrackElement {
                        image_id: ImageId(parse(&path, line_no, c[0], "IMAGE_ID")?),
                        point2d_idx: parse(&path, line_no, c[1], "POINT2D_IDX")?,
                    })
                })
                .collect::<Result<Vec<_>, ModelError>>()?;
            rec.points3d.insert(
                id,
                Point3D {
                    xyz,
                    color,
                    error,
                    track,
                },
            );
        }
        Ok(rec)
    }

    pub fn write_text(&self, dir: &Path) -> io::Result<()> {
        std::fs::create_dir_all(dir)?;
        let mut s = String::new();
        s.push_str("# Camera list with one line of data per camera:\n");
        s.push_str("#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
        let _ = writeln!(s, "# Number of cameras: {}", self.cameras.len());
        for c in self.cameras.values() {
            let _ = write!(s, "{} {} {} {}", c.id.0, c.model.name(), c.width, c.height);
            for p in &c.params {
                let _ = write!(s, " {p:?}");
            }
            s.push('\n');
        }
        write_atomic(&dir.join("cameras.txt"), s.as_bytes())?;

        let mut s = String::new();
        s.push_str("# Image list with two lines of data per image:\n");
        s.push_str("#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n");
        s.push_str("#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
        let observations: usize = self.images.values().map(|i| i.points2d.len()).sum();
        let _ = writeln!(
            s,
            "# Number of images: {}, mean observations per image: {}",
            self.images.len(),
            if self.images.is_empty() {
                0.0
            } else {
                observations as f64 / self.images.len() as f64
            }
        );
        for im in self.images.values() {
            let q = im.cam_from_world.rotation;
            let t = im.cam_from_world.translation;
            let _ = writeln!(
                s,
                "{} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {} {}",
                im.id.0, q.w, q.x, q.y, q.z, t.x, t.y, t.z, im.camera_id.0, im.name
            );
            let mut first = true;
            for p in &im.points2d {
                if !first {
                    s.push(' ');
                }
                first = false;
                let pid = p.point3d_id.map_or(-1, |id| id.0 as i64);
                let _ = write!(s, "{:?} {:?} {}", p.xy.x, p.xy.y, pid);
            }
            s.push('\n');
        }
        write_atomic(&dir.join("images.txt"), s.as_bytes())?;

        let mut s = String::new();
        s.push_str("# 3D point list with one line of data per point:\n");
        s.push_str("#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n");
        let track_total: usize = self.points3d.values().map(|p| p.track.len()).sum();
        let _ = writeln!(
            s,
            "# Number of points: {}, mean track length: {}",
            self.points3d.len(),
            if self.points3d.is_empty() {
                0.0
            } else {
                track_total as f64 / self.points3d.len() as f64
            }
        );
        for (id, p) in &self.points3d {
            let _ = write!(
                s,
                "{} {:?} {:?} {:?} {} {} {} {:?}",
                id.0, p.xyz.x, p.xyz.y, p.xyz.z, p.color[0], p.color[1], p.color[2], p.error
            );
            for e in &p.track {
                let _ = write!(s, " {} {}", e.image_id.0, e.point2d_idx);
            }
            s.push('\n');
        }
        write_atomic(&dir.join("points3D.txt"), s.as_bytes())
    }

    // ---------------------------------------------------------------- binary

    pub fn read_binary(dir: &Path) -> Result<Self, ModelError> {
        let mut rec = Reconstruction::default();
        let path = dir.join("cameras.bin");
        let mut r = open(&path)?;
        let n = read_u64(&mut r).map_err(io_err(&path))?;
        for _ in 0..n {
            let id = CameraId(read_u32(&mut r).map_err(io_err(&path))?);
            let model_id = read_i32(&mut r).map_err(io_err(&path))?;
            let model = CameraModel::from_id(model_id).ok_or_else(|| {
                err(
                    &path,
                    None,
                    format!("camera {}: unsupported camera model id {model_id}", id.0),
                )
            })?;
            let width = read_u64(&mut r).map_err(io_err(&path))?;
            let height = read_u64(&mut r).map_err(io_err(&path))?;
            let params = (0..model.num_params())
                .map(|_| read_f64(&mut r))
                .collect::<io::Result<Vec<_>>>()
                .map_err(io_err(&path))?;
            rec.cameras.insert(
                id,
                Camera {
                    id,
                    model,
                    width,
                    height,
                    params,
                },
            );
        }

        let path = dir.join("images.bin");
        let mut r = open(&path)?;
        let n = read_u64(&mut r).map_err(io_err(&path))?;
        for _ in 0..n {
            let mut read_image = || -> io::Result<Image> {
                let id = ImageId(read_u32(&mut r)?);
                let (qw, qx, qy, qz) = (
                    read_f64(&mut r)?,
                    read_f64(&mut r)?,
                    read_f64(&mut r)?,
                    read_f64(&mut r)?,
                );
                let t = DVec3::new(read_f64(&mut r)?, read_f64(&mut r)?, read_f64(&mut r)?);
                let camera_id = CameraId(read_u32(&mut r)?);
                let mut name = Vec::new();
                loop {
                    let mut b = [0u8];
                    r.read_exact(&mut b)?;
                    if b[0] == 0 {
                        break;
                    }
                    name.push(b[0]);
                }
                let np = read_u64(&mut r)?;
                let mut points2d = Vec::with_capacity(np.min(1 << 20) as usize);
                for _ in 0..np {
                    let xy = DVec2::new(read_f64(&mut r)?, read_f64(&mut r)?);
                    let pid = read_u64(&mut r)?;
                    points2d.push(Point2D {
                        xy,
                        point3d_id: (pid != INVALID_POINT3D_ID).then_some(Point3DId(pid)),
                    });
                }
                Ok(Image {
                    id,
                    camera_id,
                    name: String::from_utf8_lossy(&name).into_owned(),
                    cam_from_world: Rigid3::new(DQuat::from_xyzw(qx, qy, qz, qw), t),
                    points2d,
                })
            };
            let im = read_image().map_err(io_err(&path))?;
            rec.images.insert(im.id, im);
        }

        let path = dir.join("points3D.bin");
        let mut r = open(&path)?;
        let n = read_u64(&mut r).map_err(io_err(&path))?;
        for _ in 0..n {
            let mut read_point = || -> io::Result<(Point3DId, Point3D)> {
                let id = Point3DId(read_u64(&mut r)?);
                let xyz = DVec3::new(read_f64(&mut r)?, read_f64(&mut r)?, read_f64(&mut r)?);
                let mut color = [0u8; 3];
                r.read_exact(&mut color)?;
                let error = read_f64(&mut r)?;
                let len = read_u64(&mut r)?;
                let mut track = Vec::with_capacity(len.min(1 << 16) as usize);
                for _ in 0..len {
                    track.push(TrackElement {
                        image_id: ImageId(read_u32(&mut r)?),
                        point2d_idx: read_u32(&mut r)?,
                    });
                }
                Ok((
                    id,
                    Point3D {
                        xyz,
                        color,
                        error,
                        track,
                    },
                ))
            };
            let (id, p) = read_point().map_err(io_err(&path))?;
            rec.points3d.insert(id, p);
        }
        Ok(rec)
    }

    pub fn write_binary(&self, dir: &Path) -> io::Result<()> {
        std::fs::create_dir_all(dir)?;
        let mut b = Vec::new();
        b.extend((self.cameras.len() as u64).to_le_bytes());
        for c in self.cameras.values() {
            b.extend(c.id.0.to_le_bytes());
            b.extend(c.model.id().to_le_bytes());
            b.extend(c.width.to_le_bytes());
            b.extend(c.height.to_le_bytes());
            for p in &c.params {
                b.extend(p.to_le_bytes());
            }
        }
        write_atomic(&dir.join("cameras.bin"), &b)?;

        let mut b = Vec::new();
        b.extend((self.images.len() as u64).to_le_bytes());
        for im in self.images.values() {
            b.extend(im.id.0.to_le_bytes());
            let q = im.cam_from_world.rotation;
            for v in [q.w, q.x, q.y, q.z] {
                b.extend(v.to_le_bytes());
            }
            let t = im.cam_from_world.translation;
            for v in [t.x, t.y, t.z] {
                b.extend(v.to_le_bytes());
            }
            b.extend(im.camera_id.0.to_le_bytes());
            b.extend(im.name.as_bytes());
            b.push(0);
            b.extend((im.points2d.len() as u64).to_le_bytes());
            for p in &im.points2d {
                b.extend(p.xy.x.to_le_bytes());
                b.extend(p.xy.y.to_le_bytes());
                b.extend(
                    p.point3d_id
                        .map_or(INVALID_POINT3D_ID, |id| id.0)
                        .to_le_bytes(),
                );
            }
        }
        write_atomic(&dir.join("images.bin"), &b)?;

        let mut b = Vec::new();
        b.extend((self.points3d.len() as u64).to_le_bytes());
        for (id, p) in &self.points3d {
            b.extend(id.0.to_le_bytes());
            for v in [p.xyz.x, p.xyz.y, p.xyz.z] {
                b.extend(v.to_le_bytes());
            }
            b.extend(p.color);
            b.extend(p.error.to_le_bytes());
            b.extend((p.track.len() as u64).to_le_bytes());
            for e in &p.track {
                b.extend(e.image_id.0.to_le_bytes());
                b.extend(e.point2d_idx.to_le_bytes());
            }
        }
        write_atomic(&dir.join("points3D.bin"), &b)
    }
}

/// Writes `bytes` to `path.tmp` and renames it over `path`, so a crash never leaves half a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    {
        let mut f = BufWriter::new(std::fs::File::create(&tmp)?);
        f.write_all(bytes)?;
        f.flush()?;
    }
    std::fs::rename(&tmp, path)
}

fn io_err(path: &Path) -> impl Fn(io::Error) -> ModelError + '_ {
    move |e| err(path, None, format!("truncated or unreadable: {e}"))
}

/// A COLMAP `cameras.txt` (the model's, or a dataset's nominal `priors/cameras.txt`), every
/// camera checked.
pub fn read_cameras_text(path: &Path) -> Result<Vec<Camera>, ModelError> {
    let mut cameras = Vec::new();
    for (line_no, line) in data_lines(path)? {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.len() < 4 {
            return Err(err(
                path,
                Some(line_no),
                "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]",
            ));
        }
        let id = CameraId(parse(path, line_no, t[0], "CAMERA_ID")?);
        let model = CameraModel::from_name(t[1]).ok_or_else(|| {
            err(path, Some(line_no), format!("unsupported camera model {:?}; supported: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV", t[1]))
        })?;
        let width = parse(path, line_no, t[2], "WIDTH")?;
        let height = parse(path, line_no, t[3], "HEIGHT")?;
        let params = t[4..]
            .iter()
            .map(|s| parse::<f64>(path, line_no, s, "PARAMS"))
            .collect::<Result<Vec<_>, _>>()?;
        let camera = Camera::new(id, model, width, height, params)
            .map_err(|m| err(path, Some(line_no), m))?;
        cameras.push(camera);
    }
    Ok(cameras)
}

fn open(path: &Path) -> Result<BufReader<std::fs::File>, ModelError> {
    std::fs::File::open(path)
        .map(BufReader::new)
        .map_err(|e| err(path, None, e.to_string()))
}

/// Non-comment, non-empty lines with 1-based line numbers.
fn data_lines(path: &Path) -> Result<Vec<(usize, String)>, ModelError> {
    let f = open(path)?;
    let mut out = Vec::new();
    for (i, line) in f.lines().enumerate() {
        let line = line.map_err(|e| err(path, Some(i + 1), e.to_string()))?;
        let t = line.trim();
        if !t.is_empty() && !t.starts_with('#') {
            out.push((i + 1, t.to_string()));
        }
    }
    Ok(out)
}

fn parse<T: std::str::FromStr>(
    path: &Path,
    line: usize,
    s: &str,
    what: &str,
) -> Result<T, ModelError> {
    let l = s.to_ascii_lowercase();
    if l.contains("nan") || l.contains("inf") {
        return Err(err(
            path,
            Some(line),
            format!("{what} is {s:?}, not a finite number"),
        ));
    }
    s.parse()
        .map_err(|_| err(path, Some(line), format!("cannot parse {what} from {s:?}")))
}

fn read_u32(r: &mut impl Read) -> io::Result<u32> {
    let mut b = [0u8; 4];
    r.read_exact(&mut b)?;
    Ok(u32::from_le_bytes(b))
}
fn read_i32(r: &mut impl Read) -> io::Result<i32> {
    let mut b = [0u8; 4];
    r.read_exact(&mut b)?;
    Ok(i32::from_le_bytes(b))
}
fn read_u64(r: &mut impl Read) -> io::Result<u64> {
    let mut b = [0u8; 8];
    r.read_exact(&mut b)?;
    Ok(u64::from_le_bytes(b))
}
fn read_f64(r: &mut impl Read) -> io::Result<f64> {
    let mut b = [0u8; 8];
    r.read_exact(&mut b)?;
    Ok(f64::from_le_bytes(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Reconstruction {
        let mut rec = Reconstruction::default();
        rec.cameras.insert(
            CameraId(1),
            Camera::new(
                CameraId(1),
                CameraModel::OpenCv,
                800,
                600,
                vec![612.5, 613.25, 400.1, 299.9, -0.11, 0.012, 1e-4, -3.3e-5],
            )
            .unwrap(),
        );
        rec.cameras.insert(
            CameraId(7),
            Camera::new(
                CameraId(7),
                CameraModel::SimplePinhole,
                100,
                50,
                vec![1.0 / 3.0, 50.0, 25.0],
            )
            .unwrap(),
        );
        for (i, cam) in [(3u32, 1u32), (1, 7)] {
            rec.images.insert(
                ImageId(i),
                Image {
                    id: ImageId(i),
                    camera_id: CameraId(cam),
                    name: format!("img_{i:04}.png"),
                    cam_from_world: Rigid3::new(
                        DQuat::from_euler(glam::EulerRot::ZYX, 0.1 * i as f64, 0.7, -0.3),
                        DVec3::new(0.1, -1e-17, 123456.789),
                    ),
                    points2d: if i == 3 {
                        vec![
                            Point2D {
                                xy: DVec2::new(0.5, 0.5),
                                point3d_id: Some(Point3DId(5)),
                            },
                            Point2D {
                                xy: DVec2::new(799.5, 1.0 / 7.0),
                                point3d_id: None,
                            },
                        ]
                    } else {
                        vec![]
                    },
                },
            );
        }
        rec.points3d.insert(
            Point3DId(5),
            Point3D {
                xyz: DVec3::new(1.0 / 3.0, -2.5e-8, 1e10),
                color: [255, 0, 17],
                error: 0.123,
                track: vec![TrackElement {
                    image_id: ImageId(3),
                    point2d_idx: 0,
                }],
            },
        );
        rec
    }

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("geometry-colmap-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn text_round_trip_is_exact() {
        let d = tmpdir("text");
        let rec = sample();
        rec.write_text(&d).unwrap();
        let back = Reconstruction::read(&d).unwrap();
        assert_eq!(back, rec);
        // Writing again gives the same bytes.
        let first = std::fs::read(d.join("images.txt")).unwrap();
        back.write_text(&d).unwrap();
        assert_eq!(std::fs::read(d.join("images.txt")).unwrap(), first);
    }

    #[test]
    fn binary_round_trip_is_exact() {
        let d = tmpdir("bin");
        let rec = sample();
        rec.write_binary(&d).unwrap();
        let back = Reconstruction::read(&d).unwrap();
        assert_eq!(back, rec);
        // Binary -> text -> binary gives identical files.
        let d2 = tmpdir("bin2");
        back.write_text(&d2).unwrap();
        Reconstruction::read_text(&d2)
            .unwrap()
            .write_binary(&d2)
            .unwrap();
        for f in ["cameras.bin", "images.bin", "points3D.bin"] {
            assert_eq!(
                std::fs::read(d.join(f)).unwrap(),
                std::fs::read(d2.join(f)).unwrap(),
                "{f}"
            );
        }
    }

    #[test]
    fn reads_colmap_written_text() {
        // As written by COLMAP 3.8 (empty POINTS2D line, -1 for untriangulated points).
        let d = tmpdir("colmap");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("cameras.txt"), "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n# Number of cameras: 1\n1 SIMPLE_RADIAL 3072 2304 2559.81 1536 1152 -0.0204997\n").unwrap();
        std::fs::write(d.join("images.txt"), "# Image list with two lines of data per image:\n# Number of images: 2\n1 0.851773 0.0165051 0.503764 -0.142941 -0.737434 1.02973 3.74354 1 P1180141.JPG\n2362.39 248.498 -1 1000.5 12.25 0\n2 1 0 0 0 0 0 0 1 P1180142.JPG\n\n").unwrap();
        std::fs::write(
            d.join("points3D.txt"),
            "# 3D point list\n0 0.1 0.2 0.3 10 20 30 0.5 1 1\n",
        )
        .unwrap();
        let rec = Reconstruction::read(&d).unwrap();
        assert_eq!(rec.images.len(), 2);
        let im = &rec.images[&ImageId(1)];
        assert_eq!(im.points2d.len(), 2);
        assert_eq!(im.points2d[0].point3d_id, None);
        assert_eq!(im.points2d[1].point3d_id, Some(Point3DId(0)));
        assert!(rec.images[&ImageId(2)].points2d.is_empty());
        assert_eq!(rec.points3d[&Point3DId(0)].track[0].point2d_idx, 1);
    }

    #[test]
    fn missing_folder_names_the_fix() {
        let e = Reconstruction::read(Path::new("/nonexistent/model")).unwrap_err();
        assert!(
            e.to_string()
                .contains("neither cameras.bin nor cameras.txt")
        );
    }

    #[test]
    fn bad_line_names_file_and_line() {
        let d = tmpdir("bad");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("cameras.txt"), "# c\n1 PINHOLE 10 10 5 5 5\n").unwrap();
        let e = Reconstruction::read(&d).unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(e.to_string().contains("PINHOLE takes 4 parameters"), "{e}");
    }
}
