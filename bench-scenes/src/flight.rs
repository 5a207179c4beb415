//! The flight planner: exposure stations from the sensor, the lens, the ground sampling
//! distance, the overlaps and an area of interest, as a UAS mission planner computes them.
//!
//! # The grid rule
//! The flying height is `H = GSD * f / pitch` above the reference ground. The image footprint is
//! `width_px * GSD` across track (the sensor's long side across the lines) and
//! `height_px * GSD` along track. The line spacing is `(1 - sidelap)` of the across-track
//! footprint and the exposure base `(1 - forward overlap)` of the along-track footprint.
//! The AOI is tiled by whole `spacing x base` cells, centred, with one station at each cell
//! centre: `floor(AOI width / spacing)` lines of `floor(AOI length / base)` stations (at least
//! one of each). Each station thus stands for the patch of ground it is responsible for, and
//! every point of the AOI is seen at the stated overlaps. Lines are flown alternately
//! (serpentine), the camera's image top pointing along the direction of flight.
//!
//! With the paper's camera (Sony A5000: 5456 x 3632 px, 4.25 um pitch (23.2 mm / 5456), 16 mm
//! lens), GSD 1.00 cm and 75 % overlap and sidelap over 100 m x 100 m this gives a height of
//! 37.6 m, footprint 54.56 m x 36.32 m, spacing 13.64 m, base 9.08 m: 7 lines of 11 stations,
//! the paper's 77 images on 7 lines.

use crate::def::{FlightDef, RingDef};
use crate::noise::derive_seed;
use geometry::{DMat3, DQuat, DVec3, Rigid3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// A planned exposure.
#[derive(Debug, Clone, PartialEq)]
pub struct Station {
    /// Flight line (grid), ring (orbit) or 0.
    pub line: u32,
    /// Index along the line.
    pub index: u32,
    pub cam_from_world: Rigid3,
}

/// The sensor and lens the plan is made for (the full-resolution sensor).
#[derive(Debug, Clone, Copy)]
pub struct Sensor {
    pub width_px: u32,
    pub height_px: u32,
    pub pixel_pitch_um: f64,
    pub focal_mm: f64,
}

/// The numbers of a grid plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GridPlan {
    pub flying_height_m: f64,
    pub footprint_across_m: f64,
    pub footprint_along_m: f64,
    pub line_spacing_m: f64,
    pub base_m: f64,
    pub lines: u32,
    pub stations_per_line: u32,
}

/// The grid plan's geometry (no poses).
pub fn grid_plan(
    sensor: &Sensor,
    gsd_m: f64,
    forward_overlap: f64,
    sidelap: f64,
    aoi_across_m: f64,
    aoi_along_m: f64,
) -> GridPlan {
    let flying_height_m = gsd_m * sensor.focal_mm / (sensor.pixel_pitch_um * 1e-3);
    let footprint_across_m = sensor.width_px as f64 * gsd_m;
    let footprint_along_m = sensor.height_px as f64 * gsd_m;
    let line_spacing_m = (1.0 - sidelap) * footprint_across_m;
    let base_m = (1.0 - forward_overlap) * footprint_along_m;
    // The tiny epsilon keeps an AOI that is an exact multiple of the cell from losing a cell to
    // rounding in the products above.
    let count = |len: f64, step: f64| ((len / step + 1e-9).floor() as u32).max(1);
    GridPlan {
        flying_height_m,
        footprint_across_m,
        footprint_along_m,
        line_spacing_m,
        base_m,
        lines: count(aoi_across_m, line_spacing_m),
        stations_per_line: count(aoi_along_m, base_m),
    }
}

/// World-from-camera rotation of a camera whose image top points along `forward` (horizontal)
/// and that looks down, tilted forward by `pitch_deg` from nadir.
fn nadir_rotation(forward: DVec3, pitch_deg: f64) -> DQuat {
    let f = forward.normalize();
    let down = -DVec3::Z;
    // Nadir: camera z down, camera y (image down) = -forward, camera x = y x z... x = right.
    let y = -f;
    let x = y.cross(down);
    let nadir = DQuat::from_mat3(&DMat3::from_cols(x, y, down));
    // Tilting forward turns the optical axis towards `forward`: about camera x.
    nadir * DQuat::from_rotation_x(pitch_deg.to_radians())
}

/// World-from-camera rotation of a camera at `eye` looking at `target`, image top towards +z.
pub fn look_at_rotation(eye: DVec3, target: DVec3) -> DQuat {
    let z = (target - eye).normalize();
    let up = if z.cross(DVec3::Z).length() < 1e-9 {
        DVec3::Y
    } else {
        DVec3::Z
    };
    let x = z.cross(up).normalize();
    let y = z.cross(x);
    DQuat::from_mat3(&DMat3::from_cols(x, y, z))
}

/// The stations of a flight definition. `ground_z` is the reference height of a grid plan;
/// `seed` drives the random room poses.
pub fn stations(flight: &FlightDef, sensor: &Sensor, ground_z: f64, seed: u64) -> Vec<Station> {
    match flight {
        FlightDef::Grid {
            gsd_m,
            forward_overlap,
            sidelap,
            aoi_center_m,
            aoi_size_m,
            heading_deg,
            gimbal_pitch_deg,
            crosshatch,
            ..
        } => {
            let mut out = Vec::new();
            let passes: &[f64] = if *crosshatch { &[0.0, 90.0] } else { &[0.0] };
            for (pass, turn) in passes.iter().enumerate() {
                let heading = (heading_deg + turn).to_radians();
                // Flight direction (clockwise from north) and the across-track direction.
                let along = DVec3::new(heading.sin(), heading.cos(), 0.0);
                let across = DVec3::new(heading.cos(), -heading.sin(), 0.0);
                // The AOI extent along and across this pass.
                let (aoi_along, aoi_across) = if *turn == 0.0 {
                    (aoi_size_m[1], aoi_size_m[0])
                } else {
                    (aoi_size_m[0], aoi_size_m[1])
                };
                let p = grid_plan(
                    sensor,
                    *gsd_m,
                    *forward_overlap,
                    *sidelap,
                    aoi_across,
                    aoi_along,
                );
                let z = ground_z + p.flying_height_m;
                let center = DVec3::new(aoi_center_m[0], aoi_center_m[1], 0.0);
                let line_offset =
                    |k: u32, n: u32, step: f64| (k as f64 - (n as f64 - 1.0) / 2.0) * step;
                for line in 0..p.lines {
                    let forward = if line % 2 == 0 { along } else { -along };
                    let rot = nadir_rotation(forward, *gimbal_pitch_deg);
                    for k in 0..p.stations_per_line {
                        // Serpentine: odd lines are flown back.
                        let s = if line % 2 == 0 {
                            k
                        } else {
                            p.stations_per_line - 1 - k
                        };
                        let xy = center
                            + across * line_offset(line, p.lines, p.line_spacing_m)
                            + along * line_offset(s, p.stations_per_line, p.base_m);
                        let c = DVec3::new(xy.x, xy.y, z);
                        out.push(Station {
                            line: pass as u32 * p.lines + line,
                            index: k,
                            cam_from_world: Rigid3::cam_from_world_from_center(c, rot),
                        });
                    }
                }
            }
            out
        }
        FlightDef::Orbit {
            center_m,
            rings,
            start_deg,
        } => {
            let target = DVec3::from(*center_m);
            let mut out = Vec::new();
            for (
                ri,
                RingDef {
                    radius_m,
                    height_m,
                    count,
                },
            ) in rings.iter().enumerate()
            {
                for k in 0..*count {
                    // Half a step of stagger between rings, so rings do not share azimuths.
                    let az = (start_deg
                        + 360.0 * (k as f64 + 0.5 * (ri % 2) as f64) / *count as f64)
                        .to_radians();
                    let eye =
                        target + DVec3::new(radius_m * az.cos(), radius_m * az.sin(), *height_m);
                    out.push(Station {
                        line: ri as u32,
                        index: k,
                        cam_from_world: Rigid3::cam_from_world_from_center(
                            eye,
                            look_at_rotation(eye, target),
                        ),
                    });
                }
            }
            out
        }
        FlightDef::Room {
            count,
            half_range_m,
            target_m,
            target_jitter_m,
            seed: flight_seed,
        } => {
            let mut rng = StdRng::seed_from_u64(derive_seed(seed, &[*flight_seed, 0x7009]));
            let target = DVec3::from(*target_m);
            (0..*count)
                .map(|k| {
                    let r = *half_range_m;
                    let eye = DVec3::new(
                        rng.random_range(-r..=r),
                        rng.random_range(-r..=r),
                        rng.random_range(-r..=r),
                    );
                    let j = *target_jitter_m;
                    let t = target
                        + DVec3::new(
                            rng.random_range(-j..=j),
                            rng.random_range(-j..=j),
                            rng.random_range(-j..=j),
                        );
                    let roll = rng.random_range(0.0..std::f64::consts::TAU);
                    let rot = look_at_rotation(eye, t) * DQuat::from_rotation_z(roll);
                    Station {
                        line: 0,
                        index: k,
                        cam_from_world: Rigid3::cam_from_world_from_center(eye, rot),
                    }
                })
                .collect()
        }
    }
}

/// The paper's pose noise: Gaussian `position_sigma_m` on each world axis and
/// `rotation_sigma_deg` about each camera axis (x, then y, then z), seeded per image.
/// Returns the noisy pose and the drawn (dx, dy, dz, rx, ry, rz) for the record.
pub fn perturb(
    planned: &Rigid3,
    position_sigma_m: f64,
    rotation_sigma_deg: f64,
    seed: u64,
) -> (Rigid3, [f64; 6]) {
    let mut rng = StdRng::seed_from_u64(seed);
    let normal = rand_distr::StandardNormal;
    let mut draw = || -> f64 { rng.sample(normal) };
    let d = [
        draw() * position_sigma_m,
        draw() * position_sigma_m,
        draw() * position_sigma_m,
        draw() * rotation_sigma_deg,
        draw() * rotation_sigma_deg,
        draw() * rotation_sigma_deg,
    ];
    let world_from_cam = planned.inverse();
    let rot = world_from_cam.rotation
        * DQuat::from_rotation_x(d[3].to_radians())
        * DQuat::from_rotation_y(d[4].to_radians())
        * DQuat::from_rotation_z(d[5].to_radians());
    let c = world_from_cam.translation + DVec3::new(d[0], d[1], d[2]);
    (Rigid3::cam_from_world_from_center(c, rot.normalize()), d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nadir_camera_looks_down_with_image_top_forward() {
        let r = nadir_rotation(DVec3::Y, 0.0);
        assert!(
            (r * DVec3::Z - -DVec3::Z).length() < 1e-12,
            "optical axis down"
        );
        assert!(
            (r * -DVec3::Y - DVec3::Y).length() < 1e-12,
            "image top forward"
        );
        let tilted = nadir_rotation(DVec3::Y, 30.0);
        let axis = tilted * DVec3::Z;
        assert!(axis.y > 0.0 && (axis.z + 30f64.to_radians().cos()).abs() < 1e-12);
    }

    #[test]
    fn look_at_points_the_axis_at_the_target() {
        let eye = DVec3::new(3.0, -4.0, 2.0);
        let r = look_at_rotation(eye, DVec3::ZERO);
        assert!((r * DVec3::Z - (-eye).normalize()).length() < 1e-12);
        assert!((r * DVec3::Y).z < 0.0, "image down points down");
    }
}
