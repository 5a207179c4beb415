//! What a method may read of a dataset, read once and checked: the images and their sizes,
//! the nominal camera, GNSS priors with their stated accuracy, the surveyed GCPs and their
//! image observations. Nothing here opens `gt/`.

use crate::DatasetError;
use crate::csv::{Column, Table};
use geometry::{Camera, CameraId, CameraModel, DVec2, DVec3};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The header names each column goes by (ours first, then what other tools write).
pub const IMAGE: &[&str] = &["image", "image_name", "filename", "file", "name"];
pub const LABEL: &[&str] = &[
    "label",
    "id",
    "gcp",
    "gcp_id",
    "gcp_label",
    "marker",
    "name",
];
pub const X: &[&str] = &["x_m", "x", "easting", "east"];
pub const Y: &[&str] = &["y_m", "y", "northing", "north"];
pub const Z: &[&str] = &["z_m", "z", "altitude", "height", "elevation"];
pub const SURVEYED_X: &[&str] = &["surveyed_x_m"];
pub const SURVEYED_Y: &[&str] = &["surveyed_y_m"];
pub const SURVEYED_Z: &[&str] = &["surveyed_z_m"];
pub const SIGMA_XY: &[&str] = &["sigma_xy_m", "accuracy_xy_m", "sigma_h_m"];
pub const SIGMA_Z: &[&str] = &["sigma_z_m", "accuracy_z_m", "sigma_v_m"];
pub const ROLE: &[&str] = &["role", "type"];
pub const U: &[&str] = &["u_px", "u", "x_px"];
pub const V: &[&str] = &["v_px", "v", "y_px"];

/// One image file with its size (read from its header).
#[derive(Debug, Clone, PartialEq)]
pub struct ImageFile {
    pub name: String,
    pub path: PathBuf,
    pub width: u64,
    pub height: u64,
}

/// A camera centre as a GNSS receiver reported it, with the accuracy it stated (one sigma, m).
#[derive(Debug, Clone, PartialEq)]
pub struct GnssPrior {
    pub image: String,
    pub xyz: DVec3,
    pub sigma_xy_m: Option<f64>,
    pub sigma_z_m: Option<f64>,
}

impl GnssPrior {
    /// The stated accuracy (horizontal, vertical per axis, m); one column serves both axes
    /// where the file gives only one.
    pub fn stated_sigma_m(&self) -> Option<[f64; 2]> {
        match (self.sigma_xy_m, self.sigma_z_m) {
            (Some(xy), Some(z)) => Some([xy, z]),
            (Some(s), None) | (None, Some(s)) => Some([s, s]),
            (None, None) => None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GcpRole {
    /// Used in the adjustment.
    Control,
    /// Held out: only for scoring.
    Check,
}

/// A GCP as surveyed (never its true position), with its role and stated accuracy.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyedGcp {
    pub label: String,
    pub xyz: DVec3,
    pub role: GcpRole,
    pub sigma_xy_m: Option<f64>,
    pub sigma_z_m: Option<f64>,
}

/// Where a GCP was clicked in an image (pixels, COLMAP's convention).
#[derive(Debug, Clone, PartialEq)]
pub struct GcpObservation {
    pub image: String,
    pub label: String,
    pub xy: DVec2,
}

/// Where the nominal camera came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraSource {
    /// `priors/cameras.txt`.
    Nominal,
    /// No `priors/cameras.txt`: COLMAP's guess, a focal length of 1.2 times the larger side.
    Guessed,
}

/// A dataset's inputs, checked against each other.
#[derive(Debug, Clone)]
pub struct Inputs {
    pub dir: PathBuf,
    /// In name order.
    pub images: Vec<ImageFile>,
    pub camera: Camera,
    pub camera_source: CameraSource,
    /// In file order; empty without `priors/gnss.csv`.
    pub gnss: Vec<GnssPrior>,
    pub gcps: Vec<SurveyedGcp>,
    pub observations: Vec<GcpObservation>,
}

impl Inputs {
    /// Reads and checks `images/`, `priors/` and `gcp/` of `dir`.
    pub fn read(dir: &Path) -> Result<Inputs, DatasetError> {
        let images = read_images(dir)?;
        let (camera, camera_source) = read_nominal_camera(dir, &images)?;
        let names: BTreeSet<&str> = images.iter().map(|i| i.name.as_str()).collect();
        let gnss = read_gnss(dir, &names)?;
        let gcps = read_gcps(dir)?;
        let sizes = images
            .iter()
            .map(|i| (i.name.clone(), (i.width, i.height)))
            .collect();
        let observations = read_observations(dir, &gcps, &sizes)?;
        Ok(Inputs {
            dir: dir.to_path_buf(),
            images,
            camera,
            camera_source,
            gnss,
            gcps,
            observations,
        })
    }

    pub fn image_names(&self) -> Vec<String> {
        self.images.iter().map(|i| i.name.clone()).collect()
    }
}

fn is_image(p: &Path) -> bool {
    p.extension().and_then(|x| x.to_str()).is_some_and(|x| {
        ["png", "jpg", "jpeg", "tif", "tiff"]
            .iter()
            .any(|e| x.eq_ignore_ascii_case(e))
    })
}

/// A PNG without its closing IEND chunk, or a JPEG without its end-of-image marker near the
/// end: a copy that stopped short (read from the file's last bytes, not decoded).
fn is_truncated(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    let len = f.metadata().map_or(0, |m| m.len());
    let tail_len = len.min(64);
    let mut tail = vec![0u8; tail_len as usize];
    if f.seek(SeekFrom::Start(len - tail_len)).is_err() || f.read_exact(&mut tail).is_err() {
        return true;
    }
    let ext = path
        .extension()
        .and_then(|x| x.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "png" => !tail.ends_with(&[0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xAE, 0x42, 0x60, 0x82]),
        "jpg" | "jpeg" => !tail.windows(2).any(|w| w == [0xFF, 0xD9]),
        _ => false,
    }
}

/// `images/`: every PNG, JPEG or TIFF in name order, with its size.
pub fn read_images(dir: &Path) -> Result<Vec<ImageFile>, DatasetError> {
    let folder = dir.join("images");
    let entries = std::fs::read_dir(&folder).map_err(|e| {
        DatasetError::unreadable(&folder, e, "a dataset keeps its photographs in images/")
    })?;
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && is_image(p))
        .collect();
    paths.sort();
    if paths.len() < 2 {
        return Err(DatasetError::new(
            &folder,
            format!(
                "{} image(s); a reconstruction needs at least two",
                paths.len()
            ),
            "put the photographs (PNG, JPEG or TIFF) in images/",
        ));
    }
    paths
        .into_iter()
        .map(|path| {
            let (width, height) = image::image_dimensions(&path).map_err(|e| {
                DatasetError::new(
                    &path,
                    format!("not a readable image: {e}"),
                    "replace or remove the file",
                )
            })?;
            if is_truncated(&path) {
                return Err(DatasetError::new(
                    &path,
                    "the file is cut short (no end-of-image marker)",
                    "copy it again from the camera or remove it",
                ));
            }
            Ok(ImageFile {
                name: path.file_name().unwrap().to_string_lossy().to_string(),
                path,
                width: width as u64,
                height: height as u64,
            })
        })
        .collect()
}

/// `priors/cameras.txt` (one COLMAP camera), or COLMAP's guess without it; every image must
/// have the camera's size.
pub fn read_nominal_camera(
    dir: &Path,
    images: &[ImageFile],
) -> Result<(Camera, CameraSource), DatasetError> {
    let path = dir.join("priors/cameras.txt");
    let (camera, source, from) = if path.exists() {
        let cameras = geometry::colmap::read_cameras_text(&path).map_err(|e| {
            DatasetError::new(
                &path,
                e.message.clone(),
                "write one line: 1 PINHOLE WIDTH HEIGHT FX FY CX CY (COLMAP's cameras.txt)",
            )
            .at_line(e.line.unwrap_or(1))
        })?;
        let [c] = &cameras[..] else {
            return Err(DatasetError::new(
                &path,
                format!("{} cameras; the nominal camera is one", cameras.len()),
                "keep the one camera that took every image",
            ));
        };
        (c.clone(), CameraSource::Nominal, path.display().to_string())
    } else {
        let (w, h) = (images[0].width, images[0].height);
        let f = 1.2 * w.max(h) as f64;
        let c = Camera::new(
            CameraId(1),
            CameraModel::Pinhole,
            w,
            h,
            vec![f, f, w as f64 / 2.0, h as f64 / 2.0],
        )
        .map_err(|e| DatasetError::new(&images[0].path, e, "check the image"))?;
        (
            c,
            CameraSource::Guessed,
            images[0].path.display().to_string(),
        )
    };
    let camera = Camera {
        id: CameraId(1),
        ..camera
    };
    if let Some(im) = images
        .iter()
        .find(|i| (i.width, i.height) != (camera.width, camera.height))
    {
        return Err(DatasetError::new(
            &im.path,
            format!(
                "{} x {} px, but {from} is {} x {} px",
                im.width, im.height, camera.width, camera.height
            ),
            "every image must come from the one camera: remove this image or resize it to the camera's size",
        ));
    }
    Ok((camera, source))
}

/// `priors/gnss.csv`, if there is one: one row per image of `images`, at most.
pub fn read_gnss(dir: &Path, images: &BTreeSet<&str>) -> Result<Vec<GnssPrior>, DatasetError> {
    let path = dir.join("priors/gnss.csv");
    if !path.exists() {
        return Ok(Vec::new());
    }
    let t = Table::read(
        &path,
        "image,x_m,y_m,z_m[,sigma_xy_m,sigma_z_m]: one camera centre per image",
    )?;
    let image = t.require(IMAGE)?;
    let xyz = [t.require(X)?, t.require(Y)?, t.require(Z)?];
    let (sxy, sz) = (t.column(SIGMA_XY), t.column(SIGMA_Z));
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for r in t.rows() {
        let name = r.text(image)?;
        if !images.contains(name) {
            return Err(r.error(
                image,
                format!("no image `{name}` in images/"),
                "remove the row or correct the name",
            ));
        }
        if !seen.insert(name.to_string()) {
            return Err(r.error(
                image,
                format!("a second row for `{name}`"),
                "keep one position per image",
            ));
        }
        out.push(GnssPrior {
            image: name.to_string(),
            xyz: point(&r, xyz)?,
            sigma_xy_m: r.accuracy(sxy)?,
            sigma_z_m: r.accuracy(sz)?,
        });
    }
    Ok(out)
}

fn point(r: &crate::csv::Row, c: [Column; 3]) -> Result<DVec3, DatasetError> {
    Ok(DVec3::new(
        r.finite(c[0])?,
        r.finite(c[1])?,
        r.finite(c[2])?,
    ))
}

/// `gcp/gcps.csv`, if there is one: surveyed coordinates (the `surveyed_*` columns where a
/// file also carries true ones), role (control when not given) and stated accuracy.
pub fn read_gcps(dir: &Path) -> Result<Vec<SurveyedGcp>, DatasetError> {
    let path = dir.join("gcp/gcps.csv");
    if !path.exists() {
        return Ok(Vec::new());
    }
    let t = Table::read(
        &path,
        "label,x_m,y_m,z_m,role[,sigma_xy_m,sigma_z_m]: one surveyed GCP per row",
    )?;
    let label = t.require(LABEL)?;
    let xyz = match t.column(SURVEYED_X) {
        Some(x) => [x, t.require(SURVEYED_Y)?, t.require(SURVEYED_Z)?],
        None => [t.require(X)?, t.require(Y)?, t.require(Z)?],
    };
    let role = t.column(ROLE);
    let (sxy, sz) = (t.column(SIGMA_XY), t.column(SIGMA_Z));
    let mut out: Vec<SurveyedGcp> = Vec::new();
    for r in t.rows() {
        let l = r.text(label)?;
        if out.iter().any(|g| g.label == l) {
            return Err(r.error(
                label,
                format!("a second GCP `{l}`"),
                "give every GCP its own label",
            ));
        }
        let role = match role.map(|c| r.text(c)).transpose()? {
            None => GcpRole::Control,
            Some(v) if v.eq_ignore_ascii_case("control") => GcpRole::Control,
            Some(v) if v.eq_ignore_ascii_case("check") => GcpRole::Check,
            Some(v) => {
                return Err(r.error(
                    role.unwrap(),
                    format!("role `{v}`"),
                    "write control (used in the adjustment) or check (held out)",
                ));
            }
        };
        out.push(SurveyedGcp {
            label: l.to_string(),
            xyz: point(&r, xyz)?,
            role,
            sigma_xy_m: r.accuracy(sxy)?,
            sigma_z_m: r.accuracy(sz)?,
        });
    }
    Ok(out)
}

/// `gcp/observations.csv`, if there is one: each of a known GCP in a known image (`sizes`:
/// width and height by image name), inside the image.
pub fn read_observations(
    dir: &Path,
    gcps: &[SurveyedGcp],
    sizes: &BTreeMap<String, (u64, u64)>,
) -> Result<Vec<GcpObservation>, DatasetError> {
    let path = dir.join("gcp/observations.csv");
    if !path.exists() {
        return Ok(Vec::new());
    }
    let t = Table::read(&path, "image,label,u_px,v_px: where each GCP was clicked")?;
    let (image, label) = (t.require(IMAGE)?, t.require(LABEL)?);
    let (u, v) = (t.require(U)?, t.require(V)?);
    let mut out = Vec::new();
    for r in t.rows() {
        let name = r.text(image)?;
        let Some(&(w, h)) = sizes.get(name) else {
            return Err(r.error(
                image,
                format!("no image `{name}` in the dataset"),
                "remove the row or correct the name",
            ));
        };
        let l = r.text(label)?;
        if !gcps.iter().any(|g| g.label == l) {
            return Err(r.error(
                label,
                format!("no GCP `{l}` in gcp/gcps.csv"),
                "add the GCP there or remove the row",
            ));
        }
        let xy = DVec2::new(r.finite(u)?, r.finite(v)?);
        if !(0.0..=w as f64).contains(&xy.x) || !(0.0..=h as f64).contains(&xy.y) {
            return Err(r.error(
                if (0.0..=w as f64).contains(&xy.x) { v } else { u },
                format!("({}, {}) is outside the {w} x {h} px image", xy.x, xy.y),
                "pixels run from (0, 0) at the top-left corner to (width, height); correct the click or remove the row",
            ));
        }
        out.push(GcpObservation {
            image: name.to_string(),
            label: l.to_string(),
            xy,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A folder with two 4 x 3 PNG images and the given files.
    fn folder(name: &str, files: &[(&str, &str)]) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("dataset-inputs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("images")).unwrap();
        for n in ["a.png", "b.png"] {
            image::GrayImage::new(4, 3)
                .save(dir.join("images").join(n))
                .unwrap();
        }
        for (rel, text) in files {
            let p = dir.join(rel);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, text).unwrap();
        }
        dir
    }

    const CAMERA: (&str, &str) = ("priors/cameras.txt", "1 PINHOLE 4 3 5 5 2 1.5\n");

    #[test]
    fn a_file_with_true_and_surveyed_columns_gives_the_surveyed_ones_only() {
        let dir = folder(
            "legacy",
            &[
                CAMERA,
                (
                    "gcp/gcps.csv",
                    "id,x_m,y_m,z_m,surveyed_x_m,surveyed_y_m,surveyed_z_m,role\nGCP01,1,2,3,1.5,2.5,3.5,control\n7,0,0,0,0.1,0.2,0.3,check\n",
                ),
                (
                    "gcp/observations.csv",
                    "image,gcp_id,u_px,v_px\na.png,GCP01,1,2\nb.png,7,4,3\n",
                ),
            ],
        );
        let inputs = Inputs::read(&dir).unwrap();
        assert_eq!(inputs.gcps[0].label, "GCP01");
        assert_eq!(inputs.gcps[0].xyz, DVec3::new(1.5, 2.5, 3.5));
        assert_eq!(inputs.gcps[1].role, GcpRole::Check);
        assert_eq!(inputs.observations.len(), 2);
        assert_eq!(inputs.camera_source, CameraSource::Nominal);
    }

    #[test]
    fn inconsistent_inputs_name_the_file_line_and_fix() {
        let cases: &[(&[(&str, &str)], &str)] = &[
            (
                &[CAMERA, ("priors/gnss.csv", "image,x_m,y_m\na.png,1,2\n")],
                "gnss.csv:1: no column `z_m`",
            ),
            (
                &[
                    CAMERA,
                    ("priors/gnss.csv", "image,x_m,y_m,z_m\nc.png,1,2,3\n"),
                ],
                "gnss.csv:2, column `image`: no image `c.png`",
            ),
            (
                &[
                    CAMERA,
                    ("priors/gnss.csv", "image,x_m,y_m,z_m\na.png,1,NaN,3\n"),
                ],
                "gnss.csv:2, column `y_m`: `NaN` is not a finite number",
            ),
            (
                &[
                    CAMERA,
                    (
                        "priors/gnss.csv",
                        "image,x_m,y_m,z_m,sigma_xy_m\na.png,1,2,3,-1\n",
                    ),
                ],
                "not a positive accuracy",
            ),
            (
                &[("priors/cameras.txt", "1 PINHOLE 5 3 5 5 2 1.5\n")],
                "a.png: 4 x 3 px, but",
            ),
            (
                &[("priors/cameras.txt", "1 FISHEYE 4 3 5 5 2 1.5\n")],
                "FISHEYE",
            ),
            (
                &[
                    CAMERA,
                    ("gcp/gcps.csv", "label,x_m,y_m,z_m,role\nG1,0,0,0,control\n"),
                    (
                        "gcp/observations.csv",
                        "image,label,u_px,v_px\na.png,G1,4.5,1\n",
                    ),
                ],
                "observations.csv:2, column `u_px`: (4.5, 1) is outside the 4 x 3 px image",
            ),
            (
                &[
                    CAMERA,
                    ("gcp/gcps.csv", "label,x_m,y_m,z_m,role\nG1,0,0,0,control\n"),
                    (
                        "gcp/observations.csv",
                        "image,label,u_px,v_px\na.png,G2,1,1\n",
                    ),
                ],
                "no GCP `G2`",
            ),
            (
                &[
                    CAMERA,
                    (
                        "gcp/gcps.csv",
                        "label,x_m,y_m,z_m,role\nG1,0,0,0,surveyed\n",
                    ),
                ],
                "role `surveyed`",
            ),
            (
                &[
                    CAMERA,
                    ("gcp/gcps.csv", "label,x_m,y_m,z_m\nG1,0,0,0\nG1,1,1,1\n"),
                ],
                "a second GCP `G1`",
            ),
        ];
        for (k, (files, want)) in cases.iter().enumerate() {
            let dir = folder(&format!("bad{k}"), files);
            let e = Inputs::read(&dir).unwrap_err().to_string();
            assert!(e.contains(want), "case {k}: {e}");
            assert!(e.contains("; "), "case {k} says no fix: {e}");
        }
    }

    #[test]
    fn without_a_nominal_camera_colmaps_guess_is_used() {
        let dir = folder("guess", &[]);
        let inputs = Inputs::read(&dir).unwrap();
        assert_eq!(inputs.camera_source, CameraSource::Guessed);
        assert_eq!(inputs.camera.focal(), (4.8, 4.8));
    }
}
