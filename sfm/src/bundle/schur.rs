//! The normal equations of an iteration and the Schur complement that eliminates the points:
//! the camera side (pose and intrinsics blocks, gradients, priors), the point blocks, the
//! points' part `W V^-1 W^T` of the reduced camera system, and the back-substitution.
//!
//! Camera rows are summed per image in parallel (each image's pose rows from the points it
//! sees) and intrinsics rows in fixed chunks added in chunk order, so no sum depends on the
//! thread count.

use super::factor::Factor;
use super::linearise::{
    CHUNK, Linearised, MAX_K, Mat6, Mat6x3, Mat6xK, MatK, MatKx3, Vec6, VecK, m3, skew, v3,
};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// The camera side of the normal equations before the points are eliminated: per image the
/// pose block, its coupling to its camera's intrinsics and the gradient; per camera the
/// intrinsics block and gradient (priors included).
pub(super) struct CameraSide {
    pose: Vec<Mat6>,
    pose_intr: Vec<Mat6xK>,
    g_pose: Vec<Vec6>,
    intr: Vec<MatK>,
    g_intr: Vec<VecK>,
    /// Per image, its pose's coupling to the GNSS shift (through its fix).
    pose_shift: Vec<Mat6x3>,
    /// The GNSS shift's block and gradient (its prior included).
    shift: Matrix3<f64>,
    g_shift: Vector3<f64>,
}

impl CameraSide {
    pub(super) fn new(obs: Linearised) -> CameraSide {
        let mut side = CameraSide::of_poses(obs);
        if obs.lay.refines_intrinsics() {
            side.add_intrinsics(obs);
        }
        side.add_position_priors(obs);
        side.add_focal_priors(obs);
        side
    }

    /// The pose blocks, their intrinsics couplings and gradients, per image in parallel; the
    /// intrinsics blocks zero.
    fn of_poses(obs: Linearised) -> CameraSide {
        let Linearised {
            p,
            lay,
            lins,
            by_image,
            ..
        } = obs;
        let per_image: Vec<(Mat6, Mat6xK, Vec6)> = (0..p.poses.len())
            .into_par_iter()
            .map(|i| {
                let (mut h, mut hk, mut g) = (Mat6::zeros(), Mat6xK::zeros(), Vec6::zeros());
                if lay.pose_offset[i].is_none() {
                    return (h, hk, g);
                }
                for &ob in by_image.of(i) {
                    let l = &lins[ob];
                    if !l.valid {
                        continue;
                    }
                    h += l.j_pose.transpose() * l.j_pose * l.wgt;
                    g += l.j_pose.transpose() * l.r * l.wgt;
                    if lay.camera_offset[p.pose_camera[i]].is_some() {
                        hk += l.j_pose.transpose() * l.j_intr * l.wgt;
                    }
                }
                (h, hk, g)
            })
            .collect();
        CameraSide {
            pose: per_image.iter().map(|x| x.0).collect(),
            pose_intr: per_image.iter().map(|x| x.1).collect(),
            g_pose: per_image.iter().map(|x| x.2).collect(),
            intr: vec![MatK::zeros(); p.cameras.len()],
            g_intr: vec![VecK::zeros(); p.cameras.len()],
            pose_shift: vec![Mat6x3::zeros(); p.poses.len()],
            shift: Matrix3::zeros(),
            g_shift: Vector3::zeros(),
        }
    }

    /// The intrinsics blocks and gradients: chunked partial sums, added in chunk order.
    fn add_intrinsics(&mut self, obs: Linearised) {
        let Linearised { p, lay, lins, .. } = obs;
        let partial: Vec<Vec<(MatK, VecK)>> = lins
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(c, chunk)| {
                let mut acc = vec![(MatK::zeros(), VecK::zeros()); p.cameras.len()];
                for (k, l) in chunk.iter().enumerate() {
                    let ci = p.pose_camera[p.observations[c * CHUNK + k].image];
                    if l.valid && lay.camera_offset[ci].is_some() {
                        acc[ci].0 += l.j_intr.transpose() * l.j_intr * l.wgt;
                        acc[ci].1 += l.j_intr.transpose() * l.r * l.wgt;
                    }
                }
                acc
            })
            .collect();
        for acc in partial {
            for (ci, (h, g)) in acc.into_iter().enumerate() {
                self.intr[ci] += h;
                self.g_intr[ci] += g;
            }
        }
    }

    /// The GNSS priors on the adjusted images' camera centres, and on the shift they share
    /// when it is adjusted (with its own prior).
    fn add_position_priors(&mut self, obs: Linearised) {
        let Linearised {
            p, lay, prior_loss, ..
        } = obs;
        let shifted = lay.shift_offset.is_some();
        for (i, prior) in &p.position_priors {
            let free = lay.pose_offset[*i].is_some();
            if !free && !shifted {
                continue;
            }
            let pose = &p.poses[*i];
            let white = p.prior_residual(*i, prior);
            let r = v3(white);
            // Rows whitened by each axis's sigma; the whole fix weighted by the robust loss.
            let inv = nalgebra::Matrix3::from_diagonal(&v3(prior.sigma_m.recip()));
            let (_, w) = prior_loss.eval(white.length_squared());
            if shifted {
                // d r / d shift = inv.
                self.shift += w * inv * inv;
                self.g_shift += w * inv * r;
            }
            if !free {
                continue;
            }
            let rt = m3(pose.rotation_matrix()).transpose();
            let jw = -(inv * rt * skew(pose.translation));
            let mut jt = -(inv * rt);
            if let Some((img, axis)) = p.fixed_translation
                && img == *i
            {
                jt.column_mut(axis).fill(0.0);
            }
            let mut j = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(&jw);
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&jt);
            self.pose[*i] += w * (j.transpose() * j);
            self.g_pose[*i] += w * (j.transpose() * r);
            if shifted {
                self.pose_shift[*i] += w * (j.transpose() * inv);
            }
        }
        if let (true, Some(s)) = (shifted, &p.gnss_shift) {
            let prior = v3(s.prior_sigma_m.recip());
            self.shift += nalgebra::Matrix3::from_diagonal(&prior.component_mul(&prior));
            self.g_shift += v3(s.shift_m).component_mul(&prior.component_mul(&prior));
        }
    }

    /// The priors on the refined cameras' focal lengths.
    fn add_focal_priors(&mut self, obs: Linearised) {
        let Linearised { p, lay, .. } = obs;
        for (ci, (f0, s)) in &p.focal_priors {
            if lay.camera_offset[*ci].is_none() {
                continue;
            }
            let names = p.cameras[*ci].model.param_names();
            for (c, &k) in lay.camera_params[*ci].iter().enumerate() {
                if names[k].starts_with('f') {
                    self.intr[*ci][(c, c)] += 1.0 / (s * s);
                    self.g_intr[*ci][c] += (p.cameras[*ci].params[k] - f0) / (s * s);
                }
            }
        }
    }

    /// Calls `f(row, column, value)` for every entry of the undamped camera Hessian (block
    /// diagonal: poses, their coupling to their camera's intrinsics, the intrinsics).
    pub(super) fn hessian_entries(&self, obs: Linearised, f: &mut dyn FnMut(usize, usize, f64)) {
        let Linearised { p, lay, .. } = obs;
        for (i, off) in lay.pose_offset.iter().enumerate() {
            let Some(a) = *off else { continue };
            for r in 0..6 {
                for c in 0..6 {
                    f(a + r, a + c, self.pose[i][(r, c)]);
                }
            }
            let ci = p.pose_camera[i];
            if let Some(co) = lay.camera_offset[ci] {
                for r in 0..6 {
                    for c in 0..lay.camera_params[ci].len() {
                        let v = self.pose_intr[i][(r, c)];
                        f(a + r, co + c, v);
                        f(co + c, a + r, v);
                    }
                }
            }
        }
        for (ci, off) in lay.camera_offset.iter().enumerate() {
            let Some(co) = *off else { continue };
            let k = lay.camera_params[ci].len();
            for r in 0..k {
                for c in 0..k {
                    f(co + r, co + c, self.intr[ci][(r, c)]);
                }
            }
        }
        let Some(so) = lay.shift_offset else { return };
        for (i, off) in lay.pose_offset.iter().enumerate() {
            let Some(a) = *off else { continue };
            if !p.position_priors.contains_key(&i) {
                continue;
            }
            for r in 0..6 {
                for c in 0..3 {
                    let v = self.pose_shift[i][(r, c)];
                    f(a + r, so + c, v);
                    f(so + c, a + r, v);
                }
            }
        }
        for r in 0..3 {
            for c in 0..3 {
                f(so + r, so + c, self.shift[(r, c)]);
            }
        }
    }

    /// The gradient on the camera rows.
    fn gradient(&self, obs: Linearised) -> DVector<f64> {
        let lay = obs.lay;
        let mut gc = DVector::<f64>::zeros(lay.size);
        for (i, off) in lay.pose_offset.iter().enumerate() {
            let Some(a) = *off else { continue };
            gc.fixed_rows_mut::<6>(a).copy_from(&self.g_pose[i]);
        }
        for (ci, off) in lay.camera_offset.iter().enumerate() {
            let Some(c) = *off else { continue };
            let k = lay.camera_params[ci].len();
            gc.rows_mut(c, k).copy_from(&self.g_intr[ci].rows(0, k));
        }
        if let Some(so) = lay.shift_offset {
            gc.fixed_rows_mut::<3>(so).copy_from(&self.g_shift);
        }
        gc
    }
}

/// The normal equations of one iteration, points not yet eliminated: what every damping
/// tried reuses.
pub(super) struct NormalEquations<'a> {
    pub(super) obs: Linearised<'a>,
    pub(super) side: CameraSide,
    /// Per point, its 3 x 3 block and gradient (surveyed-point priors included).
    pub(super) point_blocks: Vec<(Matrix3<f64>, Vector3<f64>)>,
    /// The gradient on the camera rows.
    pub(super) gc: DVector<f64>,
    /// The undamped camera Hessian, dense; `None` when the reduced system is factored sparse.
    pub(super) hcc: Option<DMatrix<f64>>,
}

impl<'a> NormalEquations<'a> {
    /// The normal equations at `obs`; the camera Hessian kept dense unless the reduced
    /// system has more than `sparse_above` unknowns.
    pub(super) fn new(obs: Linearised<'a>, sparse_above: usize) -> NormalEquations<'a> {
        let side = CameraSide::new(obs);
        let point_blocks = point_blocks(obs);
        let nc = obs.lay.size;
        let hcc = (nc <= sparse_above).then(|| {
            let mut hcc = DMatrix::<f64>::zeros(nc, nc);
            side.hessian_entries(obs, &mut |r, c, v| hcc[(r, c)] = v);
            hcc
        });
        let gc = side.gradient(obs);
        NormalEquations {
            obs,
            side,
            point_blocks,
            gc,
            hcc,
        }
    }

    /// Solves the damped system [A W; W^T V] [dc; dp] = -[gc; gp] through the factored
    /// reduced camera system `chol` and the damped point inverses `vinv`.
    pub(super) fn solve(
        &self,
        chol: &Factor,
        vinv: &[Option<Matrix3<f64>>],
    ) -> (DVector<f64>, Vec<Vector3<f64>>) {
        let npts = self.obs.p.points.len();
        let bc = -&self.gc;
        let bp: Vec<Vector3<f64>> = self.point_blocks.iter().map(|(_, g)| -g).collect();
        let vb: Vec<Vector3<f64>> = bp
            .iter()
            .zip(vinv)
            .map(|(b, vi)| vi.map_or(Vector3::zeros(), |vi| vi * b))
            .collect();
        let dc = chol.solve(&(bc - w_times(self.obs, &vb)));
        let wt = wt_times(self.obs, &dc);
        let dp: Vec<Vector3<f64>> = (0..npts)
            .map(|pi| vinv[pi].map_or(Vector3::zeros(), |vi| vi * (bp[pi] - wt[pi])))
            .collect();
        (dc, dp)
    }
}

/// Point blocks and gradients (observations, then the surveyed-point priors).
fn point_blocks(obs: Linearised) -> Vec<(Matrix3<f64>, Vector3<f64>)> {
    let Linearised {
        p, lins, by_point, ..
    } = obs;
    let mut point_blocks: Vec<(Matrix3<f64>, Vector3<f64>)> = (0..p.points.len())
        .into_par_iter()
        .with_min_len(256)
        .map(|pi| {
            let (mut h, mut g) = (Matrix3::zeros(), Vector3::zeros());
            for &ob in by_point.of(pi) {
                let l = &lins[ob];
                if l.valid {
                    h += l.j_point.transpose() * l.j_point * l.wgt;
                    g += l.j_point.transpose() * l.r * l.wgt;
                }
            }
            (h, g)
        })
        .collect();
    for (i, (x0, s)) in &p.point_priors {
        point_blocks[*i].0 += Matrix3::identity() / (s * s);
        point_blocks[*i].1 += v3((p.points[*i] - *x0) / (s * s));
    }
    point_blocks
}

/// Inverses of the point blocks damped by `lambda` (None: singular, the point stays).
pub(super) fn damped_point_inverses(
    point_blocks: &[(Matrix3<f64>, Vector3<f64>)],
    lambda: f64,
) -> Vec<Option<Matrix3<f64>>> {
    point_blocks
        .par_iter()
        .with_min_len(256)
        .map(|(h, _)| {
            let mut v = *h;
            for k in 0..3 {
                v[(k, k)] += lambda * h[(k, k)].max(1e-9);
            }
            v.try_inverse()
        })
        .collect()
}

/// One image's row of `W V^-1 W^T`: its pose against every adjusted pose its points see at or
/// before its own in the layout (the lower triangle: the system is symmetric, and both
/// factorisations read only that) and against every refined camera they see, by image and by
/// camera.
pub(super) type PoseRow = (BTreeMap<usize, Mat6>, BTreeMap<usize, Mat6xK>);

/// The points' part `W V^-1 W^T` of the reduced camera system, by block.
pub(super) struct PointsPart {
    /// Per image (empty for a held pose).
    pub(super) pose_rows: Vec<PoseRow>,
    /// Intrinsics against intrinsics, by camera pair.
    pub(super) intr_rows: BTreeMap<(usize, usize), MatK>,
}

impl PointsPart {
    pub(super) fn new(obs: Linearised, vinv: &[Option<Matrix3<f64>>]) -> PointsPart {
        let sums = intrinsics_sums(obs, vinv);
        PointsPart {
            pose_rows: pose_rows(obs, vinv, &sums),
            intr_rows: if obs.lay.refines_intrinsics() {
                intrinsics_rows(obs, vinv, &sums)
            } else {
                BTreeMap::new()
            },
        }
    }
}

/// Per point, the sum of its valid observations' `W` intrinsics blocks per refined camera:
/// a point's couplings to the intrinsics are these sums times its `V^-1`, so each costs one
/// product per camera rather than one per pair of observations (a shared camera's 12-wide
/// blocks made the pairs cost six times the poses' own).
fn intrinsics_sums(obs: Linearised, vinv: &[Option<Matrix3<f64>>]) -> Vec<Vec<(usize, MatKx3)>> {
    let Linearised {
        p,
        lay,
        lins,
        by_point,
        ..
    } = obs;
    if !lay.refines_intrinsics() {
        return Vec::new();
    }
    (0..p.points.len())
        .into_par_iter()
        .map(|pi| {
            let mut sums: Vec<(usize, MatKx3)> = Vec::new();
            if vinv[pi].is_none() {
                return sums;
            }
            for &ob in by_point.of(pi) {
                let c = p.pose_camera[p.observations[ob].image];
                if !lins[ob].valid || !lay.refines_camera(c) {
                    continue;
                }
                match sums.iter_mut().find(|(c2, _)| *c2 == c) {
                    Some((_, s)) => *s += lins[ob].w_intr,
                    None => sums.push((c, lins[ob].w_intr)),
                }
            }
            sums
        })
        .collect()
}

/// Pose rows: each image's blocks against every image and camera its points see.
fn pose_rows(
    obs: Linearised,
    vinv: &[Option<Matrix3<f64>>],
    sums: &[Vec<(usize, MatKx3)>],
) -> Vec<PoseRow> {
    let Linearised {
        p,
        lay,
        lins,
        by_point,
        by_image,
        ..
    } = obs;
    (0..p.poses.len())
        .into_par_iter()
        .map(|i| {
            let mut row: BTreeMap<usize, Mat6> = BTreeMap::new();
            let mut to_intr: BTreeMap<usize, Mat6xK> = BTreeMap::new();
            let Some(own) = lay.pose_offset[i] else {
                return (row, to_intr);
            };
            for &ob in by_image.of(i) {
                let pi = p.observations[ob].point;
                let Some(vi) = vinv[pi] else { continue };
                if !lins[ob].valid {
                    continue;
                }
                let t = lins[ob].w_pose * vi;
                for &ob2 in by_point.of(pi) {
                    let l2 = &lins[ob2];
                    let j = p.observations[ob2].image;
                    if l2.valid && lay.pose_offset[j].is_some_and(|o| o <= own) {
                        let acc = row.entry(j).or_insert_with(Mat6::zeros);
                        add_a_bt(
                            acc.as_mut_slice(),
                            6,
                            t.as_slice(),
                            6,
                            l2.w_pose.as_slice(),
                            6,
                        );
                    }
                }
                for (c, s) in sums.get(pi).into_iter().flatten() {
                    let acc = to_intr.entry(*c).or_insert_with(Mat6xK::zeros);
                    let k = lay.camera_params[*c].len();
                    add_a_bt(acc.as_mut_slice(), 6, t.as_slice(), 6, s.as_slice(), k);
                }
            }
            (row, to_intr)
        })
        .collect()
}

/// Intrinsics rows against intrinsics (every camera pair a point couples): chunked over
/// points, added in chunk order.
fn intrinsics_rows(
    obs: Linearised,
    vinv: &[Option<Matrix3<f64>>],
    sums: &[Vec<(usize, MatKx3)>],
) -> BTreeMap<(usize, usize), MatK> {
    let (p, lay) = (obs.p, obs.lay);
    let mut intr_rows: BTreeMap<(usize, usize), MatK> = BTreeMap::new();
    let partial: Vec<BTreeMap<(usize, usize), MatK>> = (0..p.points.len())
        .collect::<Vec<_>>()
        .par_chunks(CHUNK)
        .map(|pts| {
            let mut acc: BTreeMap<(usize, usize), MatK> = BTreeMap::new();
            for &pi in pts {
                let Some(vi) = vinv[pi] else { continue };
                for (ci, si) in &sums[pi] {
                    let k1 = lay.camera_params[*ci].len();
                    let t = kx3_times(si, &vi, k1);
                    for (c2, s2) in &sums[pi] {
                        let k2 = lay.camera_params[*c2].len();
                        let acc = acc.entry((*ci, *c2)).or_insert_with(MatK::zeros);
                        add_a_bt(
                            acc.as_mut_slice(),
                            MAX_K,
                            t.as_slice(),
                            k1,
                            s2.as_slice(),
                            k2,
                        );
                    }
                }
            }
            acc
        })
        .collect();
    for h in partial {
        for (key, m) in h {
            *intr_rows.entry(key).or_insert_with(MatK::zeros) += m;
        }
    }
    intr_rows
}

/// `acc[..m, ..n] += a[..m, :] b[..n, :]^T` for column-major `a` and `b` of three columns
/// (each one's rows its length over three) with `m` and `n` rows used, into the column-major
/// `acc` of leading dimension `ldc`. The intrinsics blocks are `MAX_K` wide but
/// a camera refines its first `k` (`Layout::camera_params`), and only those rows and columns
/// are read: the rest stays zero, at a tenth of the products for the usual four.
#[inline]
fn add_a_bt(acc: &mut [f64], ldc: usize, a: &[f64], m: usize, b: &[f64], n: usize) {
    let (lda, ldb) = (a.len() / 3, b.len() / 3);
    for c in 0..n {
        let (b0, b1, b2) = (b[c], b[ldb + c], b[2 * ldb + c]);
        let col = &mut acc[c * ldc..c * ldc + m];
        for (r, x) in col.iter_mut().enumerate() {
            *x += a[r] * b0 + a[lda + r] * b1 + a[2 * lda + r] * b2;
        }
    }
}

/// `a[..y.len(), :]^T y` for the column-major `a` of three columns (by hand: nalgebra's
/// product over a view of run-time size is generic and slow).
#[inline]
fn at_times(a: &[f64], y: &[f64]) -> Vector3<f64> {
    let lda = a.len() / 3;
    let column = |d: usize| {
        let c = &a[d * lda..d * lda + y.len()];
        c.iter().zip(y).fold(0.0, |s, (a, y)| s + a * y)
    };
    Vector3::new(column(0), column(1), column(2))
}

/// `s[..k, :] v`, the rows below `k` zero.
fn kx3_times(s: &MatKx3, v: &Matrix3<f64>, k: usize) -> MatKx3 {
    let mut t = MatKx3::zeros();
    for c in 0..3 {
        for r in 0..k {
            t[(r, c)] = s[(r, 0)] * v[(0, c)] + s[(r, 1)] * v[(1, c)] + s[(r, 2)] * v[(2, c)];
        }
    }
    t
}

/// Sum over observations of W_ob x[point] into the camera rows (W_ob = J_c^T w J_p): pose
/// rows per image in parallel, intrinsics rows in chunks added in order.
fn w_times(obs: Linearised, x: &[Vector3<f64>]) -> DVector<f64> {
    let Linearised {
        p,
        lay,
        lins,
        by_image,
        ..
    } = obs;
    let mut out = DVector::<f64>::zeros(lay.size);
    let per_image: Vec<Vec6> = (0..p.poses.len())
        .into_par_iter()
        .map(|i| {
            let mut v = Vec6::zeros();
            if lay.pose_offset[i].is_some() {
                for &ob in by_image.of(i) {
                    v += lins[ob].w_pose * x[p.observations[ob].point];
                }
            }
            v
        })
        .collect();
    for (i, v) in per_image.iter().enumerate() {
        if let Some(a) = lay.pose_offset[i] {
            let mut r = out.fixed_rows_mut::<6>(a);
            r += v;
        }
    }
    if lay.refines_intrinsics() {
        add_w_intrinsics_times(obs, x, &mut out);
    }
    out
}

/// The intrinsics rows of `w_times`, in chunks of observations added in chunk order.
fn add_w_intrinsics_times(obs: Linearised, x: &[Vector3<f64>], out: &mut DVector<f64>) {
    let Linearised { p, lay, lins, .. } = obs;
    let partial: Vec<Vec<VecK>> = lins
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut acc = vec![VecK::zeros(); p.cameras.len()];
            for (k, l) in chunk.iter().enumerate() {
                let ob = &p.observations[c * CHUNK + k];
                let ci = p.pose_camera[ob.image];
                if lay.refines_camera(ci) {
                    acc[ci] += l.w_intr * x[ob.point];
                }
            }
            acc
        })
        .collect();
    for acc in partial {
        for (ci, v) in acc.iter().enumerate() {
            if let Some(c) = lay.camera_offset[ci] {
                let k = lay.camera_params[ci].len();
                let mut r = out.rows_mut(c, k);
                r += v.rows(0, k);
            }
        }
    }
}

/// Per point, sum over its observations of W_ob^T y (y on the camera rows).
fn wt_times(obs: Linearised, y: &DVector<f64>) -> Vec<Vector3<f64>> {
    let Linearised {
        p,
        lay,
        lins,
        by_point,
        ..
    } = obs;
    (0..p.points.len())
        .into_par_iter()
        .with_min_len(256)
        .map(|pi| {
            let mut v = Vector3::zeros();
            for &ob in by_point.of(pi) {
                let l = &lins[ob];
                let i = p.observations[ob].image;
                if let Some(a) = lay.pose_offset[i] {
                    v += at_times(l.w_pose.as_slice(), &y.as_slice()[a..a + 6]);
                }
                let ci = p.pose_camera[i];
                if let Some(c) = lay.camera_offset[ci] {
                    let k = lay.camera_params[ci].len();
                    v += at_times(l.w_intr.as_slice(), &y.as_slice()[c..c + k]);
                }
            }
            v
        })
        .collect()
}
