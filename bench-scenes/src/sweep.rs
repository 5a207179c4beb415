//! One-factor variants of a scene preset, for stability sweeps (`bench sweep`).
//!
//! A variant is the resolved preset with one factor set to a value, validated like any scene
//! definition, under the preset name `PRESET+FACTOR=VALUE` (recorded in the dataset's
//! manifest). Its content hash differs from the preset's, so its datasets are cached apart.

use crate::def::{FlightDef, SceneError, SceneFile};

/// The factors, what each sets, and the unit of its values.
pub const FACTORS: &[(&str, &str)] = &[
    (
        "noise",
        "Gaussian image noise sigma on the [0, 1] scale (degradations.noise_variance = sigma^2)",
    ),
    (
        "blur",
        "Gaussian blur sigma in pixels (degradations.blur_sigma_px)",
    ),
    (
        "contrast",
        "texture contrast: every texture's contrast multiplied by the value (1 = the scene's)",
    ),
    (
        "overlap",
        "forward overlap and sidelap of a grid flight, as a fraction (flight.forward_overlap, flight.sidelap)",
    ),
    (
        "images",
        "image count of an orbit (spread over its rings in proportion) or room flight; grid flights: use overlap",
    ),
    (
        "gcps",
        "GCP count (gcps.count); check points are the scene's check ids that remain, at least one GCP stays control",
    ),
    (
        "pose-noise",
        "pose noise sigma in metres per axis (pose_noise.position_sigma_m)",
    ),
    ("gnss", "GNSS receiver noise sigma in metres (gnss.sigma_m)"),
];

/// `preset` of `file` with `factor` set to `value`: a scene file holding that one preset.
pub fn variant(
    file: &SceneFile,
    preset: &str,
    factor: &str,
    value: f64,
) -> Result<SceneFile, SceneError> {
    let err = |message: String| SceneError {
        file: file.file.clone(),
        message,
    };
    let mut def = file.preset(preset)?.clone();
    if !value.is_finite() {
        return Err(err(format!(
            "sweep value {value} for {factor} is not a number"
        )));
    }
    match factor {
        "noise" => def.degradations.noise_variance = value * value,
        "blur" => def.degradations.blur_sigma_px = value,
        "contrast" => {
            for t in def.textures.values_mut() {
                t.contrast *= value;
            }
        }
        "overlap" => match &mut def.flight {
            FlightDef::Grid {
                forward_overlap,
                sidelap,
                ..
            } => {
                *forward_overlap = value;
                *sidelap = value;
            }
            _ => {
                return Err(err(format!(
                    "scene `{}` does not fly a grid; overlap applies to grid flights (try images)",
                    def.id
                )));
            }
        },
        "images" => {
            let n = value.round();
            if n < 1.0 || (n - value).abs() > 1e-9 {
                return Err(err(format!(
                    "images must be a whole number >= 1, got {value}"
                )));
            }
            let n = n as u32;
            match &mut def.flight {
                FlightDef::Orbit { rings, .. } => {
                    let total: u32 = rings.iter().map(|r| r.count).sum();
                    let mut left = n;
                    let k = rings.len();
                    for (i, r) in rings.iter_mut().enumerate() {
                        let share = if i + 1 == k {
                            left
                        } else {
                            ((r.count as f64 * n as f64 / total as f64).round() as u32).min(left)
                        };
                        r.count = share.max(1);
                        left = left.saturating_sub(share);
                    }
                }
                FlightDef::Room { count, .. } => *count = n,
                _ => {
                    return Err(err(format!(
                        "scene `{}` flies a grid, whose image count follows from its overlap: sweep overlap instead",
                        def.id
                    )));
                }
            }
        }
        "gcps" => {
            let n = value.round();
            if n < 1.0 || (n - value).abs() > 1e-9 {
                return Err(err(format!(
                    "gcps must be a whole number >= 1, got {value}"
                )));
            }
            let Some(g) = def.gcps.as_mut() else {
                return Err(err(format!("scene `{}` has no GCPs", def.id)));
            };
            g.count = n as u32;
            g.check.retain(|&id| id <= g.count);
            if g.check.len() as u32 >= g.count {
                // Keep at least one control point.
                g.check.truncate(g.count as usize - 1);
            }
        }
        "pose-noise" => def.pose_noise.position_sigma_m = value,
        "gnss" => match def.gnss.as_mut() {
            Some(g) => g.sigma_m = value,
            None => {
                return Err(err(format!("scene `{}` has no GNSS priors", def.id)));
            }
        },
        _ => {
            return Err(err(format!(
                "unknown sweep factor `{factor}`; the factors are: {}",
                FACTORS.iter().map(|f| f.0).collect::<Vec<_>>().join(", ")
            )));
        }
    }
    let problems = def.problems();
    if !problems.is_empty() {
        return Err(err(format!(
            "{factor} = {value} makes an invalid scene: {}",
            problems.join("; ")
        )));
    }
    let mut out = file.clone();
    out.presets.clear();
    out.presets.insert(variant_name(preset, factor, value), def);
    Ok(out)
}

/// `PRESET+FACTOR=VALUE`.
pub fn variant_name(preset: &str, factor: &str, value: f64) -> String {
    format!("{preset}+{factor}={value}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog;

    #[test]
    fn variants_change_one_thing_and_hash_apart() {
        let f = catalog::find("uas-seed").unwrap();
        let base = f.preset("ci").unwrap();
        let v = variant(&f, "ci", "noise", 0.1).unwrap();
        let d = v.preset("ci+noise=0.1").unwrap();
        assert!((d.degradations.noise_variance - 0.01).abs() < 1e-15);
        assert_ne!(d.preset_hash(), base.preset_hash());
        let mut back = d.clone();
        back.degradations.noise_variance = base.degradations.noise_variance;
        assert_eq!(back.preset_hash(), base.preset_hash());

        let g = variant(&f, "ci", "gcps", 3.0).unwrap();
        let g = g.presets.values().next().unwrap().gcps.clone().unwrap();
        assert_eq!(g.count, 3);
        assert_eq!(g.check, vec![2]);

        let o = catalog::find("facade-orbit").unwrap();
        let v = variant(&o, "ci", "images", 12.0).unwrap();
        match &v.presets.values().next().unwrap().flight {
            FlightDef::Orbit { rings, .. } => {
                assert_eq!(rings.iter().map(|r| r.count).sum::<u32>(), 12)
            }
            _ => panic!("facade-orbit orbits"),
        }
    }

    #[test]
    fn bad_variants_say_why() {
        let f = catalog::find("uas-seed").unwrap();
        let e = variant(&f, "ci", "wind", 1.0).unwrap_err().to_string();
        assert!(
            e.contains("unknown sweep factor `wind`") && e.contains("pose-noise"),
            "{e}"
        );
        let e = variant(&f, "ci", "images", 10.0).unwrap_err().to_string();
        assert!(e.contains("sweep overlap instead"), "{e}");
        let e = variant(&f, "ci", "overlap", 1.5).unwrap_err().to_string();
        assert!(e.contains("invalid scene") && e.contains("overlap"), "{e}");
    }
}
