//! The dense covariance algebra of the filter, on faer.
//!
//! The matrices themselves stay fixed-size nalgebra arrays ([`Square`]): inline storage, so a
//! snapshot for the delayed-fix rewind is a plain copy and nothing is ever allocated. faer
//! works on column-major views of that storage (`MatRef::from_column_major_slice`), with
//! `Par::Seq`: one thread, no allocation for this size.
//!
//! **The upper vector state.** faer's x86 kernels are AVX-512 and return with the upper halves
//! of the vector registers dirty. The rest of this crate is compiled for baseline x86-64, i.e.
//! legacy-SSE encoded, and on Intel cores every SSE instruction after dirty AVX state pays a
//! transition penalty (Intel 64 and IA-32 Optimization Reference Manual, "Mixing AVX code with
//! SSE code"): libm's `sincos` and the simulator's scalar code after faer's products included.
//! [`mul`] therefore ends with `vzeroupper`, which is what compilers emit at the end of every
//! AVX function. `cargo bench -p gins-fusion --bench dense` measures the scalar code after
//! faer's kernels with and without it.

use super::state::N;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::SMatrix;

/// An N×N matrix of the filter.
pub type Square = SMatrix<f64, N, N>;

/// dst = a · b, or a · bᵀ when `transpose_b`, for the filter's N×N matrices.
pub fn mul(dst: &mut Square, a: &Square, b: &Square, transpose_b: bool) {
    if transpose_b {
        mul_transposed(dst, a, b);
    } else {
        mul_to(dst, a, b);
    }
}

/// dst = a · b for any fixed shapes (R×K by K×C).
pub fn mul_to<const R: usize, const K: usize, const C: usize>(dst: &mut SMatrix<f64, R, C>, a: &SMatrix<f64, R, K>, b: &SMatrix<f64, K, C>) {
    let b = MatRef::from_column_major_slice(b.as_slice(), K, C);
    product(dst, a, b);
}

/// dst = a[:, ..used] · b[..used, :] for any fixed shapes (R×K by K×C): the product when a's
/// later columns are known to be zero, without their multiply-adds.
pub fn mul_leading<const R: usize, const K: usize, const C: usize>(dst: &mut SMatrix<f64, R, C>, a: &SMatrix<f64, R, K>, used: usize, b: &SMatrix<f64, K, C>) {
    let a = MatRef::from_column_major_slice(a.as_slice(), R, K).subcols(0, used);
    let b = MatRef::from_column_major_slice(b.as_slice(), K, C).subrows(0, used);
    let dst = MatMut::from_column_major_slice_mut(dst.as_mut_slice(), R, C);
    matmul(dst, Accum::Replace, a, b, 1.0, Par::Seq);
    clear_upper_vector_state();
}

/// dst = a[:, ..used] · b[:, ..used]ᵀ for any fixed shapes (R×K by (C×K)ᵀ): the product when
/// the later columns of a or of b are known to be zero.
pub fn mul_leading_transposed<const R: usize, const K: usize, const C: usize>(dst: &mut SMatrix<f64, R, C>, a: &SMatrix<f64, R, K>, used: usize, b: &SMatrix<f64, C, K>) {
    let a = MatRef::from_column_major_slice(a.as_slice(), R, K).subcols(0, used);
    let b = MatRef::from_column_major_slice(b.as_slice(), C, K).subcols(0, used).transpose();
    let dst = MatMut::from_column_major_slice_mut(dst.as_mut_slice(), R, C);
    matmul(dst, Accum::Replace, a, b, 1.0, Par::Seq);
    clear_upper_vector_state();
}

/// dst = a · bᵀ for any fixed shapes (R×K by (C×K)ᵀ).
pub fn mul_transposed<const R: usize, const K: usize, const C: usize>(dst: &mut SMatrix<f64, R, C>, a: &SMatrix<f64, R, K>, b: &SMatrix<f64, C, K>) {
    let b = MatRef::from_column_major_slice(b.as_slice(), C, K).transpose();
    product(dst, a, b);
}

fn product<const R: usize, const K: usize, const C: usize>(dst: &mut SMatrix<f64, R, C>, a: &SMatrix<f64, R, K>, b: MatRef<'_, f64>) {
    let a = MatRef::from_column_major_slice(a.as_slice(), R, K);
    let dst = MatMut::from_column_major_slice_mut(dst.as_mut_slice(), R, C);
    matmul(dst, Accum::Replace, a, b, 1.0, Par::Seq);
    clear_upper_vector_state();
}

/// `vzeroupper` after faer's AVX kernels (module docs); nothing on other targets or on a CPU
/// without AVX, where faer used no such kernels.
#[inline]
fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX (checked above), the only requirement of this function.
        unsafe { zero_upper() }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn zero_upper() {
    // SAFETY: `_mm256_zeroupper` needs AVX, which this function's target feature guarantees.
    #[allow(unused_unsafe)]
    unsafe {
        std::arch::x86_64::_mm256_zeroupper()
    }
}
