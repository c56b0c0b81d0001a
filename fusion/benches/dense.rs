//! The filter's dense 33×33 product (`eskf::dense::mul`, faer) against nalgebra's, and what
//! faer's AVX kernels cost the scalar code that runs after them with and without the
//! `vzeroupper` that `dense::mul` ends with (see `eskf::dense`).
//! Run with `cargo bench -p gins-fusion --bench dense`.

use divan::{black_box, Bencher};
use gins_fusion::eskf::dense::{mul, Square};

fn main() {
    divan::main();
}

fn operands() -> (Square, Square) {
    (Square::from_fn(|i, j| (i * 3 + j) as f64 * 1e-3), Square::from_fn(|i, j| (i + 2 * j) as f64 * 1e-3))
}

/// Scalar work of the kind the navigator does between products (libm sin/cos, SSE-encoded).
fn scalar_work(x0: f64) -> f64 {
    (0..200).fold(x0, |acc, k| acc + (acc * 1e-3 + k as f64).sin_cos().0 * 1e-3)
}

/// P Φᵀ as the filter computes it.
#[divan::bench(sample_count = 100, sample_size = 1000)]
fn dense_mul_21(bencher: Bencher) {
    let (a, b) = operands();
    let mut c = Square::zeros();
    bencher.bench_local(|| mul(black_box(&mut c), black_box(&a), black_box(&b), true));
}

/// The same product with nalgebra's fixed-size matrices.
#[divan::bench(sample_count = 100, sample_size = 1000)]
fn nalgebra_mul_21(bencher: Bencher) {
    let (a, b) = operands();
    bencher.bench_local(|| black_box(black_box(&a) * black_box(&b).transpose()));
}

/// The scalar work alone.
#[divan::bench(sample_count = 100, sample_size = 100)]
fn scalar_alone(bencher: Bencher) {
    bencher.bench_local(|| scalar_work(black_box(0.3)));
}

/// The scalar work after `dense::mul` (which ends with `vzeroupper`).
#[divan::bench(sample_count = 100, sample_size = 100)]
fn scalar_after_dense_mul(bencher: Bencher) {
    let (a, b) = operands();
    let mut c = Square::zeros();
    bencher.bench_local(|| {
        mul(black_box(&mut c), &a, &b, true);
        scalar_work(black_box(0.3))
    });
}

/// The scalar work after faer's product called bare, leaving the upper vector state dirty.
#[divan::bench(sample_count = 100, sample_size = 100)]
fn scalar_after_bare_faer(bencher: Bencher) {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, MatMut, MatRef, Par};
    let (a, b) = operands();
    let mut c = Square::zeros();
    bencher.bench_local(|| {
        let n = a.nrows();
        let dst = MatMut::from_column_major_slice_mut(c.as_mut_slice(), n, n);
        matmul(dst, Accum::Replace, MatRef::from_column_major_slice(a.as_slice(), n, n), MatRef::from_column_major_slice(b.as_slice(), n, n).transpose(), 1.0, Par::Seq);
        scalar_work(black_box(0.3))
    });
}
