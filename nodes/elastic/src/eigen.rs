//! The symmetric generalized eigenproblem K x = lambda M x, by Cholesky reduction.

use nalgebra::{DMatrix, SymmetricEigen};

/// Eigenvalues (ascending) and M-orthonormal eigenvectors (columns) of K x = lambda M x,
/// for symmetric K and symmetric positive definite M.
pub fn generalized_eigen(
    k: &DMatrix<f64>,
    m: &DMatrix<f64>,
) -> Result<(Vec<f64>, DMatrix<f64>), String> {
    let n = k.nrows();
    if k.ncols() != n || m.nrows() != n || m.ncols() != n {
        return Err("stiffness and mass matrices differ in size".into());
    }
    let chol = m.clone().cholesky().ok_or_else(|| {
        "the mass matrix is not positive definite (a degree of freedom without mass?)".to_string()
    })?;
    let l = chol.l();
    // A = L^-1 K L^-T, symmetric; its eigenvectors y give x = L^-T y.
    let b = l
        .solve_lower_triangular(k)
        .ok_or("singular Cholesky factor")?;
    let a = l
        .solve_lower_triangular(&b.transpose())
        .ok_or("singular Cholesky factor")?;
    let a = (&a + a.transpose()) * 0.5;
    let eig = SymmetricEigen::new(a);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let lt = l.transpose();
    let mut vecs = DMatrix::zeros(n, n);
    let mut vals = Vec::with_capacity(n);
    for (c, &i) in order.iter().enumerate() {
        let x = lt
            .solve_upper_triangular(&eig.eigenvectors.column(i).into_owned())
            .ok_or("singular Cholesky factor")?;
        vecs.set_column(c, &x);
        vals.push(eig.eigenvalues[i]);
    }
    Ok((vals, vecs))
}
