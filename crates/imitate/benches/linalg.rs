//! The matrix kernels at the shapes of the 2D default job's discriminator and
//! PPO passes (one thread's half of a 3,000-row discriminator batch, a
//! 5,000-row PPO epoch), beside the `gemm` crate on the same products.
//! Run: `cargo bench -p imitate --bench linalg`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use imitate::nn::linalg::{
    add_col_sums, matmul, matmul_nt, matmul_then, matmul_tn, set_precision, transpose, Precision,
    Start, Then,
};
use imitate::nn::Activation;

fn data(n: usize, f: f32) -> Vec<f32> {
    (0..n).map(|i| (i as f32 * f).sin()).collect()
}

/// `c[m,n] (+)= a · b` through `gemm`, with `a` and `b` given by strides.
#[allow(clippy::too_many_arguments)]
fn gemm_ref(
    m: usize,
    n: usize,
    k: usize,
    c: &mut [f32],
    acc: bool,
    a: (&[f32], isize, isize),
    b: (&[f32], isize, isize),
) {
    // SAFETY: the callers pass slices that cover the strided regions.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            acc,
            a.0.as_ptr(),
            a.1,
            a.2,
            b.0.as_ptr(),
            b.1,
            b.2,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

fn kernels(cr: &mut Criterion) {
    // (rows, fan_in, fan_out): disc first layer, hidden layer, fused heads; PPO hidden layer.
    for &(m, k, n) in &[
        (1500, 12, 100),
        (1500, 100, 100),
        (1500, 100, 6),
        (5000, 64, 64),
    ] {
        let mut g = cr.benchmark_group(format!("linalg_{m}x{k}x{n}"));
        g.throughput(Throughput::Elements((2 * m * k * n) as u64))
            .sample_size(30);
        let (a, w, d) = (data(m * k, 0.37), data(k * n, 0.11), data(m * n, 0.13));
        let bias = data(n, 0.7);
        let (mut c, mut gw, mut dx) = (vec![0.0; m * n], vec![0.0; k * n], vec![0.0; m * k]);
        g.bench_function("forward (bias, tanh)", |bn| {
            bn.iter(|| {
                let then = Then::Act(Activation::Tanh);
                matmul_then(&mut c, &a, &w, m, k, n, Start::Bias(&bias), then)
            })
        });
        g.bench_function("forward gemm (no bias, no tanh)", |bn| {
            bn.iter(|| {
                gemm_ref(
                    m,
                    n,
                    k,
                    &mut c,
                    false,
                    (&a, 1, k as isize),
                    (&w, 1, n as isize),
                )
            })
        });
        g.bench_function("weight gradient", |bn| {
            bn.iter(|| matmul_tn(&mut gw, &a, &d, m, k, n, true))
        });
        g.bench_function("weight gradient gemm", |bn| {
            bn.iter(|| {
                gemm_ref(
                    k,
                    n,
                    m,
                    &mut gw,
                    true,
                    (&a, k as isize, 1),
                    (&d, 1, n as isize),
                )
            })
        });
        g.bench_function("input gradient", |bn| {
            bn.iter(|| matmul_nt(&mut dx, &d, &w, m, n, k, false))
        });
        g.bench_function("input gradient gemm", |bn| {
            bn.iter(|| {
                gemm_ref(
                    m,
                    k,
                    n,
                    &mut dx,
                    false,
                    (&d, 1, n as isize),
                    (&w, n as isize, 1),
                )
            })
        });
        g.bench_function("plain product", |bn| {
            bn.iter(|| matmul(&mut c, &a, &w, m, k, n, false))
        });
        // The layer's bias gradient, a column sum of its output gradient.
        let mut gb = vec![0.0; n];
        g.bench_function("bias gradient", |bn| {
            bn.iter(|| add_col_sums(&mut gb, &d, m, n))
        });
        // The same three products in bf16 on AMX tiles, where the CPU has them.
        if Precision::Bf16.available() {
            set_precision(Precision::Bf16).unwrap();
            g.bench_function("forward (bias, tanh) bf16", |bn| {
                bn.iter(|| {
                    let then = Then::Act(Activation::Tanh);
                    matmul_then(&mut c, &a, &w, m, k, n, Start::Bias(&bias), then)
                })
            });
            g.bench_function("weight gradient bf16", |bn| {
                bn.iter(|| matmul_tn(&mut gw, &a, &d, m, k, n, true))
            });
            g.bench_function("input gradient bf16", |bn| {
                bn.iter(|| matmul_nt(&mut dx, &d, &w, m, n, k, false))
            });
            set_precision(Precision::F32).unwrap();
        }
        g.finish();
    }
}

/// The transpose of a 256×256 weight matrix, which every backward pass of a
/// SAC network (batch 256, 256-wide layers) takes for its input gradients.
fn transposes(cr: &mut Criterion) {
    let w = data(256 * 256, 0.01);
    let mut t = Vec::new();
    let mut g = cr.benchmark_group("transpose 256x256");
    g.throughput(Throughput::Bytes(4 * 256 * 256));
    g.bench_function("transpose", |bn| {
        bn.iter(|| transpose(&w, 256, 256, &mut t))
    });
    g.finish();
}

criterion_group!(benches, kernels, transposes);
criterion_main!(benches);
