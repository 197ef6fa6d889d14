//! Env steps of the MuJoCo tasks with random actions (observation, reward and
//! termination computed every step; auto-reset through `VecEnv`):
//! one env on one thread, and 8 envs over 1 and 2 threads.
//! Run: `cargo bench -p imitate --features mujoco --bench mujoco_envs`. One iteration = 1000
//! steps per env, so steps/s = 1000 · envs / time.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use imitate::env::make as make_boxed;
use imitate::env::mujoco::MUJOCO_ENVS;
use imitate::env::VecEnv;
use imitate::rng::seeded;
use rand::Rng;

fn bench(c: &mut Criterion) {
    for name in MUJOCO_ENVS {
        let mut g = c.benchmark_group(format!("env/{name}"));
        g.sample_size(10);
        for (envs, threads) in [(1, 1), (8, 1), (8, 2)] {
            let list = (0..envs).map(|_| make_boxed(name, None).unwrap()).collect();
            let mut v = VecEnv::new(list, 0);
            v.threads = threads;
            v.reset_all().unwrap();
            let n = envs * v.spec().act_dim;
            let mut rng = seeded(1);
            let actions: Vec<Vec<f32>> = (0..64)
                .map(|_| (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect())
                .collect();
            g.throughput(Throughput::Elements(1000 * envs as u64));
            g.bench_function(format!("{envs}env-{threads}thread"), |b| {
                b.iter(|| {
                    for t in 0..1000 {
                        v.step(&actions[t % 64]).unwrap();
                    }
                })
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
