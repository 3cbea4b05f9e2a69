//! The one place that knows how a symmetric matrix becomes a vector for clarabel's
//! `PSDTriangleConeT`: upper triangle, column by column — (0,0), (0,1), (1,1), (0,2), … —
//! with off-diagonal entries multiplied by √2, so that ⟨svec A, svec B⟩ = tr(AB).
//!
//! Everything else in the engine addresses Gram entries by (row, column) through
//! [`index`] and [`scale`]; nothing else may compute a triangle offset or a √2 on its own.

use nalgebra::DMatrix;

/// Length of svec for a k×k matrix: k(k+1)/2.
pub const fn len(k: usize) -> usize {
    k * (k + 1) / 2
}

/// Position of entry (i, j) of the upper triangle (either order) in svec.
pub const fn index(i: usize, j: usize) -> usize {
    let (r, c) = if i <= j { (i, j) } else { (j, i) };
    c * (c + 1) / 2 + r
}

/// Factor applied to entry (i, j) in svec: 1 on the diagonal, √2 off it.
pub fn scale(i: usize, j: usize) -> f64 {
    if i == j {
        1.0
    } else {
        std::f64::consts::SQRT_2
    }
}

/// The (row, column) with row ≤ column of svec position `pos`.
pub fn position(pos: usize) -> (usize, usize) {
    // column c is the largest with c(c+1)/2 ≤ pos
    let mut c = 0;
    while len(c + 1) <= pos {
        c += 1;
    }
    (pos - len(c), c)
}

/// svec of the symmetric part of a square matrix (its upper triangle is read).
pub fn svec(a: &DMatrix<f64>) -> Vec<f64> {
    let k = a.nrows().min(a.ncols());
    let mut out = vec![0.0; len(k)];
    for j in 0..k {
        for i in 0..=j {
            out[index(i, j)] = scale(i, j) * a[(i, j)];
        }
    }
    out
}

/// The symmetric k×k matrix whose svec is `v`; `None` if `v` has the wrong length.
pub fn smat(v: &[f64], k: usize) -> Option<DMatrix<f64>> {
    if v.len() != len(k) {
        return None;
    }
    let mut a = DMatrix::zeros(k, k);
    for j in 0..k {
        for i in 0..=j {
            let x = v[index(i, j)] / scale(i, j);
            a[(i, j)] = x;
            a[(j, i)] = x;
        }
    }
    Some(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_upper_triangle_by_columns() {
        assert_eq!(index(0, 0), 0);
        assert_eq!(index(0, 1), 1);
        assert_eq!(index(1, 1), 2);
        assert_eq!(index(0, 2), 3);
        assert_eq!(index(1, 2), 4);
        assert_eq!(index(2, 2), 5);
        assert_eq!(index(2, 0), 3);
        for p in 0..len(7) {
            let (i, j) = position(p);
            assert!(i <= j);
            assert_eq!(index(i, j), p);
        }
    }

    #[test]
    fn four_by_four_with_off_diagonals() {
        let a = DMatrix::from_fn(4, 4, |i, j| {
            1.0 + (i + j) as f64 + if i == j { 10.0 } else { 0.0 }
        });
        let v = svec(&a);
        assert_eq!(v.len(), 10);
        // (1,3) sits at 3·4/2 + 1 = 7 and carries √2
        assert_eq!(v[7], std::f64::consts::SQRT_2 * a[(1, 3)]);
        assert_eq!(v[9], a[(3, 3)]);
        assert_eq!(smat(&v, 4).unwrap(), a);
    }
}
