//! Seeded random numbers. Every random choice in the library draws from an
//! [`Rng`] passed in explicitly, so a run is reproducible from its seed.

use rand::{Rng as _, RngCore, SeedableRng};

/// The generator used everywhere: xoshiro256++, the stream of `rand`'s
/// `SmallRng` on 64-bit targets (tested equal), with its state readable so
/// that a checkpoint can hold it and a resumed run draws the same numbers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// The generator's state, for a checkpoint.
    pub fn state(&self) -> [u64; 4] {
        self.s
    }
    /// A generator continuing from a saved [`Rng::state`] (an all-zero state,
    /// which xoshiro cannot leave, is refused).
    pub fn from_state(s: [u64; 4]) -> Option<Rng> {
        (s != [0; 4]).then_some(Rng { s })
    }
}

impl RngCore for Rng {
    #[inline]
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    #[inline]
    fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let out = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        out
    }

    fn fill_bytes(&mut self, dest: &mut [u8]) {
        // Whole u64s little-endian, then the leading bytes of one more.
        let mut chunks = dest.chunks_exact_mut(8);
        for c in &mut chunks {
            c.copy_from_slice(&self.next_u64().to_le_bytes());
        }
        let rest = chunks.into_remainder();
        if !rest.is_empty() {
            let n = rest.len();
            rest.copy_from_slice(&self.next_u64().to_le_bytes()[..n]);
        }
    }

    fn try_fill_bytes(&mut self, dest: &mut [u8]) -> Result<(), rand::Error> {
        self.fill_bytes(dest);
        Ok(())
    }
}

impl SeedableRng for Rng {
    type Seed = [u8; 32];

    fn from_seed(seed: [u8; 32]) -> Rng {
        if seed.iter().all(|&x| x == 0) {
            return Self::seed_from_u64(0);
        }
        let mut s = [0u64; 4];
        for (v, c) in s.iter_mut().zip(seed.chunks_exact(8)) {
            *v = u64::from_le_bytes(c.try_into().expect("8 bytes"));
        }
        Rng { s }
    }
    // `seed_from_u64` is rand_core's default (PCG32 filling), as for `SmallRng`.
}

/// A generator from a seed.
pub fn seeded(seed: u64) -> Rng {
    Rng::seed_from_u64(seed)
}

/// Derives an independent child seed (splitmix64), so that sub-streams
/// (per env, per repeat) do not overlap with their parent.
pub fn child_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal sample (Box-Muller; one of the pair is discarded, which
/// keeps the generator state simple to reason about).
pub fn normal(rng: &mut Rng) -> f32 {
    let u1: f64 = rng.gen::<f64>().max(1e-300);
    let u2: f64 = rng.gen();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// Fills `out` with independent N(0, sigma²) samples.
///
/// Marsaglia's polar method in f32: two samples per accepted pair, one `ln`
/// and one `sqrt`, no trigonometry. It is several times cheaper than
/// [`normal`] per sample, which matters where noise is drawn for every element
/// of a batch (the gradient penalty's perturbed copy of 1,000 rows, 50 times
/// an iteration).
pub fn fill_normal(rng: &mut Rng, sigma: f32, out: &mut [f32]) {
    let mut pairs = out.chunks_mut(2);
    for pair in &mut pairs {
        let (u, v, s) = loop {
            // 24 random bits each: uniform on (-1, 1).
            let x = rng.next_u64();
            let u = ((x >> 40) as f32 + 0.5) * (2.0 / 16_777_216.0) - 1.0;
            let v = (((x >> 16) & 0xff_ffff) as f32 + 0.5) * (2.0 / 16_777_216.0) - 1.0;
            let s = u * u + v * v;
            if s < 1.0 && s > 0.0 {
                break (u, v, s);
            }
        };
        let f = sigma * (-2.0 * s.ln() / s).sqrt();
        pair[0] = u * f;
        if let Some(p) = pair.get_mut(1) {
            *p = v * f;
        }
    }
}

/// A uniform sample in `[lo, hi)`.
pub fn uniform(rng: &mut Rng, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * rng.gen::<f32>()
}

/// A standard Gumbel(0, 1) sample.
pub fn gumbel(rng: &mut Rng) -> f32 {
    let u: f64 = rng.gen::<f64>().clamp(1e-12, 1.0 - 1e-12);
    (-(-u.ln()).ln()) as f32
}

/// An index drawn with probability proportional to `weights`.
pub fn categorical(rng: &mut Rng, weights: &[f32]) -> usize {
    let total: f32 = weights.iter().sum();
    let mut r = rng.gen::<f32>() * total;
    for (i, &w) in weights.iter().enumerate() {
        if r < w {
            return i;
        }
        r -= w;
    }
    weights.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::seq::SliceRandom;

    #[test]
    fn same_stream_as_rands_small_rng_and_resumable() {
        for seed in [0u64, 1, 42, u64::MAX] {
            let mut ours = seeded(seed);
            let mut theirs = rand::rngs::SmallRng::seed_from_u64(seed);
            for _ in 0..1000 {
                assert_eq!(ours.next_u64(), theirs.next_u64());
                assert_eq!(ours.gen::<f64>(), theirs.gen::<f64>());
                assert_eq!(ours.gen_range(0..7usize), theirs.gen_range(0..7usize));
                assert_eq!(ours.gen::<f32>(), theirs.gen::<f32>());
            }
            let (mut a, mut b): (Vec<u32>, Vec<u32>) = ((0..100).collect(), (0..100).collect());
            a.shuffle(&mut ours);
            b.shuffle(&mut theirs);
            assert_eq!(a, b);
            // A generator rebuilt from its state continues the same stream.
            let mut back = Rng::from_state(ours.state()).unwrap();
            assert_eq!(back.next_u64(), ours.next_u64());
        }
        assert!(Rng::from_state([0; 4]).is_none());
    }

    #[test]
    fn fill_normal_has_the_moments_of_a_normal() {
        let mut rng = seeded(3);
        let mut x = vec![0.0f32; 200_001];
        fill_normal(&mut rng, 2.0, &mut x);
        let n = x.len() as f64;
        let mean = x.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
        let kurt = x.iter().map(|&v| (v as f64 - mean).powi(4)).sum::<f64>() / n / (var * var);
        let beyond = x.iter().filter(|&&v| v.abs() > 2.0 * 1.96).count() as f64 / n;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var - 4.0).abs() < 0.05, "var {var}");
        assert!((kurt - 3.0).abs() < 0.06, "kurtosis {kurt}");
        assert!((beyond - 0.05).abs() < 0.003, "two-sided 5% tail {beyond}");
        assert!(x.iter().all(|v| v.is_finite()));
    }
}
