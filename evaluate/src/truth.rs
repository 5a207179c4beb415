//! A dataset folder's ground truth, read as any user of the published dataset would read it.

use geometry::{DVec3, PlyData, Reconstruction};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A dataset that cannot be scored: the file and what is wrong with it.
#[derive(Debug)]
pub struct ScoreError(pub String);

impl std::fmt::Display for ScoreError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ScoreError {}

pub use dataset::{GcpObservation, GcpRole};

/// A GCP's true position (`gt/gcps.csv`) with its role in the survey (`gcp/gcps.csv`).
#[derive(Debug, Clone, PartialEq)]
pub struct GcpTruth {
    pub label: String,
    pub xyz: DVec3,
    pub role: GcpRole,
}

/// What a dataset knows to be true.
pub struct Truth {
    pub dir: PathBuf,
    /// Metres per pixel (manifest `gsd_m`).
    pub gsd_m: f64,
    /// `[x_min, y_min, x_max, y_max]` of the area of interest, where the scene has one.
    pub aoi_m: Option<[f64; 4]>,
    pub model: Reconstruction,
    pub mesh: PlyData,
    pub gcps: Vec<GcpTruth>,
    pub observations: Vec<GcpObservation>,
    /// Per image name: mesh faces seen through pixel centres, with pixel counts.
    pub visibility: BTreeMap<String, BTreeMap<u32, u32>>,
    /// Named face ranges of the mesh (`gt/objects.json`): name, first face, face count.
    pub objects: Vec<(String, u32, u32)>,
}

fn read(path: &Path) -> Result<String, ScoreError> {
    std::fs::read_to_string(path).map_err(|e| {
        ScoreError(format!(
            "cannot read {}: {e} (is this a dataset folder written by `bench render`?)",
            path.display()
        ))
    })
}

fn dataset_error(e: dataset::DatasetError) -> ScoreError {
    ScoreError(e.to_string())
}

impl Truth {
    /// Reads a dataset's truth; `verify` first checks what it reads against the manifest's
    /// sha256 (everything but `images/`).
    pub fn load_checked(dir: &Path, verify: bool) -> Result<Truth, ScoreError> {
        if verify {
            dataset::manifest::check(dir, dataset::manifest::Scope::Truth)
                .map_err(dataset_error)?;
        }
        Truth::load(dir)
    }

    pub fn load(dir: &Path) -> Result<Truth, ScoreError> {
        let manifest = dataset::Manifest::read(dir).map_err(dataset_error)?;
        let gsd_m = manifest.gsd_m;
        if !(gsd_m.is_finite() && gsd_m > 0.0) {
            return Err(ScoreError(format!(
                "{}: `gsd_m` is {gsd_m}; give the ground sampling distance in metres per pixel (> 0)",
                dir.join("manifest.json").display()
            )));
        }
        let aoi_m = manifest.aoi_m;
        let model = Reconstruction::read(&dir.join("gt")).map_err(|e| ScoreError(e.to_string()))?;
        let mesh_path = dir.join("gt/mesh.ply");
        // The reader's errors name the file.
        let mesh = PlyData::read(&mesh_path).map_err(|e| ScoreError(e.to_string()))?;
        if mesh.faces.is_empty() {
            return Err(ScoreError(format!(
                "{}: the mesh has no faces",
                mesh_path.display()
            )));
        }
        if let Some(i) = mesh
            .vertices
            .iter()
            .position(|v| !v.iter().all(|x| x.is_finite()))
        {
            return Err(ScoreError(format!(
                "{}: vertex {i} is not finite; the true surface must be a valid mesh",
                mesh_path.display()
            )));
        }
        let (gcps, observations) = read_gcps(dir, &model)?;
        let vis_path = dir.join("gt/visibility.json");
        let visibility = if vis_path.exists() {
            serde_json::from_str(&read(&vis_path)?)
                .map_err(|e| ScoreError(format!("{}: {e}", vis_path.display())))?
        } else {
            BTreeMap::new()
        };
        let obj_path = dir.join("gt/objects.json");
        let mut objects = Vec::new();
        if obj_path.exists() {
            let v: serde_json::Value = serde_json::from_str(&read(&obj_path)?)
                .map_err(|e| ScoreError(format!("{}: {e}", obj_path.display())))?;
            for o in v.as_array().into_iter().flatten() {
                if let (Some(n), Some(f), Some(c)) = (
                    o["name"].as_str(),
                    o["first_triangle"].as_u64(),
                    o["triangle_count"].as_u64(),
                ) {
                    objects.push((n.to_string(), f as u32, c as u32));
                }
            }
        }
        Ok(Truth {
            dir: dir.to_path_buf(),
            objects,
            gsd_m,
            aoi_m,
            model,
            mesh,
            gcps,
            observations,
            visibility,
        })
    }

    /// The z-depth map (m) of one image, `(width, height, values)`, from `gt/depth/NAME.npy`.
    pub fn depth(&self, image: &str) -> Result<(usize, usize, Vec<f32>), ScoreError> {
        let stem = image.rsplit_once('.').map_or(image, |(s, _)| s);
        let path = self.dir.join(format!("gt/depth/{stem}.npy"));
        let b = std::fs::read(&path)
            .map_err(|e| ScoreError(format!("cannot read {}: {e}", path.display())))?;
        read_npy_f32(&b)
            .ok_or_else(|| ScoreError(format!("{}: not a float32 .npy", path.display())))
    }

    /// The z-depth map of one image, opened to be read a pixel at a time.
    pub fn depth_map(&self, image: &str) -> Result<DepthMap, ScoreError> {
        let stem = image.rsplit_once('.').map_or(image, |(s, _)| s);
        DepthMap::open(self.dir.join(format!("gt/depth/{stem}.npy")))
    }

    /// Bounding box (min, max) of a named object's faces.
    pub fn object_bounds(&self, name: &str) -> Option<(DVec3, DVec3)> {
        let (_, first, count) = self.objects.iter().find(|o| o.0 == name)?;
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for f in &self.mesh.faces[*first as usize..(*first + *count) as usize] {
            for &i in f {
                let v = DVec3::from(self.mesh.vertices[i as usize]);
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        Some((lo, hi))
    }

    /// Is `p` inside the area of interest (always, when there is none)?
    pub fn in_aoi(&self, p: DVec3) -> bool {
        self.aoi_m
            .is_none_or(|a| p.x >= a[0] && p.y >= a[1] && p.x <= a[2] && p.y <= a[3])
    }
}

/// `(width, height, data offset)` of a little-endian float32 2-D `.npy` from its first bytes
/// (at least the header's).
fn npy_f32_header(b: &[u8]) -> Option<(usize, usize, usize)> {
    if b.len() < 10 || &b[..6] != b"\x93NUMPY" {
        return None;
    }
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = std::str::from_utf8(b.get(10..10 + hl)?).ok()?;
    if !header.contains("'<f4'") || header.contains("'fortran_order': True") {
        return None;
    }
    let shape = header.split("'shape': (").nth(1)?.split(')').next()?;
    let dims: Vec<usize> = shape
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().ok())
        .collect::<Option<_>>()?;
    let [h, w] = dims[..] else { return None };
    Some((w, h, 10 + hl))
}

/// `(width, height, data)` of a little-endian float32 2-D `.npy`.
pub fn read_npy_f32(b: &[u8]) -> Option<(usize, usize, Vec<f32>)> {
    let (w, h, start) = npy_f32_header(b)?;
    let data: Vec<f32> = b[start..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    (data.len() == w * h).then_some((w, h, data))
}

/// One image's true depth map (`gt/depth/NAME.npy`), read a pixel at a time: judging a
/// model's tracks looks up the few thousand pixels its observations fall on, where reading
/// every map whole holds 80 MB an image at 20 Mpx.
pub struct DepthMap {
    file: std::fs::File,
    path: PathBuf,
    pub width: usize,
    pub height: usize,
    data_start: u64,
}

impl DepthMap {
    fn open(path: PathBuf) -> Result<DepthMap, ScoreError> {
        use std::io::Read;
        let io = |e: std::io::Error| ScoreError(format!("cannot read {}: {e}", path.display()));
        let not_npy = || {
            ScoreError(format!(
                "{}: not a 2-D float32 .npy depth map; render the dataset again",
                path.display()
            ))
        };
        let mut file = std::fs::File::open(&path).map_err(io)?;
        let mut head = vec![0u8; 10];
        let read = |file: &mut std::fs::File, b: &mut [u8]| {
            file.read_exact(b).map_err(|e| match e.kind() {
                std::io::ErrorKind::UnexpectedEof => not_npy(),
                _ => io(e),
            })
        };
        read(&mut file, &mut head)?;
        let hl = u16::from_le_bytes([head[8], head[9]]) as usize;
        head.resize(10 + hl, 0);
        read(&mut file, &mut head[10..])?;
        let (width, height, start) = npy_f32_header(&head).ok_or_else(not_npy)?;
        let len = file.metadata().map_err(io)?.len();
        if len != (start + 4 * width * height) as u64 {
            return Err(ScoreError(format!(
                "{}: {len} bytes, not the {} of a {width} x {height} float32 map; render the dataset again",
                path.display(),
                start + 4 * width * height
            )));
        }
        Ok(DepthMap {
            file,
            path,
            width,
            height,
            data_start: start as u64,
        })
    }

    /// The depth (m) at pixel `(x, y)`, which must be inside the map.
    pub fn at(&mut self, x: usize, y: usize) -> Result<f32, ScoreError> {
        use std::io::{Read, Seek, SeekFrom};
        assert!(x < self.width && y < self.height, "pixel outside the map");
        let mut b = [0u8; 4];
        let offset = self.data_start + 4 * (y * self.width + x) as u64;
        self.file
            .seek(SeekFrom::Start(offset))
            .and_then(|_| self.file.read_exact(&mut b))
            .map_err(|e| ScoreError(format!("cannot read {}: {e}", self.path.display())))?;
        Ok(f32::from_le_bytes(b))
    }
}

/// The GCPs' true positions with their roles, and their image observations (checked against
/// the true images' sizes). The truth is `gt/gcps.csv`; a dataset that keeps it beside the
/// surveyed columns of `gcp/gcps.csv` (`x_m` with `surveyed_x_m`) is read as well; one with
/// surveyed coordinates only is scored against them, as a field survey is.
fn read_gcps(
    dir: &Path,
    model: &Reconstruction,
) -> Result<(Vec<GcpTruth>, Vec<GcpObservation>), ScoreError> {
    use dataset::csv::Table;
    use dataset::inputs::{LABEL, SURVEYED_X, X, Y, Z};
    let surveyed = dataset::inputs::read_gcps(dir).map_err(dataset_error)?;
    let gt_path = dir.join("gt/gcps.csv");
    let legacy_path = dir.join("gcp/gcps.csv");
    let truth_file = if gt_path.exists() {
        Some(
            Table::read(&gt_path, "label,x_m,y_m,z_m: the true GCP positions")
                .map_err(dataset_error)?,
        )
    } else if legacy_path.exists() {
        let t = Table::read(&legacy_path, "the GCPs").map_err(dataset_error)?;
        t.column(SURVEYED_X).is_some().then_some(t)
    } else {
        None
    };
    let mut true_xyz: BTreeMap<String, DVec3> = BTreeMap::new();
    if let Some(t) = &truth_file {
        let rows = || -> Result<Vec<(String, DVec3)>, dataset::DatasetError> {
            let (label, x, y, z) = (
                t.require(LABEL)?,
                t.require(X)?,
                t.require(Y)?,
                t.require(Z)?,
            );
            t.rows()
                .map(|r| {
                    let p = DVec3::new(r.finite(x)?, r.finite(y)?, r.finite(z)?);
                    Ok((r.text(label)?.to_string(), p))
                })
                .collect()
        };
        for (l, p) in rows().map_err(dataset_error)? {
            true_xyz.insert(l, p);
        }
    }
    let gcps = surveyed
        .iter()
        .map(|g| {
            let xyz = match &truth_file {
                None => Ok(g.xyz),
                Some(t) => true_xyz.get(&g.label).copied().ok_or_else(|| {
                    ScoreError(format!(
                        "{}: no true position for GCP `{}` of gcp/gcps.csv; add a row for it",
                        t.path.display(),
                        g.label
                    ))
                }),
            }?;
            Ok(GcpTruth {
                label: g.label.clone(),
                xyz,
                role: g.role,
            })
        })
        .collect::<Result<Vec<_>, ScoreError>>()?;
    let sizes: BTreeMap<String, (u64, u64)> = model
        .images
        .values()
        .filter_map(|im| {
            let c = model.cameras.get(&im.camera_id)?;
            Some((im.name.clone(), (c.width, c.height)))
        })
        .collect();
    let observations =
        dataset::inputs::read_observations(dir, &surveyed, &sizes).map_err(dataset_error)?;
    Ok((gcps, observations))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A float32 `.npy` as numpy writes it: the header padded to 64 bytes.
    fn npy(width: usize, height: usize, data: &[f32]) -> Vec<u8> {
        let mut header =
            format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({height}, {width}), }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((header.len() as u16).to_le_bytes());
        b.extend(header.as_bytes());
        b.extend(data.iter().flat_map(|v| v.to_le_bytes()));
        b
    }

    #[test]
    fn a_depth_map_read_a_pixel_at_a_time_is_the_whole_map() {
        let (w, h) = (7, 5);
        let data: Vec<f32> = (0..w * h)
            .map(|k| {
                if k == 11 {
                    f32::NAN
                } else {
                    10.0 + k as f32 * 0.25
                }
            })
            .collect();
        let bytes = npy(w, h, &data);
        let path = std::env::temp_dir().join(format!("evaluate-depth-{}.npy", std::process::id()));
        std::fs::write(&path, &bytes).unwrap();
        let (ww, hh, whole) = read_npy_f32(&bytes).unwrap();
        let mut map = DepthMap::open(path.clone()).unwrap();
        assert_eq!((map.width, map.height), (ww, hh));
        for y in (0..h).rev() {
            for x in 0..w {
                let v = map.at(x, y).unwrap();
                assert_eq!(v.to_bits(), whole[y * w + x].to_bits(), "({x}, {y})");
            }
        }
        // Cut short: one error naming the file, before any pixel is read.
        std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
        let msg = DepthMap::open(path.clone()).err().unwrap().to_string();
        assert!(
            msg.contains(&path.display().to_string()) && msg.contains("7 x 5"),
            "{msg}"
        );
        std::fs::remove_file(&path).unwrap();
    }
}
