//! One-factor variants of a scene preset, for stability sweeps (`bench sweep`).
//!
//! A variant is the resolved preset with one factor set to a value, validated like any scene
//! definition, under the preset name `PRESET+FACTOR=VALUE` (recorded in the dataset's
//! manifest). Its content hash differs from the preset's, so its datasets are cached apart.

use crate::def::{FlightDef, GcpDef, SceneError, SceneFile};
use std::fmt;

/// A factor a sweep varies: what it sets, and the values it takes.
#[derive(Debug)]
pub struct Factor {
    pub name: &'static str,
    pub description: &'static str,
    pub allowed: Allowed,
    /// A factor that makes methods fail (the stability suite sweeps each); the others change
    /// the problem's size only, for cost curves (`bench scaling`).
    pub stability: bool,
}

/// The values a factor takes: those the scene schema accepts for the key it sets, less those at
/// which no method can reconstruct by construction (no texture, no overlap, one image), which
/// say nothing about a method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Allowed {
    /// `lo <= value <= hi`.
    Closed(f64, f64),
    /// `lo < value <= hi`.
    AboveUpTo(f64, f64),
    /// Whole numbers `lo..=hi`.
    Whole(u32, u32),
}

impl Allowed {
    pub fn admits(self, value: f64) -> bool {
        match self {
            Allowed::Closed(lo, hi) => value >= lo && value <= hi,
            Allowed::AboveUpTo(lo, hi) => value > lo && value <= hi,
            Allowed::Whole(lo, hi) => {
                value.fract() == 0.0 && value >= lo as f64 && value <= hi as f64
            }
        }
    }
}

impl fmt::Display for Allowed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Allowed::Closed(lo, hi) => write!(f, "[{lo}, {hi}]"),
            Allowed::AboveUpTo(lo, hi) => write!(f, "({lo}, {hi}]"),
            Allowed::Whole(lo, hi) => write!(f, "whole numbers {lo}..={hi}"),
        }
    }
}

/// The factors, in the order `bench sweep --help` lists them.
pub const FACTORS: &[Factor] = &[
    Factor {
        name: "noise",
        description: "Gaussian image noise sigma on the [0, 1] scale (degradations.noise_variance = sigma^2)",
        // The schema's noise variance is at most 0.25.
        allowed: Allowed::Closed(0.0, 0.5),
        stability: true,
    },
    Factor {
        name: "blur",
        description: "Gaussian blur sigma in pixels (degradations.blur_sigma_px)",
        allowed: Allowed::Closed(0.0, 20.0),
        stability: true,
    },
    Factor {
        name: "contrast",
        description: "texture contrast: every texture's contrast multiplied by the value (1 = the scene's)",
        // A texture's contrast is at most 4; zero erases every texture, a negative value inverts it.
        allowed: Allowed::AboveUpTo(0.0, 4.0),
        stability: true,
    },
    Factor {
        name: "overlap",
        description: "forward overlap and sidelap of a grid flight, as a fraction (flight.forward_overlap, flight.sidelap)",
        // Without overlap no two images see the same ground; the schema stops at 0.95.
        allowed: Allowed::AboveUpTo(0.0, 0.95),
        stability: true,
    },
    Factor {
        name: "images",
        description: "image count of an orbit (spread over its rings in proportion) or room flight; grid flights: use overlap",
        // Two images are the fewest that can be matched.
        allowed: Allowed::Whole(2, 10000),
        stability: true,
    },
    Factor {
        name: "aoi",
        description: "side of a grid flight's area of interest in metres (flight.aoi_size_m, aspect kept): the image count at the scene's GSD and overlap, for cost curves; the terrain grows to keep its margin, with its hills, texels and texture tiles the same size in metres",
        // The schema's textures stop at 16384 texels, which bounds the terrain a texture covers.
        allowed: Allowed::AboveUpTo(0.0, 10000.0),
        stability: false,
    },
    Factor {
        name: "scale",
        description: "image pixels per side as a fraction of the sensor's (camera.scale), the flight and textures unchanged: pixels per image at the same image count, for cost curves",
        allowed: Allowed::AboveUpTo(0.0, 1.0),
        stability: false,
    },
    Factor {
        name: "gcps",
        description: "GCP count (gcps.count); check points are the scene's check ids that remain, at least one GCP stays control",
        allowed: Allowed::Whole(1, 100),
        stability: true,
    },
    Factor {
        name: "control",
        description: "control GCP count among a layout of that many plus 30 check points (ASPRS 2023 asks for at least 30), the control ones spread over the block by farthest-point order from a corner",
        allowed: Allowed::Whole(0, 70),
        stability: true,
    },
    Factor {
        name: "pose-noise",
        description: "pose noise sigma in metres per axis (pose_noise.position_sigma_m)",
        allowed: Allowed::Closed(0.0, 100.0),
        stability: true,
    },
    Factor {
        name: "gnss",
        description: "GNSS receiver noise sigma in metres (gnss.sigma_m)",
        allowed: Allowed::Closed(0.0, 100.0),
        stability: true,
    },
    Factor {
        name: "tilt",
        description: "camera tilt off nadir in degrees, forward along each line of a grid flight, so neighbouring lines converge (flight.gimbal_pitch_deg); James and Robson 2014: a few degrees remove the dome a nadir block self-calibrates into",
        // The schema's gimbal pitch is at most 60 degrees.
        allowed: Allowed::Closed(0.0, 60.0),
        stability: true,
    },
];

/// The factor named `factor`, with `value` checked against its range: the checks that need no
/// scene, so a sweep can make them before it renders anything.
pub fn check_value(factor: &str, value: f64) -> Result<&'static Factor, String> {
    let Some(f) = FACTORS.iter().find(|f| f.name == factor) else {
        return Err(format!(
            "unknown sweep factor `{factor}`; the factors are: {}",
            FACTORS
                .iter()
                .map(|f| f.name)
                .collect::<Vec<_>>()
                .join(", ")
        ));
    };
    if !value.is_finite() {
        return Err(format!(
            "sweep factor `{factor}`: {value} is out of range; allowed {} ({value} is not a number)",
            f.allowed
        ));
    }
    if !f.allowed.admits(value) {
        return Err(format!(
            "sweep factor `{factor}`: {value} is out of range; allowed {}",
            f.allowed
        ));
    }
    Ok(f)
}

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
    check_value(factor, value).map_err(err)?;
    let mut def = file.preset(preset)?.clone();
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
            let n = value as u32;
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
                    // Each ring keeps an image, so the rings may hold more than asked for: refuse
                    // rather than render a count other than the variant's name says.
                    let made: u32 = rings.iter().map(|r| r.count).sum();
                    if made != n {
                        return Err(err(format!(
                            "images = {n} cannot be spread over the {k} rings of scene `{}` (each keeps at least one image): it would make {made}",
                            def.id
                        )));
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
        "aoi" => scale_area(&mut def, value).map_err(err)?,
        "scale" => def.camera.scale = value,
        "gcps" => {
            let n = value as u32;
            let Some(g) = def.gcps.as_mut() else {
                return Err(err(format!("scene `{}` has no GCPs", def.id)));
            };
            g.count = n;
            g.check.retain(|&id| id <= g.count);
            if g.check.len() as u32 >= g.count {
                // Keep at least one control point.
                g.check.truncate(g.count as usize - 1);
            }
        }
        "control" => {
            let FlightDef::Grid {
                aoi_center_m,
                aoi_size_m,
                ..
            } = &def.flight
            else {
                return Err(err(format!(
                    "scene `{}` does not fly a grid; control applies to grid flights, whose GCPs cover the block",
                    def.id
                )));
            };
            let Some(g) = def.gcps.as_mut() else {
                return Err(err(format!("scene `{}` has no GCPs", def.id)));
            };
            g.count = value as u32 + CHECK_POINTS;
            let control = spread_control(g, *aoi_center_m, *aoi_size_m, value as usize);
            g.check = (1..=g.count).filter(|id| !control.contains(id)).collect();
        }
        "pose-noise" => def.pose_noise.position_sigma_m = value,
        "gnss" => match def.gnss.as_mut() {
            Some(g) => g.sigma_m = value,
            None => {
                return Err(err(format!("scene `{}` has no GNSS priors", def.id)));
            }
        },
        "tilt" => match &mut def.flight {
            FlightDef::Grid {
                gimbal_pitch_deg, ..
            } => *gimbal_pitch_deg = value,
            _ => {
                return Err(err(format!(
                    "scene `{}` does not fly a grid; tilt applies to grid flights",
                    def.id
                )));
            }
        },
        _ => unreachable!("check_value admits only the FACTORS"),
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

/// Sets a grid flight's AOI to `side_m` across (its aspect kept) and grows the terrain, if the
/// new AOI needs more, by the factor that keeps the scene's margin around it. The terrain's
/// textures grow with it at the same size per metre: a tiled (seamless) layer by its tiling, a
/// layer spanning the terrain by its texels and base cycles. Hills are in metres already.
fn scale_area(def: &mut crate::def::SceneDef, side_m: f64) -> Result<(), String> {
    use crate::def::TextureKind;
    let FlightDef::Grid { aoi_size_m, .. } = &mut def.flight else {
        return Err(format!(
            "scene `{}` does not fly a grid; aoi applies to grid flights (try images)",
            def.id
        ));
    };
    let old = *aoi_size_m;
    *aoi_size_m = [side_m, side_m * old[1] / old[0]];
    let new = *aoi_size_m;
    let Some(t) = def.terrain.as_mut() else {
        return Ok(());
    };
    let needed = (0..2)
        .map(|k| (t.size_m[k] - old[k] + new[k]) / t.size_m[k])
        .fold(1.0f64, f64::max);
    if needed <= 1.0 {
        return Ok(());
    }
    // Whole grid cells: the terrain's cells stay grid_m wide.
    let size_m = t.size_m.map(|v| (v * needed / t.grid_m).ceil() * t.grid_m);
    let scale = size_m[0] / t.size_m[0];
    t.size_m = size_m;
    let mut elsewhere: Vec<&crate::def::SurfaceDef> =
        def.boxes.iter().map(|b| &b.surface).collect();
    elsewhere.extend(def.buildings.iter().map(|b| &b.roof));
    elsewhere.extend(def.roads.iter().map(|r| &r.surface));
    if let Some(o) = &def.object {
        elsewhere.extend([&o.surface, &o.plate]);
    }
    let shared: Vec<String> = elsewhere
        .iter()
        .flat_map(|s| s.layers.iter().map(|l| l.texture.clone()))
        .collect();
    let mut resized: Vec<String> = Vec::new();
    for layer in &mut t.surface.layers {
        let used_elsewhere = shared.contains(&layer.texture);
        let tex = def
            .textures
            .get_mut(&layer.texture)
            .ok_or_else(|| format!("terrain texture `{}` is not defined", layer.texture))?;
        match tex.kind {
            TextureKind::Grass | TextureKind::Rock => layer.tiling *= scale,
            // A texture under two layers grows once.
            _ if resized.contains(&layer.texture) => {}
            kind => {
                resized.push(layer.texture.clone());
                if used_elsewhere {
                    return Err(format!(
                        "terrain texture `{}` is also on another surface; aoi would stretch it there",
                        layer.texture
                    ));
                }
                let Some(base) = tex
                    .base_cycles
                    .or(crate::textures::default_base_cycles(kind))
                else {
                    return Err(format!(
                        "terrain texture `{}` ({kind:?}) has no scale aoi can keep",
                        layer.texture
                    ));
                };
                tex.base_cycles = Some(base * scale);
                tex.texels = (tex.texels as f64 * scale).round() as u32;
                tex.texels_v = tex.texels_v.map(|v| (v as f64 * scale).round() as u32);
            }
        }
    }
    Ok(())
}

/// The check points of a `control` variant: ASPRS 2023's minimum for an accuracy statement.
pub const CHECK_POINTS: u32 = 30;

/// The ids (1-based) of `n` control GCPs of `g`'s layout, each the farthest from those already
/// chosen (ties to the lower id), starting with the one nearest the AOI's lower-left corner:
/// control spread over the block, as a surveyor would place it.
fn spread_control(g: &GcpDef, aoi_center_m: [f64; 2], aoi_size_m: [f64; 2], n: usize) -> Vec<u32> {
    let at = crate::world::gcp_layout(g, aoi_center_m, aoi_size_m);
    let corner = glam::DVec2::from(aoi_center_m) - glam::DVec2::from(aoi_size_m) * 0.5;
    let mut nearest: Vec<f64> = at.iter().map(|p| -p.distance(corner)).collect();
    let mut chosen = Vec::with_capacity(n);
    for _ in 0..n.min(at.len()) {
        let (k, _) = nearest
            .iter()
            .enumerate()
            .filter(|(k, _)| !chosen.contains(&(*k as u32 + 1)))
            .fold((usize::MAX, f64::NEG_INFINITY), |best, (k, &d)| {
                if d > best.1 { (k, d) } else { best }
            });
        chosen.push(k as u32 + 1);
        for (j, p) in at.iter().enumerate() {
            nearest[j] = if chosen.len() == 1 {
                p.distance(at[k])
            } else {
                nearest[j].min(p.distance(at[k]))
            };
        }
    }
    chosen
}

/// The scene file holding preset `name` of `file`: `file` itself, or for a sweep's
/// `BASE+FACTOR=VALUE` the one-factor variant of BASE.
pub fn resolve_preset(file: &SceneFile, name: &str) -> Result<SceneFile, SceneError> {
    let Some((base, change)) = name.split_once('+') else {
        return Ok(file.clone());
    };
    let err = |message: String| SceneError {
        file: file.file.clone(),
        message,
    };
    let (factor, value) = change
        .split_once('=')
        .ok_or_else(|| err(format!("preset `{name}`: write BASE+FACTOR=VALUE")))?;
    let value: f64 = value
        .parse()
        .map_err(|_| err(format!("preset `{name}`: `{value}` is not a number")))?;
    variant(file, base, factor, value)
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

        let c = variant(&f, "ci", "control", 4.0).unwrap();
        let d = c.presets.values().next().unwrap();
        let g = d.gcps.clone().unwrap();
        assert_eq!((g.count, g.check.len()), (34, 30));
        let control: Vec<u32> = (1..=34).filter(|id| !g.check.contains(id)).collect();
        let FlightDef::Grid {
            aoi_center_m,
            aoi_size_m,
            ..
        } = d.flight
        else {
            panic!("uas-seed flies a grid")
        };
        let at = crate::world::gcp_layout(&g, aoi_center_m, aoi_size_m);
        // Spread: no two control points closer than a third of the block.
        for a in &control {
            for b in &control {
                let d = at[*a as usize - 1].distance(at[*b as usize - 1]);
                assert!(
                    a == b || d > aoi_size_m[0] / 3.0,
                    "{control:?}: {a} and {b} {d} m apart"
                );
            }
        }
        let none = variant(&f, "ci", "control", 0.0).unwrap();
        let g = none.presets.values().next().unwrap().gcps.clone().unwrap();
        assert_eq!((g.count, g.check.len()), (30, 30));

        let t = variant(&f, "ci", "tilt", 10.0).unwrap();
        match &t.presets.values().next().unwrap().flight {
            FlightDef::Grid {
                gimbal_pitch_deg, ..
            } => assert_eq!(*gimbal_pitch_deg, 10.0),
            _ => panic!("uas-seed flies a grid"),
        }

        let o = catalog::find("facade-orbit").unwrap();
        let e = variant(&o, "ci", "tilt", 10.0).unwrap_err().to_string();
        assert!(e.contains("tilt applies to grid flights"), "{e}");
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
        // A value the factor admits can still break a scene's own limits: a texture's contrast
        // is at most 4.
        let mut strong = f.clone();
        for t in strong.presets.get_mut("ci").unwrap().textures.values_mut() {
            t.contrast = 2.0;
        }
        let e = variant(&strong, "ci", "contrast", 3.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("invalid scene") && e.contains("contrast"), "{e}");
    }

    #[test]
    fn every_factor_refuses_values_outside_its_range() {
        let grid = catalog::find("uas-seed").unwrap();
        let orbit = catalog::find("facade-orbit").unwrap();
        let bad: &[(&str, f64, &str)] = &[
            // Squared into the noise variance, -0.1 would render as +0.1.
            ("noise", -0.1, "[0, 0.5]"),
            ("noise", 0.6, "[0, 0.5]"),
            ("blur", -1.0, "[0, 20]"),
            ("contrast", -0.5, "(0, 4]"),
            ("contrast", 0.0, "(0, 4]"),
            ("contrast", 5.0, "(0, 4]"),
            ("overlap", 0.0, "(0, 0.95]"),
            ("overlap", 1.5, "(0, 0.95]"),
            ("images", 1.0, "whole numbers 2..=10000"),
            ("images", 12.5, "whole numbers 2..=10000"),
            ("gcps", 0.0, "whole numbers 1..=100"),
            ("pose-noise", -0.01, "[0, 100]"),
            ("gnss", -0.5, "[0, 100]"),
            ("gnss", f64::NAN, "[0, 100]"),
            ("blur", f64::INFINITY, "[0, 20]"),
            ("tilt", -5.0, "[0, 60]"),
            ("tilt", 75.0, "[0, 60]"),
            ("aoi", 0.0, "(0, 10000]"),
        ];
        for &(factor, value, range) in bad {
            let e = check_value(factor, value).unwrap_err();
            assert!(
                e.contains(&format!(
                    "`{factor}`: {value} is out of range; allowed {range}"
                )),
                "{e}"
            );
            let file = if factor == "images" { &orbit } else { &grid };
            let e = variant(file, "ci", factor, value).unwrap_err().to_string();
            assert!(e.contains(&format!("`{factor}`: {value}")), "{e}");
        }
        let good: &[(&str, f64)] = &[
            ("noise", 0.0),
            ("noise", 0.5),
            ("blur", 20.0),
            ("contrast", 4.0),
            ("overlap", 0.95),
            ("images", 2.0),
            ("gcps", 1.0),
            ("pose-noise", 0.0),
            ("gnss", 100.0),
            ("tilt", 15.0),
            ("aoi", 30.0),
        ];
        for &(factor, value) in good {
            let file = if factor == "images" { &orbit } else { &grid };
            variant(file, "ci", factor, value).unwrap();
        }
    }

    /// A larger AOI flies more images at the same GSD and overlap over a terrain grown to keep
    /// its margin, whose textures keep their size in metres; a smaller one leaves the terrain.
    #[test]
    fn aoi_scales_the_block_and_keeps_the_ground_per_metre() {
        let f = catalog::find("uas-seed").unwrap();
        let images = |d: &crate::def::SceneDef| {
            let sensor = crate::dataset::sensor_of(d);
            crate::flight::stations(&d.flight, &sensor, 0.0, 1).len()
        };
        let base = f.preset("standard").unwrap().clone();
        let big = variant(&f, "standard", "aoi", 200.0).unwrap();
        let big = big.preset("standard+aoi=200").unwrap();
        let (t0, t1) = (
            base.terrain.as_ref().unwrap(),
            big.terrain.as_ref().unwrap(),
        );
        // 200 m of terrain around a 100 m AOI: 300 m around a 200 m one.
        assert_eq!(t1.size_m, [300.0, 300.0]);
        let (a0, a1) = (&base.textures["aerial"], &big.textures["aerial"]);
        assert_eq!(a1.texels, a0.texels * 3 / 2);
        assert_eq!(a1.base_cycles, Some(6.0 * 1.5));
        let tiling = |t: &crate::def::TerrainDef| t.surface.layers[1].tiling;
        assert_eq!(tiling(t1), tiling(t0) * 1.5);
        assert_eq!(big.textures["grass"].texels, base.textures["grass"].texels);
        assert_eq!(
            format!("{:?}", big.textures["rock"]),
            format!("{:?}", base.textures["rock"])
        );
        let (n0, n1) = (images(&base), images(big));
        assert!(n0 == 77 && (250..=400).contains(&n1), "{n0} -> {n1} images");

        let small = variant(&f, "standard", "aoi", 50.0).unwrap();
        let small = small.preset("standard+aoi=50").unwrap();
        assert_eq!(small.terrain.as_ref().unwrap().size_m, t0.size_m);
        assert!(images(small) < 40, "{}", images(small));

        let orbit = catalog::find("facade-orbit").unwrap();
        let e = variant(&orbit, "ci", "aoi", 50.0).unwrap_err().to_string();
        assert!(e.contains("aoi applies to grid flights"), "{e}");
    }

    #[test]
    fn images_that_the_rings_cannot_hold_are_refused() {
        let mut f = catalog::find("facade-orbit").unwrap();
        let FlightDef::Orbit { rings, .. } = &mut f.presets.get_mut("ci").unwrap().flight else {
            panic!("facade-orbit orbits");
        };
        // 10 images in proportion to rings of 1 and 47: the small ring's share rounds to 0.
        let mut small = rings[0].clone();
        small.count = 1;
        rings[0].count = 47;
        rings.insert(0, small);
        let e = variant(&f, "ci", "images", 10.0).unwrap_err().to_string();
        assert!(e.contains("images = 10") && e.contains("make 11"), "{e}");
        assert!(variant(&f, "ci", "images", 48.0).is_ok());
    }
}
