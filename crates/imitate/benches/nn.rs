//! MLP engine kernels at RL batch sizes, in the shapes of
//! `shared/reference/nn-backend-measurements.md` (obs 17, act 6, two hidden
//! layers): inference of a policy, and a full train step (forward, backward,
//! Adam) of a policy and a discriminator. Run: `cargo bench -p imitate --bench nn`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use imitate::nn::{loss, Activation, Adam, AdamConfig, Mlp, MlpCache, MlpConfig, TensorStore};
use imitate::rng::{normal, seeded};

fn net(inp: usize, h: usize, out: usize, act: Activation) -> Mlp {
    Mlp::new(MlpConfig::new(inp, &[h, h], out, act), &mut seeded(0)).unwrap()
}

fn input(n: usize) -> Vec<f32> {
    let mut r = seeded(1);
    (0..n).map(|_| normal(&mut r)).collect()
}

fn infer(c: &mut Criterion) {
    let mut g = c.benchmark_group("infer_policy_h64_tanh");
    let m = net(17, 64, 6, Activation::Tanh);
    for b in [1usize, 8, 64, 256, 4096] {
        let x = input(b * 17);
        let mut cache = MlpCache::default();
        g.bench_with_input(BenchmarkId::from_parameter(b), &b, |bn, &b| {
            bn.iter(|| m.forward(&x, b, &mut cache)[0])
        });
    }
    g.finish();
}

fn train_step(
    m: &mut Mlp,
    opt: &mut Adam,
    cache: &mut MlpCache,
    grads: &mut [f32],
    x: &[f32],
    y: &[f32],
    b: usize,
) {
    let out = m.forward(x, b, cache).to_vec();
    let mut dy = vec![0.0; out.len()];
    loss::mse(&out, y, 1.0, &mut dy);
    grads.fill(0.0);
    m.backward(cache, &dy, grads, None);
    opt.step(&mut m.params, grads);
}

fn train(c: &mut Criterion) {
    let cases: &[(&str, usize, usize, Activation, &[usize])] = &[
        (
            "train_policy_h64_tanh",
            6,
            64,
            Activation::Tanh,
            &[1, 8, 64, 256, 4096],
        ),
        (
            "train_policy_h64_relu",
            6,
            64,
            Activation::Relu,
            &[256, 4096],
        ),
        ("train_disc_h64_relu", 1, 64, Activation::Relu, &[256]),
        (
            "train_disc_h256_tanh",
            1,
            256,
            Activation::Tanh,
            &[256, 4096],
        ),
    ];
    for &(name, out, h, act, batches) in cases {
        let mut g = c.benchmark_group(name);
        let inp = if out == 1 { 23 } else { 17 };
        for &b in batches {
            let mut m = net(inp, h, out, act);
            let mut opt = Adam::new(AdamConfig::lr(1e-4), m.num_params());
            let mut cache = MlpCache::default();
            let mut grads = m.zero_grads();
            let x = input(b * inp);
            let y = input(b * out);
            g.bench_with_input(BenchmarkId::from_parameter(b), &b, |bn, &b| {
                bn.iter(|| train_step(&mut m, &mut opt, &mut cache, &mut grads, &x, &y, b))
            });
        }
        g.finish();
    }
}

/// One discriminator pass (forward, then backward from all three heads) in
/// the shape of the 2D task's Ess-InfoGAIL update: input 12 (obs 10 + act 2),
/// body [100, 100] tanh, heads D + Q^c (K = 4) + Q^ε (1). 1,500 rows is one
/// thread's half of the 3,000-row main batch; throughput in FLOP/s
/// (multiply-adds × 2) so it reads beside the per-product figures of
/// docs/benchmarks.md.
fn disc_pass(c: &mut Criterion) {
    use imitate::algos::discriminator::{DiscPass, DiscShape, Discriminator};
    let mut g = c.benchmark_group("disc_pass_2d");
    let (inp, k, e) = (12, 4, 1);
    let disc = Discriminator::new(inp, k, e, &DiscShape::default(), &mut seeded(0)).unwrap();
    for b in [500usize, 1500, 3000] {
        let x = input(b * inp);
        let (dd, dq, de) = (input(b), input(b * k), input(b * e));
        let mut pass = DiscPass::default();
        let mut grads = disc.zero_grads();
        // forward 2·(12·100 + 100·100 + 100·6) per row; backward twice that
        // less the first layer's input gradient.
        let fwd = 2 * (inp * 100 + 100 * 100 + 100 * (1 + k + e));
        let flop = b * (3 * fwd - 2 * inp * 100);
        g.throughput(criterion::Throughput::Elements(flop as u64));
        g.bench_with_input(BenchmarkId::from_parameter(b), &b, |bn, &b| {
            bn.iter(|| {
                disc.forward(&x, b, &mut pass);
                grads.zero();
                disc.backward(&mut pass, Some(&dd), Some(&dq), Some(&de), &mut grads);
            })
        });
    }
    g.finish();
}

/// Adam on a Humanoid SAC critic's 159,745 parameters, one in 32 with a
/// zero gradient (the weights of ReLU units that no longer fire), whose
/// second moments were left subnormal by the training that wrote the resume
/// point it starts from (3% of a Humanoid SAC's moments were): each multiply
/// of a subnormal takes a microcode assist, unless the moments are floored.
fn adam(c: &mut Criterion) {
    let n = 159_745;
    let silent = |i: usize| i.is_multiple_of(32);
    let g: Vec<f32> = input(n)
        .iter()
        .enumerate()
        .map(|(i, x)| if silent(i) { 0.0 } else { 1e-3 * x })
        .collect();
    let v: Vec<f32> = (0..n)
        .map(|i| if silent(i) { 1e-39 } else { 1e-6 })
        .collect();
    let mut st = TensorStore::default();
    st.insert("opt.m", vec![n], &vec![0.0; n]);
    st.insert("opt.v", vec![n], &v);
    st.metadata
        .insert("opt".into(), r#"{"t": 100000, "lr": 0.0003}"#.into());
    let mut opt = Adam::new(AdamConfig::default(), n);
    opt.load_from(&st, "opt").unwrap();
    let mut p = input(n);
    c.bench_function("adam_step_160k_3pct_subnormal", |bn| {
        bn.iter_batched_ref(
            || opt.clone(),
            |o| o.step(&mut p, &g),
            criterion::BatchSize::LargeInput,
        )
    });
}

criterion_group!(benches, infer, train, disc_pass, adam);
criterion_main!(benches);
