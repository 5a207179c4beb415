//! The observations linearised at the current estimate: where each unknown sits in the
//! camera vector, the cost, each observation's whitened residual and Jacobians, and the
//! observations grouped by point and by image.

use super::problem::{BundleOptions, IntrinsicsMode, Loss, Problem, refined_params};
use glam::{DMat3, DVec3};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// Most refined intrinsics of one camera (FULL_OPENCV has 12 parameters).
pub(super) const MAX_K: usize = 12;
pub(super) type Mat2x6 = nalgebra::SMatrix<f64, 2, 6>;
pub(super) type Mat2xK = nalgebra::SMatrix<f64, 2, MAX_K>;
pub(super) type Mat6 = nalgebra::SMatrix<f64, 6, 6>;
pub(super) type Mat6x3 = nalgebra::SMatrix<f64, 6, 3>;
pub(super) type Mat6xK = nalgebra::SMatrix<f64, 6, MAX_K>;
pub(super) type MatKx3 = nalgebra::SMatrix<f64, MAX_K, 3>;
pub(super) type MatK = nalgebra::SMatrix<f64, MAX_K, MAX_K>;
pub(super) type Vec6 = nalgebra::SVector<f64, 6>;
pub(super) type VecK = nalgebra::SVector<f64, MAX_K>;

/// Observations per chunk of the parallel passes. Fixed, so that every sum is taken in the
/// same order at any thread count (byte-identical output).
pub(super) const CHUNK: usize = 2048;

/// The cross-product matrix: `skew(v) x = v x x`.
pub(super) fn skew(v: DVec3) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// A glam 3 x 3 matrix as nalgebra's.
pub(super) fn m3(m: DMat3) -> Matrix3<f64> {
    Matrix3::from_column_slice(&m.to_cols_array())
}

/// A projection's d(pixel)/d(camera-frame point), as a 2 x 3 matrix.
pub(super) fn d_point(pr: &geometry::Projection) -> nalgebra::Matrix2x3<f64> {
    let [a, b] = pr.d_xy_d_point;
    nalgebra::Matrix2x3::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// A glam vector as nalgebra's.
pub(super) fn v3(v: DVec3) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// Where the adjusted unknowns sit in the camera vector: each free pose's six, then each
/// refined camera's intrinsics.
pub(super) struct Layout {
    /// Per image, the offset of its pose (rotation, translation); `None` when held.
    pub(super) pose_offset: Vec<Option<usize>>,
    /// Per camera, the offset of its refined intrinsics; `None` when none are refined.
    pub(super) camera_offset: Vec<Option<usize>>,
    /// Per camera, the indices of its refined parameters (`refined_params`).
    pub(super) camera_params: Vec<Vec<usize>>,
    /// The offset of the GNSS shift's three unknowns, when it is adjusted.
    pub(super) shift_offset: Option<usize>,
    /// Unknowns of the reduced camera system.
    pub(super) size: usize,
}

impl Layout {
    /// Whether camera `ci` has refined intrinsics.
    pub(super) fn refines_camera(&self, ci: usize) -> bool {
        self.camera_offset[ci].is_some()
    }

    /// Whether any camera has refined intrinsics.
    pub(super) fn refines_intrinsics(&self) -> bool {
        self.camera_offset.iter().any(Option::is_some)
    }
}

/// The layout of `p`'s unknowns with intrinsics refined as `mode` says.
pub(super) fn layout(p: &Problem, mode: IntrinsicsMode) -> Layout {
    let mut size = 0;
    let pose_offset = p
        .fixed_poses
        .iter()
        .map(|f| {
            (!f).then(|| {
                size += 6;
                size - 6
            })
        })
        .collect();
    let camera_params: Vec<Vec<usize>> =
        p.cameras.iter().map(|c| refined_params(c, mode)).collect();
    let camera_offset = camera_params
        .iter()
        .map(|k| {
            (!k.is_empty()).then(|| {
                size += k.len();
                size - k.len()
            })
        })
        .collect();
    let shift_offset = (p.gnss_shift.is_some() && !p.position_priors.is_empty()).then(|| {
        size += 3;
        size - 3
    });
    Layout {
        pose_offset,
        camera_offset,
        camera_params,
        shift_offset,
        size,
    }
}

/// Cost (0.5 sum of rho) and the sum of squared reprojection errors (px^2).
pub(super) fn cost(p: &Problem, o: &BundleOptions) -> (f64, f64, usize) {
    // Chunked partial sums, added in chunk order: the same total at any thread count.
    let partial: Vec<(f64, f64, usize)> = p
        .observations
        .par_chunks(CHUNK)
        .map(|chunk| {
            let (mut c, mut sq, mut n) = (0.0, 0.0, 0);
            for ob in chunk {
                let cam = &p.cameras[p.pose_camera[ob.image]];
                let pc = p.poses[ob.image].transform_point(p.points[ob.point]);
                match cam.img_from_cam(pc) {
                    Some(xy) => {
                        let e2 = (xy - ob.xy).length_squared();
                        sq += e2;
                        n += 1;
                        let sigma = p.sigma_px(ob.point, o);
                        c += 0.5 * o.loss.eval(e2 / (sigma * sigma)).0;
                    }
                    // A point behind a camera costs like a large outlier.
                    None => c += 0.5 * o.loss.eval(1e6).0,
                }
            }
            (c, sq, n)
        })
        .collect();
    let (mut c, mut sq, mut n) = (0.0, 0.0, 0);
    for (pc, psq, pn) in partial {
        c += pc;
        sq += psq;
        n += pn;
    }
    for (i, prior) in &p.position_priors {
        let r = p.prior_residual(*i, prior);
        c += 0.5 * o.prior_loss.eval(r.length_squared()).0;
    }
    if let Some(s) = &p.gnss_shift {
        c += 0.5 * (s.shift_m / s.prior_sigma_m).length_squared();
    }
    for (i, (x0, s)) in &p.point_priors {
        c += 0.5 * ((p.points[*i] - *x0) / *s).length_squared();
    }
    for (ci, (f0, s)) in &p.focal_priors {
        let cam = &p.cameras[*ci];
        for (k, name) in cam.model.param_names().iter().enumerate() {
            if name.starts_with('f') {
                c += 0.5 * ((cam.params[k] - f0) / s).powi(2);
            }
        }
    }
    (c, sq, n)
}

/// One observation linearised at the current estimate (residual and Jacobians whitened by
/// the observation sigma; `wgt` the robust loss's IRLS weight).
#[derive(Clone, Copy)]
pub(super) struct Lin {
    pub(super) valid: bool,
    pub(super) r: nalgebra::Vector2<f64>,
    pub(super) wgt: f64,
    /// d r / d (rotation, translation) of the image's pose (zero when the pose is held).
    pub(super) j_pose: Mat2x6,
    /// d r / d (refined intrinsics), the first `k` columns.
    pub(super) j_intr: Mat2xK,
    /// d r / d point.
    pub(super) j_point: nalgebra::Matrix2x3<f64>,
    /// The camera-point blocks of J^T w J: pose-point and intrinsics-point.
    pub(super) w_pose: Mat6x3,
    pub(super) w_intr: MatKx3,
}

/// Observation indices grouped by a key (points or images), in observation order.
pub(super) struct Groups {
    start: Vec<usize>,
    items: Vec<usize>,
}

impl Groups {
    pub(super) fn new(n: usize, keys: impl Iterator<Item = usize> + Clone) -> Groups {
        let mut start = vec![0usize; n + 1];
        for k in keys.clone() {
            start[k + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut items = vec![0; start[n]];
        for (o, k) in keys.enumerate() {
            items[fill[k]] = o;
            fill[k] += 1;
        }
        Groups { start, items }
    }

    pub(super) fn of(&self, k: usize) -> &[usize] {
        &self.items[self.start[k]..self.start[k + 1]]
    }
}

/// Linearises every observation (in parallel, in order).
/// Into `lins`, whose buffer is reused: at some 800 bytes an observation a fresh one per
/// iteration is tens of MB the kernel must map and zero each time (39 % of the page faults of
/// a uas-seed standard run).
pub(super) fn linearise(p: &Problem, lay: &Layout, o: &BundleOptions, lins: &mut Vec<Lin>) {
    p.observations
        .par_iter()
        .with_min_len(CHUNK)
        .map(|ob| {
            let inv_sigma = 1.0 / p.sigma_px(ob.point, o);
            let ci = p.pose_camera[ob.image];
            let cam = &p.cameras[ci];
            let pose = &p.poses[ob.image];
            let pc = pose.transform_point(p.points[ob.point]);
            let mut lin = Lin {
                valid: false,
                r: nalgebra::Vector2::zeros(),
                wgt: 0.0,
                j_pose: Mat2x6::zeros(),
                j_intr: Mat2xK::zeros(),
                j_point: nalgebra::Matrix2x3::zeros(),
                w_pose: Mat6x3::zeros(),
                w_intr: MatKx3::zeros(),
            };
            let Some(pr) = cam.project_with_jacobians(pc) else {
                return lin;
            };
            let r = (pr.xy - ob.xy) * inv_sigma;
            let (_, wgt) = o.loss.eval(r.length_squared());
            let dp = d_point(&pr) * inv_sigma;
            lin.valid = true;
            lin.r = nalgebra::Vector2::new(r.x, r.y);
            lin.wgt = wgt;
            lin.j_point = dp * m3(pose.rotation_matrix());
            if lay.pose_offset[ob.image].is_some() {
                let jw = dp * (-skew(pc - pose.translation));
                lin.j_pose.fixed_view_mut::<2, 3>(0, 0).copy_from(&jw);
                lin.j_pose.fixed_view_mut::<2, 3>(0, 3).copy_from(&dp);
                if let Some((img, axis)) = p.fixed_translation
                    && img == ob.image
                {
                    lin.j_pose.column_mut(3 + axis).fill(0.0);
                }
                lin.w_pose = lin.j_pose.transpose() * lin.j_point * wgt;
            }
            if lay.camera_offset[ci].is_some() {
                for (c, &k) in lay.camera_params[ci].iter().enumerate() {
                    lin.j_intr[(0, c)] = pr.d_xy_d_params[k].x * inv_sigma;
                    lin.j_intr[(1, c)] = pr.d_xy_d_params[k].y * inv_sigma;
                }
                lin.w_intr = lin.j_intr.transpose() * lin.j_point * wgt;
            }
            lin
        })
        .collect_into_vec(lins);
}

/// An iteration's linearisation and what every pass over it reads.
#[derive(Clone, Copy)]
pub(super) struct Linearised<'a> {
    pub(super) p: &'a Problem,
    pub(super) lay: &'a Layout,
    /// The GNSS priors' robust loss (`BundleOptions::prior_loss`).
    pub(super) prior_loss: Loss,
    /// Per observation, in observation order.
    pub(super) lins: &'a [Lin],
    pub(super) by_point: &'a Groups,
    pub(super) by_image: &'a Groups,
}
