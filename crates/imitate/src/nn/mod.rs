//! A small dense MLP engine: exactly what adversarial imitation needs, fast at
//! the batch sizes of RL (1 to a few thousand rows) on a CPU.
//!
//! There is no general autograd: each network is an [`Mlp`] with a hand-written
//! backward pass, losses are pure functions that return a value and add their
//! gradient to a buffer, and [`Adam`] steps a flat parameter vector.
//!
//! ```
//! use imitate::nn::{Activation, Adam, AdamConfig, Mlp, MlpCache, MlpConfig, loss};
//! let mut rng = imitate::rng::seeded(0);
//! let mut net = Mlp::new(MlpConfig::new(2, &[16], 1, Activation::Tanh), &mut rng).unwrap();
//! let mut opt = Adam::new(AdamConfig::lr(1e-2), net.num_params());
//! let (x, y) = (vec![0.5, -0.5, 1.0, 0.0], vec![1.0, -1.0]); // [2, 2] -> [2, 1]
//! let mut cache = MlpCache::default();
//! let mut first = None;
//! for _ in 0..100 {
//!     let pred = net.forward(&x, 2, &mut cache).to_vec();
//!     let mut dy = vec![0.0; 2];
//!     let l = loss::mse(&pred, &y, 1.0, &mut dy);
//!     first.get_or_insert(l);
//!     let mut g = net.zero_grads();
//!     net.backward(&mut cache, &dy, &mut g, None);
//!     opt.step(&mut net.params, &g);
//! }
//! let pred = net.forward(&x, 2, &mut cache).to_vec();
//! assert!(loss::mse(&pred, &y, 0.0, &mut [0.0; 2]) < 0.1 * first.unwrap());
//! ```

pub mod activation;
pub mod dist;
pub mod io;
pub mod linalg;
pub mod loss;
pub mod mlp;
pub mod optim;

pub use activation::{fast_tanh, Activation};
pub use io::TensorStore;
pub use mlp::{Init, InputNorm, Mlp, MlpCache, MlpConfig};
pub use optim::{clip_global_norm, global_norm, Adam, AdamConfig};
