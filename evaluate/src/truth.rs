//! A dataset folder's ground truth, read as any user of the published dataset would read it.

use geometry::{DVec2, DVec3, PlyData, Reconstruction};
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GcpRole {
    Control,
    Check,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GcpTruth {
    pub id: u32,
    pub xyz: DVec3,
    pub role: GcpRole,
}

/// One GCP image observation: image name, GCP id, pixel position.
#[derive(Debug, Clone, PartialEq)]
pub struct GcpObservation {
    pub image: String,
    pub gcp: u32,
    pub xy: DVec2,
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

fn bad(path: &Path, line: usize, what: &str) -> ScoreError {
    ScoreError(format!("{}:{}: {what}", path.display(), line + 1))
}

impl Truth {
    pub fn load(dir: &Path) -> Result<Truth, ScoreError> {
        let manifest_path = dir.join("manifest.json");
        let manifest: serde_json::Value = serde_json::from_str(&read(&manifest_path)?)
            .map_err(|e| ScoreError(format!("{}: {e}", manifest_path.display())))?;
        let gsd_m = manifest["gsd_m"]
            .as_f64()
            .ok_or_else(|| ScoreError(format!("{}: no number `gsd_m`", manifest_path.display())))?;
        let aoi_m = manifest["aoi_m"].as_array().and_then(|a| {
            let v: Vec<f64> = a.iter().filter_map(|x| x.as_f64()).collect();
            (v.len() == 4).then(|| [v[0], v[1], v[2], v[3]])
        });
        let model = Reconstruction::read(&dir.join("gt")).map_err(|e| ScoreError(e.to_string()))?;
        let mesh_path = dir.join("gt/mesh.ply");
        let mesh = PlyData::read(&mesh_path)
            .map_err(|e| ScoreError(format!("cannot read {}: {e}", mesh_path.display())))?;
        if mesh.faces.is_empty() {
            return Err(ScoreError(format!(
                "{}: the mesh has no faces",
                mesh_path.display()
            )));
        }
        let mut gcps = Vec::new();
        let mut observations = Vec::new();
        let gcp_path = dir.join("gcp/gcps.csv");
        if gcp_path.exists() {
            for (i, line) in read(&gcp_path)?.lines().enumerate().skip(1) {
                let f: Vec<&str> = line.split(',').collect();
                if f.len() != 8 {
                    return Err(bad(&gcp_path, i, "expected 8 comma-separated fields"));
                }
                let num = |k: usize| -> Result<f64, ScoreError> {
                    f[k].parse().map_err(|_| bad(&gcp_path, i, "not a number"))
                };
                gcps.push(GcpTruth {
                    id: f[0].parse().map_err(|_| bad(&gcp_path, i, "bad GCP id"))?,
                    xyz: DVec3::new(num(1)?, num(2)?, num(3)?),
                    role: match f[7] {
                        "control" => GcpRole::Control,
                        "check" => GcpRole::Check,
                        _ => return Err(bad(&gcp_path, i, "role must be control or check")),
                    },
                });
            }
            let obs_path = dir.join("gcp/observations.csv");
            for (i, line) in read(&obs_path)?.lines().enumerate().skip(1) {
                let f: Vec<&str> = line.split(',').collect();
                if f.len() != 4 {
                    return Err(bad(&obs_path, i, "expected image,gcp_id,u_px,v_px"));
                }
                let num = |k: usize| -> Result<f64, ScoreError> {
                    f[k].parse().map_err(|_| bad(&obs_path, i, "not a number"))
                };
                observations.push(GcpObservation {
                    image: f[0].to_string(),
                    gcp: f[1].parse().map_err(|_| bad(&obs_path, i, "bad GCP id"))?,
                    xy: DVec2::new(num(2)?, num(3)?),
                });
            }
        }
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

/// `(width, height, data)` of a little-endian float32 2-D `.npy`.
pub fn read_npy_f32(b: &[u8]) -> Option<(usize, usize, Vec<f32>)> {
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
    let data: Vec<f32> = b[10 + hl..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    (data.len() == w * h).then_some((w, h, data))
}
