//! Incremental mapping: an initial pair, then image after image registered by P3P in
//! LO-RANSAC against the points it sees, new points triangulated from its correspondences,
//! bundle adjustment after each registration, and observations that reproject badly removed.
//! Images left over start further models (disconnected components).
//!
//! Adjustment schedule, as COLMAP's: after a registration, a local adjustment of the new image
//! and the images sharing most points with it (the points they see free, every other image
//! seeing those points held); a global adjustment whenever the model has grown by a ratio
//! since the last one. A global adjustment after every image costs O(n^2) image-adjustments
//! over a flight; this costs O(n).

mod observations;

use crate::bundle::{
    BundleOptions, BundleReport, Observation, PositionPrior, Problem, bundle_adjust,
};
use crate::estimators::p3p::P3P;
use crate::estimators::ransac::{RansacOptions, lo_ransac};
use crate::features::FeatureSet;
use crate::gnss_alignment;
use crate::triangulation::{TriangulationOptions, View, max_ray_angle_deg, triangulate};
use crate::two_view::{Configuration, TwoViewGeometry};
use geometry::{Camera, Rigid3};
use glam::{DMat3, DQuat, DVec2, DVec3};
use observations::ObservationIndex;
use std::collections::{BTreeMap, BTreeSet};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapperOptions {
    /// Fewest two-view inliers of an initial pair.
    pub init_min_inliers: usize,
    /// Smallest median triangulation angle of an initial pair (deg).
    pub init_min_angle_deg: f64,
    /// When no pair meets both, the inlier bound is halved, then the angle bound, this many
    /// times over (COLMAP's mapper relaxes its initialization twice the same way), and the
    /// relaxed bounds hold for the rest of the run.
    pub init_relaxations: usize,
    /// Fewest P3P inliers to register an image.
    pub min_registration_inliers: usize,
    /// P3P inlier threshold (px).
    pub registration_max_error_px: f64,
    pub triangulation: TriangulationOptions,
    /// Observations reprojecting worse than this after adjustment are removed (px).
    pub filter_max_error_px: f64,
    /// Points whose rays meet at less than this after adjustment are removed (deg; COLMAP's
    /// `filter_min_tri_angle`): adjustment can move a point until its depth is unsupported.
    pub filter_min_angle_deg: f64,
    pub bundle: BundleOptions,
    /// Fewest images of a model worth keeping.
    pub min_model_images: usize,
    /// Images adjusted by a local adjustment besides the new one: those sharing most points
    /// with it (COLMAP's `ba_local_num_images` 6 counts the new image too). 0: a global
    /// adjustment after every registration (the `global-ba` preset; about 2.5x the mapping
    /// time on uas-seed standard for no accuracy gain).
    pub local_ba_images: usize,
    /// A global adjustment once the model has this many times the images it had at the last
    /// one (COLMAP's `ba_global_images_ratio`).
    pub global_ba_ratio: f64,
    /// The camera parameters the global adjustments refine once the model has
    /// `intrinsics_min_images` images (COLMAP's mapper refines focal length and distortion in
    /// its global adjustments). A nominal camera has no distortion (EXIF states none): held,
    /// the lens's distortion bends the block as it grows, by metres over a 486-image flight
    /// (uas-seed standard+aoi=250), past what the final adjustment takes out.
    pub global_intrinsics: crate::bundle::IntrinsicsMode,
    pub intrinsics_min_images: usize,
    /// The global adjustments hold the registered images' GNSS fixes (`gnss`) once
    /// `gnss_min_images` of them spread off a line: the model is moved onto the fixes by the
    /// similarity `gnss_alignment` fits to them, and each fix that agrees with it becomes a
    /// prior on its image's centre, weighted as it states or else at the alignment's robust
    /// scale (COLMAP's mapper with pose priors does the same). Without them a long block
    /// drifts and bends as it grows, by metres over 500 images, beyond what the final
    /// adjustment can take out.
    pub gnss_priors: bool,
    pub gnss_min_images: usize,
    /// The fixes, set by the pipeline from the inputs.
    #[serde(skip)]
    pub gnss: MapperGnss,
    /// Prior on the focal length (nominal px, sigma px), set by the pipeline from its settings.
    #[serde(skip)]
    pub focal_prior: Option<(f64, f64)>,
    pub seed: u64,
}

impl Default for MapperOptions {
    fn default() -> Self {
        MapperOptions {
            init_min_inliers: 100,
            init_min_angle_deg: 2.0,
            init_relaxations: 2,
            min_registration_inliers: 30,
            registration_max_error_px: 4.0,
            triangulation: TriangulationOptions::default(),
            filter_max_error_px: 4.0,
            filter_min_angle_deg: 1.5,
            bundle: BundleOptions {
                max_iterations: 20,
                // A step that lowers the cost by under 0.1 % moves the block less than the
                // cost's own sampling noise (sqrt(2 / n) of it: 0.6 % at 50k observations),
                // and the final adjustment converges further: a quarter of the iterations
                // on uas-seed standard for the same centres and check points.
                function_tolerance: 1e-3,
                ..Default::default()
            },
            min_model_images: 3,
            local_ba_images: 6,
            global_ba_ratio: 1.1,
            global_intrinsics: crate::bundle::IntrinsicsMode::FocalRadial,
            intrinsics_min_images: 10,
            gnss_priors: true,
            gnss_min_images: 10,
            gnss: MapperGnss::default(),
            focal_prior: None,
            seed: 0,
        }
    }
}

/// The GNSS fixes the mapper's global adjustments hold, and how they are weighted.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapperGnss {
    /// Per image: the fix (m, the world frame) and its stated sigma (horizontal, vertical).
    pub fixes: BTreeMap<usize, (DVec3, Option<[f64; 2]>)>,
    /// A fix that states no sigma gets at least this one (m).
    pub initial_sigma_m: f64,
    /// No fix is trusted below this sigma (m).
    pub min_sigma_m: f64,
    /// The alignment's inlier bound is never tighter than this (m).
    pub min_max_error_m: f64,
}

/// A reconstructed point with its track of (image, feature).
#[derive(Debug, Clone, PartialEq)]
pub struct MapPoint {
    pub xyz: DVec3,
    pub track: Vec<(usize, usize)>,
}

/// One model: registered image poses (by image index), its camera, and points.
#[derive(Debug, Clone)]
pub struct Model {
    pub camera: Camera,
    pub poses: BTreeMap<usize, Rigid3>,
    pub points: Vec<MapPoint>,
    pub bundle_reports: Vec<BundleReport>,
}

/// What a mapping run did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct MapperReport {
    pub models: usize,
    pub registered: Vec<usize>,
    pub initial_pair: Vec<(usize, usize)>,
    /// Initialization bounds as the last initial pair was chosen: (inliers, angle in deg),
    /// halved from the options' by the relaxations the images needed.
    pub init_bounds: (usize, f64),
    pub failed_registrations: usize,
    /// Bundle adjustments of the whole model and of a registration's neighbourhood.
    pub global_adjustments: usize,
    pub local_adjustments: usize,
    /// Observations added to existing points by track completion, and pairs of points merged
    /// into one, before the global adjustments.
    pub completed_observations: usize,
    pub merged_tracks: usize,
    /// Iterations and wall seconds of all those adjustments together (part of mapping).
    pub adjustment_iterations: usize,
    pub adjustment_seconds: f64,
    pub reason: Option<String>,
}

struct Graph<'a> {
    features: &'a [FeatureSet],
    /// Per image, per feature: corresponding (image, feature), both ways
    /// ([`observations::Correspondences`]).
    corr: Vec<Vec<Vec<(u32, u32)>>>,
}

fn graph<'a>(features: &'a [FeatureSet], pairs: &[(usize, usize, TwoViewGeometry)]) -> Graph<'a> {
    let mut corr: Vec<Vec<Vec<(u32, u32)>>> =
        features.iter().map(|f| vec![Vec::new(); f.len()]).collect();
    for (i, j, g) in pairs {
        if g.config == Configuration::Degenerate {
            continue;
        }
        for &(a, b) in &g.inliers {
            corr[*i][a as usize].push((*j as u32, b));
            corr[*j][b as usize].push((*i as u32, a));
        }
    }
    Graph { features, corr }
}

fn xy(f: &FeatureSet, k: usize) -> DVec2 {
    DVec2::new(f.keypoints[k].x as f64, f.keypoints[k].y as f64)
}

fn mat_to_quat(r: &nalgebra::Matrix3<f64>) -> DQuat {
    let m = DMat3::from_cols(
        DVec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
        DVec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
        DVec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
    );
    DQuat::from_mat3(&m).normalize()
}

struct State<'a> {
    g: &'a Graph<'a>,
    camera: Camera,
    poses: BTreeMap<usize, Rigid3>,
    /// Points; between global adjustments, those a local filter dropped stay with empty
    /// tracks (so that filter touches only the points it may change), and the next global
    /// adjustment renumbers the rest in order.
    points: Vec<MapPoint>,
    observations: ObservationIndex<'a>,
    reports: Vec<BundleReport>,
    /// Registered images at the last global adjustment.
    last_global: usize,
    global_adjustments: usize,
    local_adjustments: usize,
    completed_observations: usize,
    merged_tracks: usize,
}

/// Calls `visit(points, point, image, feature)` for each correspondence of each observation of
/// each point, in order, following the observations the visits add: the track grows while it
/// is walked.
fn walk_tracks(
    points: &mut [MapPoint],
    g: &Graph,
    mut visit: impl FnMut(&mut [MapPoint], usize, usize, usize),
) {
    for pi in 0..points.len() {
        let mut q = 0;
        while q < points[pi].track.len() {
            let (i, k) = points[pi].track[q];
            q += 1;
            for &(j, b) in &g.corr[i][k] {
                visit(points, pi, j as usize, b as usize);
            }
        }
    }
}

impl State<'_> {
    /// Triangulates every correspondence of `image` not yet in a point, and extends the points
    /// its features see.
    fn triangulate_image(&mut self, image: usize, o: &MapperOptions) {
        let f = &self.g.features[image];
        for k in 0..f.len() {
            if self.observations.contains(image, k) {
                continue;
            }
            // A correspondence that already has a point: join its track if it reprojects.
            let existing = self.g.corr[image][k]
                .iter()
                .find_map(|&(j, b)| self.observations.get(j as usize, b as usize));
            if let Some(pi) = existing {
                let pose = &self.poses[&image];
                let ok = self
                    .camera
                    .img_from_cam(pose.transform_point(self.points[pi].xyz))
                    .is_some_and(|p| {
                        (p - xy(f, k)).length() <= o.triangulation.max_reprojection_px
                    });
                if ok && !self.points[pi].track.iter().any(|t| t.0 == image) {
                    self.points[pi].track.push((image, k));
                    self.observations.insert(image, k, pi);
                }
                continue;
            }
            let mut track = vec![(image, k)];
            for &(j, b) in &self.g.corr[image][k] {
                let j = j as usize;
                if self.poses.contains_key(&j) && !track.iter().any(|t| t.0 == j) {
                    track.push((j, b as usize));
                }
            }
            if track.len() < 2 {
                continue;
            }
            let views: Vec<View> = track
                .iter()
                .map(|&(i, kk)| View {
                    camera: &self.camera,
                    cam_from_world: &self.poses[&i],
                    xy: xy(&self.g.features[i], kk),
                })
                .collect();
            if let Ok(x) = triangulate(&views, &o.triangulation) {
                let pi = self.points.len();
                for &(i, kk) in &track {
                    self.observations.insert(i, kk, pi);
                }
                self.points.push(MapPoint { xyz: x, track });
            }
        }
    }

    /// Adjusts every registered image and point, after completing and merging the tracks.
    fn adjust(&mut self, o: &MapperOptions, gauge: (usize, usize, usize)) {
        self.complete_and_merge_tracks(o);
        // Drops the emptied (merged) points, which the adjustment must not see.
        self.filter(o);
        let priors = self.hold_gnss(o);
        let images: Vec<usize> = self.poses.keys().copied().collect();
        let points: Vec<usize> = (0..self.points.len()).collect();
        let options = BundleOptions {
            intrinsics: if images.len() >= o.intrinsics_min_images {
                o.global_intrinsics
            } else {
                crate::bundle::IntrinsicsMode::Fixed
            },
            ..o.bundle.clone()
        };
        self.bundle(
            &images,
            &points,
            |_| false,
            gauge,
            &options,
            o.focal_prior,
            &priors,
        );
        self.last_global = self.poses.len();
        self.global_adjustments += 1;
        self.filter(o);
    }

    /// The GNSS priors of a global adjustment, by image: the model moved onto the registered
    /// images' fixes by their similarity, and each fix that agrees with it. None while fewer
    /// than `gnss_min_images` fixes, or fixes near one line, which leave the rotation about it
    /// open: the gauge images then hold the frame.
    fn hold_gnss(&mut self, o: &MapperOptions) -> BTreeMap<usize, PositionPrior> {
        if !o.gnss_priors {
            return BTreeMap::new();
        }
        let g = &o.gnss;
        let fixed: Vec<(usize, DVec3, Option<[f64; 2]>)> = self
            .poses
            .keys()
            .filter_map(|i| g.fixes.get(i).map(|(c, s)| (*i, *c, *s)))
            .collect();
        if fixed.len() < o.gnss_min_images.max(4) {
            return BTreeMap::new();
        }
        let pairs: Vec<(DVec3, DVec3)> = fixed
            .iter()
            .map(|(i, c, _)| (self.poses[i].camera_center(), *c))
            .collect();
        let stated = crate::stages::gnss_accuracy::median_sigma(fixed.iter().filter_map(|f| f.2));
        let Ok(fit) = gnss_alignment::align(&pairs, stated, g.min_max_error_m, o.seed ^ 0x6e55)
        else {
            return BTreeMap::new();
        };
        let world: Vec<DVec3> = fixed.iter().map(|f| f.1).collect();
        if gnss_alignment::spread_off_line_m(&world) < fit.max_error_m {
            return BTreeMap::new();
        }
        let sim = fit.world_from_model;
        for pose in self.poses.values_mut() {
            *pose = sim.transform_pose(pose);
        }
        for m in &mut self.points {
            m.xyz = sim.transform_point(m.xyz);
        }
        let unstated = g.initial_sigma_m.max(fit.scale_m);
        fixed
            .iter()
            .zip(&fit.inliers)
            .filter(|(_, inlier)| **inlier)
            .map(|((i, centre, own), _)| {
                let [h, v] = own.unwrap_or([unstated; 2]).map(|x| x.max(g.min_sigma_m));
                let sigma_m = DVec3::new(h, h, v);
                (
                    *i,
                    PositionPrior {
                        centre: *centre,
                        sigma_m,
                    },
                )
            })
            .collect()
    }

    /// One bundle adjustment of `points` (indices into `self.points`) and the poses of
    /// `images`, which must hold every image observing those points; `held(i)` holds image
    /// i's pose. Without GNSS `priors` (by image) the gauge image's pose is held, and the
    /// gauge translation axis where that image takes part; with them they hold the frame.
    /// The results are written back.
    #[allow(clippy::too_many_arguments)]
    fn bundle(
        &mut self,
        images: &[usize],
        points: &[usize],
        held: impl Fn(usize) -> bool,
        gauge: (usize, usize, usize),
        options: &BundleOptions,
        focal_prior: Option<(f64, f64)>,
        priors: &BTreeMap<usize, PositionPrior>,
    ) {
        let index: BTreeMap<usize, usize> =
            images.iter().enumerate().map(|(a, b)| (*b, a)).collect();
        let gauge = if priors.is_empty() {
            gauge
        } else {
            (usize::MAX, usize::MAX, 0)
        };
        let mut p = Problem {
            cameras: vec![self.camera.clone()],
            poses: images.iter().map(|i| self.poses[i]).collect(),
            pose_camera: vec![0; images.len()],
            points: points.iter().map(|&pi| self.points[pi].xyz).collect(),
            fixed_poses: images.iter().map(|&i| held(i) || i == gauge.0).collect(),
            fixed_translation: index.get(&gauge.1).map(|&a| (a, gauge.2)),
            position_priors: priors.iter().map(|(i, q)| (index[i], *q)).collect(),
            focal_priors: focal_prior
                .filter(|_| options.intrinsics != crate::bundle::IntrinsicsMode::Fixed)
                .into_iter()
                .map(|f| (0, f))
                .collect(),
            ..Default::default()
        };
        for (lp, &pi) in points.iter().enumerate() {
            for &(i, k) in &self.points[pi].track {
                p.observations.push(Observation {
                    image: index[&i],
                    point: lp,
                    xy: xy(&self.g.features[i], k),
                });
            }
        }
        let r = bundle_adjust(&mut p, options);
        self.reports.push(r);
        self.camera = p.cameras[0].clone();
        // Held poses come back as they went in.
        for (a, i) in images.iter().enumerate() {
            self.poses.insert(*i, p.poses[a]);
        }
        for (lp, &pi) in points.iter().enumerate() {
            self.points[pi].xyz = p.points[lp];
        }
    }

    /// COLMAP's track completion and merging: a point gains every registered image's feature
    /// that corresponds to one of its observations, is in no point yet and reprojects within
    /// `triangulation.max_reprojection_px`; two points joined by a correspondence become one
    /// (at their track-weighted mean) when no image sees both and every observation of the
    /// two reprojects within the bound. Tracks grow as images register, but a feature whose
    /// match to the newest image was missed, or a point triangulated twice from two halves of
    /// one track, would otherwise stay short: short tracks are the weak, outlier-prone points.
    /// Leaves merged-away points with empty tracks for `filter` to drop.
    fn complete_and_merge_tracks(&mut self, o: &MapperOptions) {
        let g = self.g;
        let max_px = o.triangulation.max_reprojection_px;
        let camera = &self.camera;
        let poses = &self.poses;
        let reprojects = |image: usize, feature: usize, x: DVec3| {
            camera
                .img_from_cam(poses[&image].transform_point(x))
                .is_some_and(|p| (p - xy(&g.features[image], feature)).length() <= max_px)
        };
        let (index, completed) = (&mut self.observations, &mut self.completed_observations);
        walk_tracks(&mut self.points, g, |points, pi, j, b| {
            if !poses.contains_key(&j)
                || index.contains(j, b)
                || points[pi].track.iter().any(|t| t.0 == j)
                || !reprojects(j, b, points[pi].xyz)
            {
                return;
            }
            points[pi].track.push((j, b));
            index.insert(j, b, pi);
            *completed += 1;
        });
        let merged = &mut self.merged_tracks;
        walk_tracks(&mut self.points, g, |points, pi, j, b| {
            let Some(pj) = index.get(j, b) else {
                return;
            };
            let (a, c) = (&points[pi], &points[pj]);
            if pj == pi || a.track.iter().any(|t| c.track.iter().any(|u| u.0 == t.0)) {
                return;
            }
            let (na, nc) = (a.track.len() as f64, c.track.len() as f64);
            let x = (a.xyz * na + c.xyz * nc) / (na + nc);
            if !a
                .track
                .iter()
                .chain(&c.track)
                .all(|&(m, f)| reprojects(m, f, x))
            {
                return;
            }
            let moved = std::mem::take(&mut points[pj].track);
            for &(m, f) in &moved {
                index.insert(m, f, pi);
            }
            points[pi].track.extend(moved);
            points[pi].xyz = x;
            *merged += 1;
        });
    }

    /// After registering `image`: a global adjustment if the model has grown by
    /// `global_ba_ratio` since the last one (or local adjustment is off), else a local one.
    fn adjust_after_registration(
        &mut self,
        image: usize,
        o: &MapperOptions,
        gauge: (usize, usize, usize),
    ) {
        let grown = self.poses.len() as f64 >= self.last_global as f64 * o.global_ba_ratio;
        if o.local_ba_images == 0 || grown || !self.adjust_local(image, o, gauge) {
            self.adjust(o, gauge);
        }
    }

    /// Adjusts `image` and the `local_ba_images` registered images sharing most points with
    /// it, with every point those images see; the other images that see those points are
    /// held, and fix the gauge. False (nothing done) when fewer than two images are held:
    /// the neighbourhood is then most of the model and the caller adjusts it all.
    fn adjust_local(
        &mut self,
        image: usize,
        o: &MapperOptions,
        gauge: (usize, usize, usize),
    ) -> bool {
        // Points seen by the new image, then how many of them each other image sees.
        let mine: BTreeSet<usize> = self
            .observations
            .of_image(image)
            .map(|(_, pi)| pi)
            .collect();
        let mut shared: BTreeMap<usize, usize> = BTreeMap::new();
        for &pi in &mine {
            let mut seen = BTreeSet::new();
            for &(i, _) in &self.points[pi].track {
                if i != image && seen.insert(i) {
                    *shared.entry(i).or_default() += 1;
                }
            }
        }
        let mut neighbours: Vec<(usize, usize)> = shared.into_iter().collect();
        neighbours.sort_by_key(|&(i, n)| (std::cmp::Reverse(n), i));
        let variable: BTreeSet<usize> = neighbours
            .iter()
            .take(o.local_ba_images)
            .map(|&(i, _)| i)
            .chain([image])
            .collect();
        // The points the variable images see, in order: those the adjustment may move.
        let local_points: Vec<usize> = variable
            .iter()
            .flat_map(|&i| self.observations.of_image(i).map(|(_, pi)| pi))
            .collect::<BTreeSet<usize>>()
            .into_iter()
            .collect();
        let images: BTreeSet<usize> = local_points
            .iter()
            .flat_map(|&pi| self.points[pi].track.iter().map(|&(i, _)| i))
            .chain(variable.iter().copied())
            .collect();
        let held = images.iter().filter(|i| !variable.contains(i)).count();
        if held < 2 {
            return false;
        }
        let images: Vec<usize> = images.into_iter().collect();
        // The intrinsics stay as the last global adjustment left them.
        let options = BundleOptions {
            intrinsics: crate::bundle::IntrinsicsMode::Fixed,
            ..o.bundle.clone()
        };
        self.bundle(
            &images,
            &local_points,
            |i| !variable.contains(&i),
            gauge,
            &options,
            None,
            &BTreeMap::new(),
        );
        self.local_adjustments += 1;
        // Only these points moved, and only their observations are in images that moved.
        for &pi in &local_points {
            self.filter_point(pi, o);
        }
        true
    }

    /// Drops observations that reproject badly, then points left with fewer than two or
    /// whose rays meet at too small an angle; renumbers the points left, in order.
    fn filter(&mut self, o: &MapperOptions) {
        for pi in 0..self.points.len() {
            self.filter_point(pi, o);
        }
        let mut kept = Vec::with_capacity(self.points.len());
        for m in std::mem::take(&mut self.points) {
            if m.track.is_empty() {
                continue;
            }
            let pi = kept.len();
            for &(i, k) in &m.track {
                self.observations.insert(i, k, pi);
            }
            kept.push(m);
        }
        self.points = kept;
    }

    /// `filter` of one point; a point dropped is left with an empty track.
    fn filter_point(&mut self, pi: usize, o: &MapperOptions) {
        let (camera, poses, g) = (&self.camera, &self.poses, self.g);
        let index = &mut self.observations;
        let m = &mut self.points[pi];
        let xyz = m.xyz;
        m.track.retain(|&(i, k)| {
            let ok = camera
                .img_from_cam(poses[&i].transform_point(xyz))
                .is_some_and(|p| (p - xy(&g.features[i], k)).length() <= o.filter_max_error_px);
            if !ok {
                index.remove(i, k);
            }
            ok
        });
        let seen_from: Vec<DVec3> = m
            .track
            .iter()
            .map(|(i, _)| poses[i].camera_center())
            .collect();
        let keep =
            m.track.len() >= 2 && max_ray_angle_deg(xyz, &seen_from) >= o.filter_min_angle_deg;
        if !keep {
            for (i, k) in m.track.drain(..) {
                index.remove(i, k);
            }
        }
    }

    /// Registers `image` against the points its features see; false when too few inliers.
    fn register(&mut self, image: usize, o: &MapperOptions) -> bool {
        let f = &self.g.features[image];
        let mut samples = Vec::new();
        let mut seen = BTreeSet::new();
        for k in 0..f.len() {
            for &(j, b) in &self.g.corr[image][k] {
                if let Some(pi) = self.observations.get(j as usize, b as usize)
                    && seen.insert((k, pi))
                {
                    let Ok(u) = self.camera.cam_from_img(xy(f, k)) else {
                        continue;
                    };
                    samples.push((u.extend(1.0).normalize(), self.points[pi].xyz));
                    break;
                }
            }
        }
        if samples.len() < o.min_registration_inliers {
            return false;
        }
        let (fx, _) = self.camera.focal();
        let ro = RansacOptions {
            max_error_px: o.registration_max_error_px / fx,
            seed: o.seed ^ image as u64,
            ..Default::default()
        };
        let rep = lo_ransac::<P3P>(&samples, &ro);
        match rep.model {
            Some(pose) if rep.num_inliers >= o.min_registration_inliers => {
                self.poses.insert(image, pose);
                true
            }
            _ => false,
        }
    }
}

/// Builds models from features, the verified pairs and the (shared) camera prior.
pub fn reconstruct(
    features: &[FeatureSet],
    pairs: &[(usize, usize, TwoViewGeometry)],
    camera: &Camera,
    o: &MapperOptions,
) -> (Vec<Model>, MapperReport) {
    let g = graph(features, pairs);
    let mut report = MapperReport::default();
    let mut used: BTreeSet<usize> = BTreeSet::new();
    let mut models = Vec::new();
    // Relaxation steps still allowed: each halves the inlier bound, then the angle bound.
    let mut bounds = (o.init_min_inliers, o.init_min_angle_deg);
    let mut relaxations = 2 * o.init_relaxations;
    loop {
        // Initial pair: most inliers among calibrated pairs of unused images with enough angle.
        let pick = |(min_inliers, min_angle): (usize, f64)| {
            pairs
                .iter()
                .filter(|(i, j, t)| {
                    !used.contains(i)
                        && !used.contains(j)
                        && t.relative_pose.is_some()
                        && matches!(t.config, Configuration::Calibrated | Configuration::Planar)
                        && t.inliers.len() >= min_inliers
                        && t.median_triangulation_angle_deg >= min_angle
                })
                .max_by_key(|(i, j, t)| (t.inliers.len(), std::cmp::Reverse((*i, *j))))
        };
        let mut init = pick(bounds);
        // Relax only while no model exists: later images left over are not worth a weak start.
        while init.is_none() && models.is_empty() && relaxations > 0 {
            if relaxations % 2 == 0 {
                bounds.0 /= 2;
            } else {
                bounds.1 /= 2.0;
            }
            relaxations -= 1;
            init = pick(bounds);
        }
        let Some((a, b, tv)) = init else {
            if models.is_empty() {
                report.reason = Some(format!(
                    "no initial pair: no calibrated pair with {} inliers and a median triangulation angle of {} deg (relaxed from {} and {} deg)",
                    bounds.0, bounds.1, o.init_min_inliers, o.init_min_angle_deg
                ));
            }
            break;
        };
        report.init_bounds = bounds;
        let (r, t) = tv.relative_pose.expect("filtered");
        let mut st = State {
            g: &g,
            camera: camera.clone(),
            poses: BTreeMap::new(),
            points: Vec::new(),
            observations: ObservationIndex::new(&g.corr),
            reports: Vec::new(),
            last_global: 0,
            global_adjustments: 0,
            local_adjustments: 0,
            completed_observations: 0,
            merged_tracks: 0,
        };
        st.poses.insert(*a, Rigid3::IDENTITY);
        st.poses
            .insert(*b, Rigid3::new(mat_to_quat(&r), DVec3::new(t.x, t.y, t.z)));
        let axis = (0..3)
            .max_by(|&p, &q| t[p].abs().total_cmp(&t[q].abs()))
            .unwrap_or(0);
        let gauge = (*a, *b, axis);
        report.initial_pair.push((*a, *b));
        st.triangulate_image(*b, o);
        st.adjust(o, gauge);
        let mut failed: BTreeSet<usize> = BTreeSet::new();
        loop {
            // The unregistered image seeing the most points.
            let mut best: Option<(usize, usize)> = None;
            for i in 0..features.len() {
                if st.poses.contains_key(&i) || used.contains(&i) || failed.contains(&i) {
                    continue;
                }
                let n = st.observations.visible(i);
                if best.is_none_or(|(_, m)| n > m) {
                    best = Some((i, n));
                }
            }
            let Some((next, _)) = best else { break };
            if st.register(next, o) {
                st.triangulate_image(next, o);
                st.adjust_after_registration(next, o, gauge);
                failed.clear();
            } else {
                failed.insert(next);
                report.failed_registrations += 1;
            }
        }
        // The model as it leaves the mapper is globally adjusted.
        if st.last_global < st.poses.len() {
            st.adjust(o, gauge);
        }
        report.global_adjustments += st.global_adjustments;
        report.local_adjustments += st.local_adjustments;
        report.completed_observations += st.completed_observations;
        report.merged_tracks += st.merged_tracks;
        report.adjustment_iterations += st.reports.iter().map(|r| r.iterations).sum::<usize>();
        report.adjustment_seconds += st.reports.iter().map(|r| r.seconds).sum::<f64>();
        used.extend(st.poses.keys().copied());
        if st.poses.len() >= o.min_model_images {
            report.registered.push(st.poses.len());
            models.push(Model {
                camera: st.camera,
                poses: st.poses,
                points: st.points,
                bundle_reports: st.reports,
            });
        }
        if used.len() + 1 >= features.len() {
            break;
        }
    }
    models.sort_by_key(|m| std::cmp::Reverse(m.poses.len()));
    report.models = models.len();
    (models, report)
}
