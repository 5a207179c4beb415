//! The camera model the images call for: after the final adjustment has fitted the settings'
//! (richest) model, the simpler models it contains (SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL,
//! RADIAL, OPENCV, simplest first) are tested by a Wald test of the constraints that make
//! them (fx = fy, the dropped distortion terms zero) on the fitted parameters and their
//! covariance, against a Schwarz (BIC) threshold of `ln n` per constraint, n the number of
//! observations; the simplest model the data do not reject is chosen. A lens without
//! distortion thus gets a pinhole camera, and a distorted one keeps the terms it shows.
//!
//! The covariance is the adjustment's (the intrinsics' block of the inverse reduced camera
//! system) scaled by the residuals' variance, estimated robustly from their median, and by
//! their spatial correlation (`residual_correlation_inflation`): the adjustment takes the
//! observations as independent, but where the refinement's patches of neighbouring points
//! overlap their errors share image noise, and an intrinsic parameter, whose effect on the
//! observations varies little over a patch's width, is then known less well than the
//! adjustment says. The Schwarz threshold counts the observations by the same factor (their
//! effective number).
//!
//! A model is also taken when what it drops moves the observations by less than
//! `tolerance_px` (RMS over the observed positions, after the best common focal length):
//! with refined observations at 0.03 px (noise-free ci scenes) the Wald test finds terms of a
//! few hundredths of a pixel "significant" (statistic 553 against 29 on corridor for RADIAL),
//! which fit the renderer's and the matcher's own systematics, not a lens; on the ci pinhole
//! scenes a SIMPLE_PINHOLE fit has the same reprojection errors and better camera centres.
//! For the same reason the nominal-focal test takes the residuals' sigma as at least
//! `tolerance_px`.

use crate::bundle::{BundleReport, IntrinsicsMode, Problem, refined_params};
use geometry::{Camera, CameraModel};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// One model tested.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModelTest {
    pub model: String,
    /// Constraints the model puts on the fitted one.
    pub constraints: usize,
    /// Wald statistic (chi-square with `constraints` degrees of freedom under the model).
    pub statistic: f64,
    /// `constraints * ln(observations)`.
    pub threshold: f64,
    /// RMS over the observed positions of what the model drops (px).
    pub effect_px: f64,
    pub accepted: bool,
}

/// The choice, as run.json records it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CameraModelChoice {
    pub fitted: String,
    pub chosen: String,
    /// Robust per-axis sigma of the observations the covariance was scaled by (px): the median
    /// reprojection error, corrected for the degrees of freedom the adjustment took.
    pub sigma_px: f64,
    pub observations: usize,
    /// The factor the covariance was inflated by, and the observations' count divided by, for
    /// the residuals' correlation between neighbouring observations of an image (1: none).
    pub correlation_inflation: f64,
    pub tests: Vec<ModelTest>,
    /// Whether the chosen model keeps the nominal focal length: the data do not show it wrong
    /// (a nadir block at one height without GCPs trades focal length against depth freely).
    pub nominal_focal: bool,
}

/// The models simpler than `m` that it contains, simplest first.
pub fn simpler_models(m: CameraModel) -> Vec<CameraModel> {
    let terms = |c: CameraModel| c.param_names().len();
    let contains = |c: CameraModel| {
        let d = distortion_terms(m);
        distortion_terms(c).iter().all(|t| d.contains(t))
            && (c.param_names().contains(&"f") || m.param_names().contains(&"fx"))
    };
    // `CameraModel::ALL` runs from the simplest up (SIMPLE_RADIAL after PINHOLE: both have two
    // free terms).
    CameraModel::ALL
        .iter()
        .copied()
        .filter(|&c| c != m && terms(c) < terms(m) && contains(c))
        .collect()
}

/// Distortion terms a model has, by their names in OPENCV's order (SIMPLE_RADIAL's `k` is k1).
fn distortion_terms(m: CameraModel) -> Vec<&'static str> {
    m.param_names()
        .iter()
        .filter(|n| !n.starts_with('f') && !n.starts_with('c'))
        .map(|&n| if n == "k" { "k1" } else { n })
        .collect()
}

/// Rows of the constraints `C theta = 0` that turn `fitted` into `target`, over the refined
/// parameters `refined` (indices into `fitted`'s parameters).
fn constraints(fitted: CameraModel, refined: &[usize], target: CameraModel) -> Vec<Vec<f64>> {
    let names = fitted.param_names();
    let at = |name: &str| {
        refined
            .iter()
            .position(|&k| names[k] == name || (name == "k1" && names[k] == "k"))
    };
    let mut rows = Vec::new();
    let single_focal = target.param_names().contains(&"f");
    if single_focal && let (Some(a), Some(b)) = (at("fx"), at("fy")) {
        let mut r = vec![0.0; refined.len()];
        r[a] = 1.0;
        r[b] = -1.0;
        rows.push(r);
    }
    let keep = distortion_terms(target);
    for d in distortion_terms(fitted) {
        if !keep.contains(&d)
            && let Some(a) = at(d)
        {
            let mut r = vec![0.0; refined.len()];
            r[a] = 1.0;
            rows.push(r);
        }
    }
    rows
}

/// `camera` in `target`: one focal length (the mean) where the target has one, the
/// distortion terms the target keeps, the principal point as it was.
pub fn convert(camera: &Camera, target: CameraModel) -> Camera {
    let names = camera.model.param_names();
    let get = |name: &str| {
        names
            .iter()
            .position(|&n| n == name || (name == "k1" && n == "k"))
            .map_or(0.0, |k| camera.params[k])
    };
    let (fx, fy) = camera.focal();
    let pp = camera.principal_point();
    let params: Vec<f64> = target
        .param_names()
        .iter()
        .map(|&n| match n {
            "f" => 0.5 * (fx + fy),
            "fx" => fx,
            "fy" => fy,
            "cx" => pp.x,
            "cy" => pp.y,
            "k" => get("k1"),
            other => get(other),
        })
        .collect();
    Camera::new(camera.id, target, camera.width, camera.height, params)
        .expect("a model's own parameter count")
}

/// RMS over `observed` (pixels of `camera`) of how far `simple` (its focal length scaled by
/// the best common factor) puts the same rays (px).
fn effect_px(camera: &Camera, simple: &Camera, observed: &[glam::DVec2]) -> f64 {
    let pp = camera.principal_point();
    let pairs: Vec<(glam::DVec2, glam::DVec2)> = observed
        .iter()
        .filter_map(|&x| {
            let ray = camera.cam_from_img(x).ok()?;
            let y = simple.img_from_cam(glam::DVec3::new(ray.x, ray.y, 1.0))?;
            Some((x - pp, y - pp))
        })
        .collect();
    if pairs.is_empty() {
        return 0.0;
    }
    let (ab, bb) = pairs.iter().fold((0.0, 0.0), |(ab, bb), (a, b)| {
        (ab + a.dot(*b), bb + b.length_squared())
    });
    let scale = if bb > 0.0 { ab / bb } else { 1.0 };
    (pairs
        .iter()
        .map(|(a, b)| (*a - *b * scale).length_squared())
        .sum::<f64>()
        / pairs.len() as f64)
        .sqrt()
}

/// Variance inflation of a statistic whose effect on the observations varies little over
/// `radius_px` (an intrinsic parameter), from the residuals' correlation between the
/// tie-point observations of one image less than `radius_px` apart: `1 + sum_i sum_(j near
/// i) r_i . r_j / sum_i |r_i|^2`, at least 1 (the effective sample size of correlated data,
/// Bretherton et al. 1999). Residuals are clipped at `clip_px` so that a blunder left in does
/// not dominate the sums. On uas-seed's 15-image block (aoi=50), where the wide refinement
/// patches of neighbouring points overlap, the true errors of fits 10-20 px apart correlate at
/// 0.33 and 20-40 px apart at 0.16; the residuals give a factor of 3.0 within 97 px. A smooth
/// systematic error the model leaves in the residuals (of the lens, the renderer, the matcher)
/// raises the factor too, as it should: it is evidence the tests must not count as noise.
pub fn residual_correlation_inflation(p: &Problem, radius_px: f64, clip_px: f64) -> f64 {
    if radius_px <= 0.0 {
        return 1.0;
    }
    let mut by_image: Vec<Vec<(glam::DVec2, glam::DVec2)>> = vec![Vec::new(); p.poses.len()];
    for ob in &p.observations {
        if p.point_sigma_px.contains_key(&ob.point) {
            continue;
        }
        let cam = &p.cameras[p.pose_camera[ob.image]];
        let Some(xy) = cam.img_from_cam(p.poses[ob.image].transform_point(p.points[ob.point]))
        else {
            continue;
        };
        let r = ob.xy - xy;
        let n = r.length();
        let r = if n > clip_px { r * (clip_px / n) } else { r };
        by_image[ob.image].push((ob.xy, r));
    }
    // Per image in parallel, summed in image order: the same total at any thread count.
    let sums: Vec<(f64, f64)> = by_image
        .par_iter()
        .map(|obs| neighbour_products(obs, radius_px))
        .collect();
    let (own, cross) = sums
        .iter()
        .fold((0.0, 0.0), |(a, b), &(o, c)| (a + o, b + c));
    if own <= 0.0 {
        return 1.0;
    }
    (1.0 + cross / own).max(1.0)
}

/// Over the (position, residual) pairs of one image: the sum of |r|^2, and of r_i . r_j over
/// the ordered pairs i != j closer than `radius_px` (found through a grid of that cell size).
fn neighbour_products(obs: &[(glam::DVec2, glam::DVec2)], radius_px: f64) -> (f64, f64) {
    let cell = |x: glam::DVec2| {
        (
            (x.x / radius_px).floor() as i64,
            (x.y / radius_px).floor() as i64,
        )
    };
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
    for (k, &(x, _)) in obs.iter().enumerate() {
        grid.entry(cell(x)).or_default().push(k);
    }
    let own = obs.iter().map(|(_, r)| r.length_squared()).sum();
    let mut cross = 0.0;
    for (k, &(x, r)) in obs.iter().enumerate() {
        let (cx, cy) = cell(x);
        let mut near = 0.0;
        for (dx, dy) in (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (dx, dy))) {
            for &j in grid.get(&(cx + dx, cy + dy)).map_or(&[][..], Vec::as_slice) {
                if j != k && (obs[j].0 - x).length() < radius_px {
                    near += r.dot(obs[j].1);
                }
            }
        }
        cross += near;
    }
    (own, cross)
}

/// Tests the simpler models for camera 0 of `p` (unless `simpler` is false), then the nominal
/// focal length, fitted under `mode` by the adjustment that gave `report`, which weighted the
/// observations by `weighted_sigma_px`; the covariance inflated for the residuals' correlation
/// within `correlation_radius_px` (0: none). `None` when nothing was refined or no covariance
/// is known.
pub fn choose(
    p: &Problem,
    report: &BundleReport,
    mode: IntrinsicsMode,
    (tolerance_px, weighted_sigma_px): (f64, f64),
    correlation_radius_px: f64,
    simpler: bool,
) -> Option<CameraModelChoice> {
    let camera = p.cameras.first()?;
    let cov = report.intrinsics_covariance.first()?.as_ref()?;
    let refined = refined_params(camera, mode);
    if refined.len() != cov.nrows() {
        return None;
    }
    let (sigma, n) = crate::bundle::residual_sigma_px(p, cov.nrows())?;
    let inflation = residual_correlation_inflation(p, correlation_radius_px, 3.0 * sigma);
    // The observations' effective number, for the Schwarz thresholds.
    let n_eff = (n as f64 / inflation).max(2.0);
    let observed: Vec<glam::DVec2> = p
        .observations
        .iter()
        .filter(|ob| p.pose_camera[ob.image] == 0)
        .map(|ob| ob.xy)
        .collect();
    let theta = DVector::from_iterator(refined.len(), refined.iter().map(|&k| camera.params[k]));
    let mut choice = CameraModelChoice {
        fitted: camera.model.name().to_string(),
        chosen: camera.model.name().to_string(),
        sigma_px: sigma,
        observations: n,
        correlation_inflation: inflation,
        tests: Vec::new(),
        nominal_focal: false,
    };
    // The Wald statistic of the constraints `rows theta = d`; the covariance is in units of the
    // weighting sigma, rescaled to the residuals' own.
    let wald = |rows: &[Vec<f64>], d: &[f64]| {
        let c = DMatrix::from_fn(rows.len(), refined.len(), |i, j| rows[i][j]);
        let ct = &c * &theta - DVector::from_column_slice(d);
        let v = &c * cov * c.transpose() * (sigma / weighted_sigma_px).powi(2) * inflation;
        v.cholesky()
            .map_or(f64::INFINITY, |ch| ct.dot(&ch.solve(&ct)))
    };
    let mut chosen_rows: Vec<Vec<f64>> = Vec::new();
    let targets = if simpler {
        simpler_models(camera.model)
    } else {
        Vec::new()
    };
    for target in targets {
        let rows = constraints(camera.model, &refined, target);
        if rows.is_empty() {
            continue;
        }
        let statistic = wald(&rows, &vec![0.0; rows.len()]);
        let threshold = rows.len() as f64 * n_eff.ln();
        let effect = effect_px(camera, &convert(camera, target), &observed);
        let accepted = statistic < threshold || effect < tolerance_px;
        choice.tests.push(ModelTest {
            model: target.name().to_string(),
            constraints: rows.len(),
            statistic,
            threshold,
            effect_px: effect,
            accepted,
        });
        if accepted {
            choice.chosen = target.name().to_string();
            chosen_rows = rows;
            break;
        }
    }
    if let Some(&(f0, prior_sigma)) = p.focal_priors.get(&0) {
        // Residuals below the tolerance are the renderer's and matcher's systematics, not white
        // noise; a focal length the data barely fix (a nadir block at one height) would be read
        // off them: repetitive-texture ci's free focal length sat 3.2 sigma (1.4 %) off the true
        // nominal one at sigma 0.018 px.
        let scale = (sigma.max(tolerance_px) / weighted_sigma_px).powi(2) * inflation;
        let test = nominal_focal_test(
            camera,
            &choice.chosen,
            &refined,
            (&theta, cov, scale),
            &chosen_rows,
            (f0, prior_sigma),
            n_eff,
        );
        choice.nominal_focal = test.accepted;
        choice.tests.push(test);
    }
    Some(choice)
}

/// The nominal focal length (the focal prior's centre `f0`) as one more constraint on the chosen
/// model's: every focal parameter equal to it. Judged on the data alone: the prior's
/// information (`1 / prior_sigma^2` on each focal parameter) is taken out of the adjustment's
/// covariance and estimate first, since a test on the posterior would find the prior's own
/// pull. The increase of the Wald statistic over the chosen model's is chi-square with one
/// degree of freedom per focal parameter; when the data alone cannot fix the intrinsics at all
/// (a nadir block at one height without GCPs trades focal length against depth freely) the
/// nominal focal length stands.
/// `fit`: the fitted refined parameters, their covariance in units of the weighting sigma, and
/// the factor to the residuals' own variance.
fn nominal_focal_test(
    camera: &Camera,
    chosen: &str,
    refined: &[usize],
    fit: (&DVector<f64>, &DMatrix<f64>, f64),
    chosen_rows: &[Vec<f64>],
    (f0, prior_sigma): (f64, f64),
    n_eff: f64,
) -> ModelTest {
    let (theta, cov, scale) = fit;
    let names = camera.model.param_names();
    let focal: Vec<usize> = (0..refined.len())
        .filter(|&j| names[refined[j]].starts_with('f'))
        .collect();
    let mut test = ModelTest {
        model: format!("{chosen} at the nominal focal length"),
        constraints: 0,
        statistic: 0.0,
        threshold: 0.0,
        effect_px: 0.0,
        accepted: !focal.is_empty(),
    };
    if focal.is_empty() {
        return test;
    }
    let k = refined.len();
    let Some(info) = cov.clone().cholesky().map(|c| c.inverse()) else {
        return test;
    };
    let mut prior = DMatrix::zeros(k, k);
    let mut pull = DVector::zeros(k);
    for &j in &focal {
        prior[(j, j)] = 1.0 / (prior_sigma * prior_sigma);
        pull[j] = f0 / (prior_sigma * prior_sigma);
    }
    // Without the prior's information the data may not hold the intrinsics at all.
    let Some(data) = (&info - &prior).cholesky() else {
        return test;
    };
    let theta_data = data.solve(&(&info * theta - pull));
    let cov_data = data.inverse() * scale;
    let wald = |rows: &[Vec<f64>], d: &[f64]| {
        if rows.is_empty() {
            return 0.0;
        }
        let c = DMatrix::from_fn(rows.len(), k, |i, j| rows[i][j]);
        let ct = &c * &theta_data - DVector::from_column_slice(d);
        let v = &c * &cov_data * c.transpose();
        v.cholesky()
            .map_or(f64::INFINITY, |ch| ct.dot(&ch.solve(&ct)))
    };
    // One row per focal length the chosen model has: its mean when it has one (fx = fy is
    // among its constraints already), else fx and fy each.
    let single = CameraModel::from_name(chosen).is_some_and(|m| m.param_names().contains(&"f"));
    let mut rows = chosen_rows.to_vec();
    let mut d = vec![0.0; rows.len()];
    if single {
        let mut r = vec![0.0; k];
        focal.iter().for_each(|&j| r[j] = 1.0 / focal.len() as f64);
        rows.push(r);
        d.push(f0);
    } else {
        for &j in &focal {
            let mut r = vec![0.0; k];
            r[j] = 1.0;
            rows.push(r);
            d.push(f0);
        }
    }
    let base = wald(chosen_rows, &vec![0.0; chosen_rows.len()]);
    let focal_rows = &rows[chosen_rows.len()..];
    test.statistic = if base.is_finite() {
        wald(&rows, &d) - base
    } else {
        wald(focal_rows, &d[chosen_rows.len()..])
    };
    test.constraints = rows.len() - chosen_rows.len();
    test.threshold = test.constraints as f64 * n_eff.ln();
    test.accepted = test.statistic < test.threshold;
    test
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bundle::{BundleOptions, Loss, bundle_adjust, synthetic_problem};

    /// The synthetic problem's observations with seeded Gaussian noise, re-rendered through
    /// `truth_camera`; adjusted as OPENCV (all terms), then the choice made.
    fn choose_for(truth_camera: Camera) -> CameraModelChoice {
        choose_in(truth_camera, Case::default())
    }

    /// How the synthetic problem is observed and judged.
    #[derive(Clone, Copy)]
    struct Case {
        /// The final adjustment's 5 % focal prior on this nominal focal length.
        nominal_px: Option<f64>,
        /// The cameras tilted about their x axes, alternately forwards and backwards.
        tilt_deg: f64,
        noise_px: f64,
        tolerance_px: f64,
        /// Every point twice, 2 mm apart, each twin's observations with the same noise (as two
        /// refined points whose patches overlap).
        twins: bool,
        correlation_radius_px: f64,
    }

    impl Default for Case {
        fn default() -> Self {
            Case {
                nominal_px: None,
                tilt_deg: 0.0,
                noise_px: 0.3,
                tolerance_px: 0.0,
                twins: false,
                correlation_radius_px: 0.0,
            }
        }
    }

    /// `choose_for` with a nominal focal length (and so its test) on views tilted `tilt_deg`,
    /// the observations' noise and the choice's tolerance in `(noise_px, tolerance_px)`.
    fn choose_with_nominal(
        truth_camera: Camera,
        nominal_px: Option<f64>,
        tilt_deg: f64,
        (noise_px, tolerance_px): (f64, f64),
    ) -> CameraModelChoice {
        let case = Case {
            nominal_px,
            tilt_deg,
            noise_px,
            tolerance_px,
            ..Case::default()
        };
        choose_in(truth_camera, case)
    }

    fn choose_in(truth_camera: Camera, case: Case) -> CameraModelChoice {
        let mut p = synthetic_problem();
        for (k, pose) in p.poses.iter_mut().enumerate() {
            let c = pose.camera_center();
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            pose.rotation =
                glam::DQuat::from_rotation_x((sign * case.tilt_deg).to_radians()) * pose.rotation;
            pose.translation = -(pose.rotation * c);
        }
        let mut s = 5u64;
        let mut gauss = || {
            let mut u = || crate::bundle::lcg(&mut s);
            let (a, b) = (u().max(1e-12), u());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        };
        let n_points = p.points.len();
        let project = |p: &Problem, image: usize, x: glam::DVec3| {
            truth_camera
                .img_from_cam(p.poses[image].transform_point(x))
                .unwrap()
        };
        let mut twins = Vec::new();
        for k in 0..p.observations.len() {
            let ob = p.observations[k];
            let noise = glam::DVec2::new(gauss(), gauss()) * case.noise_px;
            p.observations[k].xy = project(&p, ob.image, p.points[ob.point]) + noise;
            if case.twins {
                let x = p.points[ob.point] + glam::DVec3::new(0.002, 0.0, 0.0);
                let point = n_points + ob.point;
                let xy = project(&p, ob.image, x) + noise;
                twins.push(crate::bundle::Observation { point, xy, ..ob });
            }
        }
        if case.twins {
            let shifted: Vec<glam::DVec3> = p
                .points
                .iter()
                .map(|x| *x + glam::DVec3::new(0.002, 0.0, 0.0))
                .collect();
            p.points.extend(shifted);
            p.observations.extend(twins);
        }
        p.cameras[0] = convert(&truth_camera, CameraModel::OpenCv);
        p.fixed_poses[0] = true;
        p.fixed_translation = Some((1, 0));
        // The nominal focal length as the final adjustment gives it: a 5 % prior.
        if let Some(f0) = case.nominal_px {
            p.focal_priors.insert(0, (f0, 0.05 * f0));
        }
        let o = BundleOptions {
            intrinsics: IntrinsicsMode::All,
            loss: Loss::Trivial,
            ..Default::default()
        };
        let r = bundle_adjust(&mut p, &o);
        let (tolerance_px, radius_px) = (case.tolerance_px, case.correlation_radius_px);
        choose(
            &p,
            &r,
            IntrinsicsMode::All,
            (tolerance_px, 1.0),
            radius_px,
            true,
        )
        .expect("intrinsics were refined")
    }

    #[test]
    fn a_distortion_free_lens_gets_a_pinhole_and_a_distorted_one_keeps_its_terms() {
        // Tangential terms of 0.5 px at the corners (the synthetic problem's own, 0.07 px, are
        // below what 0.3 px noise on 1500 observations can show: RADIAL is the right answer
        // for them).
        let mut distorted = synthetic_problem().cameras[0].clone();
        distorted.params[6] = 0.003;
        distorted.params[7] = -0.002;
        let c = choose_for(distorted);
        assert_eq!(c.chosen, "OPENCV", "{c:?}");
        // Radial only: RADIAL, not SIMPLE_RADIAL (k2 is there) nor OPENCV.
        let mut radial = convert(&synthetic_problem().cameras[0], CameraModel::Radial);
        radial.params[3] = -0.05;
        radial.params[4] = 0.01;
        let c = choose_for(radial);
        assert_eq!(c.chosen, "RADIAL", "{c:?}");
        let pinhole = convert(&synthetic_problem().cameras[0], CameraModel::SimplePinhole);
        let c = choose_for(pinhole);
        assert_eq!(c.chosen, "SIMPLE_PINHOLE", "{c:?}");
        assert!((c.sigma_px - 0.3).abs() < 0.05, "{c:?}");
    }

    #[test]
    fn the_nominal_focal_length_is_kept_unless_the_data_reject_it() {
        let pinhole = convert(&synthetic_problem().cameras[0], CameraModel::SimplePinhole);
        // Nadir views with only one camera's x held: a vertical stretch of the block with the
        // focal length is a gauge freedom, so even a label 10 % off stands (and the adjustment
        // stays at it).
        let c = choose_with_nominal(pinhole.clone(), Some(990.0), 0.0, (0.3, 0.0));
        assert!(c.nominal_focal, "{c:?}");
        // Views tilted 10 degrees fore and aft show a label 3 % off, and keep the true one.
        let c = choose_with_nominal(pinhole.clone(), Some(900.0), 10.0, (0.3, 0.0));
        assert!(c.nominal_focal, "{c:?}");
        let c = choose_with_nominal(pinhole, Some(927.0), 10.0, (0.3, 0.0));
        assert!(!c.nominal_focal, "{c:?}");
        assert_eq!(c.chosen, "SIMPLE_PINHOLE");
        let last = c.tests.last().unwrap();
        assert!(
            last.model.contains("nominal") && last.statistic > last.threshold,
            "{c:?}"
        );
    }

    /// Residuals far below the tolerance do not reject the nominal focal length on their own:
    /// at 0.01 px a label 0.4 px off is rejected by the bare test, and stands with the 0.1 px
    /// floor (systematics at the tolerance's level would move the focal length as far).
    #[test]
    fn the_nominal_focal_test_does_not_trust_residuals_below_the_tolerance() {
        let pinhole = convert(&synthetic_problem().cameras[0], CameraModel::SimplePinhole);
        let bare = choose_with_nominal(pinhole.clone(), Some(900.4), 10.0, (0.01, 0.0));
        assert!(!bare.nominal_focal, "{bare:?}");
        let floored = choose_with_nominal(pinhole.clone(), Some(900.4), 10.0, (0.01, 0.1));
        assert!(floored.nominal_focal, "{floored:?}");
        // A label 3 % off is still rejected with the floor.
        let off = choose_with_nominal(pinhole, Some(927.0), 10.0, (0.01, 0.1));
        assert!(!off.nominal_focal, "{off:?}");
    }

    /// The same observation counted twice is not twice the evidence: with every point and its
    /// noise doubled the adjustment's covariance halves and the nominal focal length's statistic
    /// doubles, unless the residuals' correlation is allowed for, which finds the factor of 2
    /// and gives the single points' statistic back. Independent observations show none.
    #[test]
    fn observations_that_share_their_errors_count_once() {
        let pinhole = convert(&synthetic_problem().cameras[0], CameraModel::SimplePinhole);
        let case = Case {
            nominal_px: Some(903.0),
            tilt_deg: 10.0,
            correlation_radius_px: 5.0,
            ..Case::default()
        };
        let statistic = |c: &CameraModelChoice| c.tests.last().unwrap().statistic;
        let single = choose_in(pinhole.clone(), case);
        assert!(
            (single.correlation_inflation - 1.0).abs() < 0.1,
            "{single:?}"
        );
        let twins = Case {
            twins: true,
            ..case
        };
        let counted = choose_in(pinhole.clone(), twins);
        assert!(
            (counted.correlation_inflation - 2.0).abs() < 0.1,
            "{counted:?}"
        );
        let ratio = statistic(&counted) / statistic(&single);
        assert!((ratio - 1.0).abs() < 0.15, "{ratio} {single:?} {counted:?}");
        // Every test alike: the simpler models' statistics and all thresholds as the singles'.
        for (a, b) in single.tests.iter().zip(&counted.tests) {
            assert!(
                (b.threshold / a.threshold - 1.0).abs() < 0.02,
                "{a:?} {b:?}"
            );
            assert!(
                (b.statistic / a.statistic - 1.0).abs() < 0.15,
                "{a:?} {b:?}"
            );
        }
        let uncounted = Case {
            correlation_radius_px: 0.0,
            ..twins
        };
        let uncounted = choose_in(pinhole, uncounted);
        assert_eq!(uncounted.correlation_inflation, 1.0);
        let ratio = statistic(&uncounted) / statistic(&single);
        assert!(
            (ratio - 2.0).abs() < 0.3,
            "{ratio} {single:?} {uncounted:?}"
        );
    }

    /// The grid finds every pair closer than the radius, across cell borders too: the same
    /// sums as over all pairs, on seeded points about as far apart as the radius.
    #[test]
    fn neighbour_products_are_those_of_every_close_pair() {
        let mut s = 11u64;
        let mut u = || crate::bundle::lcg(&mut s);
        let obs: Vec<(glam::DVec2, glam::DVec2)> = (0..400)
            .map(|_| {
                let x = glam::DVec2::new(u() * 200.0, u() * 200.0);
                (x, glam::DVec2::new(u() - 0.5 + x.x / 400.0, u() - 0.5))
            })
            .collect();
        let radius = 10.0;
        let (own, cross) = neighbour_products(&obs, radius);
        let brute: f64 = obs
            .iter()
            .enumerate()
            .flat_map(|(k, a)| obs.iter().enumerate().map(move |(j, b)| (k, a, j, b)))
            .filter(|(k, a, j, b)| k != j && (a.0 - b.0).length() < radius)
            .map(|(_, a, _, b)| a.1.dot(b.1))
            .sum();
        let own_brute: f64 = obs.iter().map(|(_, r)| r.length_squared()).sum();
        assert!((own - own_brute).abs() < 1e-9 && (cross - brute).abs() < 1e-9);
        // The residuals' x trend over the image makes close pairs alike.
        assert!(cross > 0.0, "{cross}");
    }

    #[test]
    fn the_effect_of_dropped_terms_is_measured_at_the_observations() {
        // A tangential term of 2e-5 moves the synthetic observations by thousandths of a pixel;
        // k1 = -0.03 by about one pixel after the best focal length took what it could.
        let mut cam = synthetic_problem().cameras[0].clone();
        cam.params[4] = 0.0;
        cam.params[5] = 0.0;
        cam.params[6] = 2e-5;
        cam.params[7] = 0.0;
        let observed: Vec<glam::DVec2> = synthetic_problem()
            .observations
            .iter()
            .map(|o| o.xy)
            .collect();
        let e = effect_px(&cam, &convert(&cam, CameraModel::SimplePinhole), &observed);
        assert!(e > 1e-4 && e < 0.01, "{e}");
        let mut big = cam.clone();
        big.params[4] = -0.03;
        let e = effect_px(&big, &convert(&big, CameraModel::SimplePinhole), &observed);
        assert!(e > 0.5 && e < 2.0, "{e}");
    }

    #[test]
    fn conversion_keeps_the_terms_the_target_has() {
        let cam = synthetic_problem().cameras[0].clone();
        let r = convert(&cam, CameraModel::SimpleRadial);
        assert_eq!(r.params, vec![900.0, 500.0, 400.0, -0.03]);
        assert_eq!(
            simpler_models(CameraModel::Radial),
            vec![CameraModel::SimplePinhole, CameraModel::SimpleRadial]
        );
        assert_eq!(simpler_models(CameraModel::OpenCv).len(), 4);
        assert!(simpler_models(CameraModel::SimplePinhole).is_empty());
    }
}
