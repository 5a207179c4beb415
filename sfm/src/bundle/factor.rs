//! The damped reduced camera system `S = H_cc + damping - W V^-1 W^T`, assembled and factored
//! by Cholesky: dense (nalgebra), or above `BundleOptions::sparse_above` unknowns sparse (faer,
//! on the block pattern: images that share no point have no block). The last accepted
//! factor gives the intrinsics' covariance.

use super::linearise::Layout;
use super::schur::{NormalEquations, PointsPart};
use nalgebra::{DMatrix, DVector};

/// A factored reduced camera system: dense (nalgebra) or sparse (faer).
#[derive(Clone)]
pub(super) enum Factor {
    Dense(nalgebra::Cholesky<f64, nalgebra::Dyn>),
    Sparse(faer::sparse::linalg::solvers::Llt<usize, f64>),
}

impl Factor {
    /// The reduced camera system of `eq` damped by `lambda` less the points' part, factored;
    /// `None` when it is not positive definite.
    pub(super) fn new(eq: &NormalEquations, part: &PointsPart, lambda: f64) -> Option<Factor> {
        match &eq.hcc {
            None => {
                let nc = eq.obs.lay.size;
                let t = sparse_lower_triplets(eq, part, lambda);
                faer::sparse::SparseColMat::<usize, f64>::try_new_from_triplets(nc, nc, &t)
                    .ok()
                    .and_then(|m| m.as_ref().sp_cholesky(faer::Side::Lower).ok())
                    .map(Factor::Sparse)
            }
            Some(hcc) => {
                let s = dense_reduced_system(hcc, eq.obs.lay, part, lambda);
                nalgebra::Cholesky::new(s).map(Factor::Dense)
            }
        }
    }

    pub(super) fn solve_columns(&self, b: &DMatrix<f64>) -> DMatrix<f64> {
        match self {
            Factor::Dense(c) => c.solve(b),
            Factor::Sparse(l) => {
                use faer::linalg::solvers::Solve;
                let m = faer::Mat::<f64>::from_fn(b.nrows(), b.ncols(), |i, j| b[(i, j)]);
                let x = l.solve(&m);
                DMatrix::from_fn(b.nrows(), b.ncols(), |i, j| x[(i, j)])
            }
        }
    }

    pub(super) fn solve(&self, b: &DVector<f64>) -> DVector<f64> {
        match self {
            Factor::Dense(c) => c.solve(b),
            Factor::Sparse(_) => {
                let x = self.solve_columns(&DMatrix::from_column_slice(b.len(), 1, b.as_slice()));
                DVector::from_column_slice(x.as_slice())
            }
        }
    }

    /// Per camera, its refined intrinsics' block of the inverse system (`None` for a camera
    /// with none refined).
    pub(super) fn intrinsics_covariance(
        &self,
        lay: &Layout,
        cameras: usize,
    ) -> Vec<Option<DMatrix<f64>>> {
        let mut covariance = vec![None; cameras];
        for (ci, off) in lay.camera_offset.iter().enumerate() {
            let Some(c) = *off else { continue };
            let k = lay.camera_params[ci].len();
            let mut e = DMatrix::<f64>::zeros(lay.size, k);
            for j in 0..k {
                e[(c + j, j)] = 1.0;
            }
            let x = self.solve_columns(&e);
            covariance[ci] = Some(x.rows(c, k).into_owned());
        }
        covariance
    }
}

/// The damped camera Hessian less the points' part as the lower triangle's entries, for the
/// sparse factorization.
fn sparse_lower_triplets(
    eq: &NormalEquations,
    part: &PointsPart,
    lambda: f64,
) -> Vec<faer::sparse::Triplet<usize, usize, f64>> {
    let lay = eq.obs.lay;
    let mut t: Vec<faer::sparse::Triplet<usize, usize, f64>> = Vec::new();
    let mut push = |r: usize, c: usize, v: f64| {
        if r >= c {
            t.push(faer::sparse::Triplet::new(r, c, v));
        }
    };
    eq.side.hessian_entries(eq.obs, &mut |r, c, v| {
        push(r, c, if r == c { v + lambda * v.max(1e-9) } else { v })
    });
    for (i, (row, to_intr)) in part.pose_rows.iter().enumerate() {
        let Some(a) = lay.pose_offset[i] else {
            continue;
        };
        for (j, blk) in row {
            let bj = lay.pose_offset[*j].expect("only adjusted poses have blocks");
            for r in 0..6 {
                for c in 0..6 {
                    push(a + r, bj + c, -blk[(r, c)]);
                }
            }
        }
        for (c2, blk) in to_intr {
            let co = lay.camera_offset[*c2].expect("only refined cameras have blocks");
            for r in 0..6 {
                for c in 0..lay.camera_params[*c2].len() {
                    push(a + r, co + c, -blk[(r, c)]);
                    push(co + c, a + r, -blk[(r, c)]);
                }
            }
        }
    }
    for ((c1, c2), h) in &part.intr_rows {
        let (Some(o1), Some(o2)) = (lay.camera_offset[*c1], lay.camera_offset[*c2]) else {
            continue;
        };
        for r in 0..lay.camera_params[*c1].len() {
            for c in 0..lay.camera_params[*c2].len() {
                push(o1 + r, o2 + c, -h[(r, c)]);
            }
        }
    }
    t
}

/// The camera Hessian `hcc` damped by `lambda` less the points' part, dense.
fn dense_reduced_system(
    hcc: &DMatrix<f64>,
    lay: &Layout,
    part: &PointsPart,
    lambda: f64,
) -> DMatrix<f64> {
    let nc = lay.size;
    let mut s = hcc.clone();
    for k in 0..nc {
        s[(k, k)] += lambda * hcc[(k, k)].max(1e-9);
    }
    for (i, (row, to_intr)) in part.pose_rows.iter().enumerate() {
        let Some(a) = lay.pose_offset[i] else {
            continue;
        };
        // The lower triangle's blocks, mirrored.
        for (j, blk) in row {
            let bj = lay.pose_offset[*j].expect("only adjusted poses have blocks");
            let mut v = s.fixed_view_mut::<6, 6>(a, bj);
            v -= blk;
            if bj != a {
                let mut v = s.fixed_view_mut::<6, 6>(bj, a);
                v -= blk.transpose();
            }
        }
        for (c2, blk) in to_intr {
            let c = lay.camera_offset[*c2].expect("only refined cameras have blocks");
            let k = lay.camera_params[*c2].len();
            let blk = blk.columns(0, k);
            let mut v = s.view_mut((a, c), (6, k));
            v -= blk;
            let mut v = s.view_mut((c, a), (k, 6));
            v -= blk.transpose();
        }
    }
    for ((c1, c2), h) in &part.intr_rows {
        let (o1, o2) = (lay.camera_offset[*c1], lay.camera_offset[*c2]);
        let (Some(o1), Some(o2)) = (o1, o2) else {
            continue;
        };
        let (k1, k2) = (lay.camera_params[*c1].len(), lay.camera_params[*c2].len());
        let mut v = s.view_mut((o1, o2), (k1, k2));
        v -= h.view((0, 0), (k1, k2));
    }
    s
}
