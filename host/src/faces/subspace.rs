//! The linear maps from features to face space: principal components
//! (eigenfaces, Turk and Pentland 1991) and Fisher's discriminants on top
//! of them (Fisherfaces, Belhumeur, Hespanha and Kriegman 1997).
//!
//! Both are learnt with nalgebra's symmetric eigendecomposition. PCA
//! decomposes the n x n Gram matrix of the centred samples (n samples of
//! thousands of features). Fisher's generalised problem Sb v = l Sw v is
//! made symmetric with Sw's Cholesky factor.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use super::FaceError;

/// x -> (x - mean) * basis: `basis` is d x k, its columns unit vectors.
#[derive(Debug, Clone, PartialEq)]
pub struct Subspace {
    pub mean: Vec<f32>,
    pub basis: DMatrix<f32>,
}

impl Subspace {
    /// The input's length.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// The output's length.
    pub fn rank(&self) -> usize {
        self.basis.ncols()
    }

    /// Projects one feature vector.
    pub fn project(&self, x: &[f32]) -> Vec<f32> {
        let centred = DVector::from_iterator(x.len(), x.iter().zip(&self.mean).map(|(a, m)| a - m));
        (self.basis.tr_mul(&centred)).iter().copied().collect()
    }

    /// Projects several feature vectors in one matrix product.
    pub fn project_all(&self, xs: &[Vec<f32>]) -> Vec<Vec<f32>> {
        let d = self.dim();
        let centred = DMatrix::from_iterator(d, xs.len(), xs.iter().flat_map(|x| x.iter().zip(&self.mean).map(|(a, m)| a - m)));
        let y = self.basis.tr_mul(&centred);
        y.column_iter().map(|c| c.iter().copied().collect()).collect()
    }
}

/// The samples as rows, centred, in f64, and their mean.
fn centred(samples: &[Vec<f32>]) -> Result<(DMatrix<f64>, Vec<f64>), FaceError> {
    let n = samples.len();
    let d = samples.first().map_or(0, Vec::len);
    if n < 2 || d == 0 || samples.iter().any(|s| s.len() != d) {
        return Err(FaceError::Model(format!("face space needs two or more samples of one length, got {n}")));
    }
    let mut mean = vec![0.0f64; d];
    for s in samples {
        for (m, &v) in mean.iter_mut().zip(s) {
            *m += f64::from(v);
        }
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    let a = DMatrix::from_fn(n, d, |i, j| f64::from(samples[i][j]) - mean[j]);
    Ok((a, mean))
}

/// The `k` leading principal components of `samples` (fewer where the
/// samples span fewer dimensions).
pub fn pca(samples: &[Vec<f32>], k: usize) -> Result<Subspace, FaceError> {
    let (a, mean) = centred(samples)?;
    let (basis, _) = pca_basis(&a, k)?;
    Ok(Subspace { mean: mean.iter().map(|&m| m as f32).collect(), basis: basis.map(|v| v as f32) })
}

/// The d x k orthonormal principal directions of centred rows `a`, and
/// their variances, largest first.
fn pca_basis(a: &DMatrix<f64>, k: usize) -> Result<(DMatrix<f64>, Vec<f64>), FaceError> {
    let gram = a * a.transpose();
    let eig = SymmetricEigen::new(gram);
    let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let top = eig.eigenvalues[order[0]];
    let keep: Vec<usize> = order.into_iter().filter(|&i| eig.eigenvalues[i] > 1e-9 * top && top > 0.0).take(k).collect();
    if keep.is_empty() {
        return Err(FaceError::Model("the face samples are all the same: no face space to learn".into()));
    }
    let mut basis = DMatrix::zeros(a.ncols(), keep.len());
    for (c, &i) in keep.iter().enumerate() {
        let v = a.tr_mul(&eig.eigenvectors.column(i)) / eig.eigenvalues[i].sqrt();
        basis.set_column(c, &v);
    }
    Ok((basis, keep.iter().map(|&i| eig.eigenvalues[i] / a.nrows() as f64).collect()))
}

/// Fisherfaces: PCA to n - c dimensions (so the within-class scatter is
/// invertible), then the c - 1 directions that best separate the classes.
/// `labels[i]` is sample i's class, 0..c.
pub fn fisher(samples: &[Vec<f32>], labels: &[usize]) -> Result<Subspace, FaceError> {
    let classes = labels.iter().max().map_or(0, |&m| m + 1);
    let n = samples.len();
    if labels.len() != n || classes < 2 || n <= classes {
        return Err(FaceError::Model(format!(
            "Fisherfaces need two or more people and more samples than people ({n} samples of {classes} people)"
        )));
    }
    let (a, mean) = centred(samples)?;
    let (pcs, _) = pca_basis(&a, n - classes)?;
    let y = &a * &pcs;
    let k = y.ncols();
    let mut sw = DMatrix::<f64>::zeros(k, k);
    let mut sb = DMatrix::<f64>::zeros(k, k);
    for c in 0..classes {
        let rows: Vec<usize> = (0..n).filter(|&i| labels[i] == c).collect();
        if rows.is_empty() {
            return Err(FaceError::Model(format!("class {c} has no sample")));
        }
        let mut m = DVector::<f64>::zeros(k);
        for &i in &rows {
            m += y.row(i).transpose();
        }
        m /= rows.len() as f64;
        for &i in &rows {
            let d = y.row(i).transpose() - &m;
            sw += &d * d.transpose();
        }
        // The samples are centred: the overall mean is zero.
        sb += (&m * m.transpose()) * rows.len() as f64;
    }
    // A ridge of 1e-9 of the mean variance keeps the factorisation defined
    // when the PCA kept exactly the within-class dimensions.
    let ridge = 1e-9 * sw.trace() / k as f64;
    sw += DMatrix::identity(k, k) * ridge;
    let chol = sw.cholesky().ok_or_else(|| FaceError::Model("within-person scatter is not positive definite".into()))?;
    let l_inv = chol.l().try_inverse().ok_or_else(|| FaceError::Model("within-person scatter is singular".into()))?;
    let m = &l_inv * sb * l_inv.transpose();
    let eig = SymmetricEigen::new((&m + m.transpose()) * 0.5);
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let dirs = (classes - 1).min(k);
    let mut v = DMatrix::zeros(k, dirs);
    for (c, &i) in order.iter().take(dirs).enumerate() {
        let col = l_inv.tr_mul(&eig.eigenvectors.column(i));
        let norm = col.norm();
        v.set_column(c, &(col / norm.max(f64::MIN_POSITIVE)));
    }
    let basis = pcs * v;
    Ok(Subspace { mean: mean.iter().map(|&m| m as f32).collect(), basis: basis.map(|x| x as f32) })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on a line in 3-D with small noise off it.
    fn line() -> Vec<Vec<f32>> {
        (0..20).map(|i| i as f32).map(|t| vec![t, 2.0 * t + 0.01 * (t * 7.0).sin(), -t + 0.01 * (t * 3.0).cos()]).collect()
    }

    #[test]
    fn the_first_component_is_the_line() {
        let s = pca(&line(), 1).unwrap();
        let b = s.basis.column(0);
        let want = [1.0, 2.0, -1.0].map(|v: f32| v / 6f32.sqrt());
        let dot: f32 = b.iter().zip(want).map(|(a, b)| a * b).sum();
        assert!(dot.abs() > 0.9999, "{b:?}");
        assert_eq!(s.rank(), 1);
    }

    #[test]
    fn fisher_separates_two_classes_along_their_difference() {
        // Two classes that differ along x; their spread is large along y.
        let mut samples = Vec::new();
        let mut labels = Vec::new();
        for c in 0..2 {
            for i in 0..10 {
                let t = i as f32 - 4.5;
                samples.push(vec![c as f32 * 1.0 + 0.05 * (t * 1.3).sin(), 10.0 * t, 0.1 * (t * 2.1).cos()]);
                labels.push(c);
            }
        }
        let s = fisher(&samples, &labels).unwrap();
        assert_eq!(s.rank(), 1);
        let b = s.basis.column(0);
        assert!(b[0].abs() > 0.9, "{b:?}");
        let a0 = s.project(&samples[0])[0];
        let a1 = s.project(&samples[10])[0];
        assert!((a0 - a1).abs() > 5.0 * 0.05, "{a0} {a1}");
    }

    #[test]
    fn one_person_is_no_fisher_problem() {
        let e = fisher(&line(), &[0; 20]).unwrap_err();
        assert!(e.to_string().contains("two or more people"), "{e}");
    }
}
