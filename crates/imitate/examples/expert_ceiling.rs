//! What NMI / ENT would a perfect imitator get? Rolls out the scripted experts
//! (with their training noise and without it) through the evaluation protocol
//! and the behaviour classifier. Run:
//! `cargo run --release -p imitate --example expert_ceiling [-- trajectory2d]`.

use imitate::data::build::build_demo_set;
use imitate::data::DemoConfig;
use imitate::env::{make, make_expert, Expert};
use imitate::metrics::{ent, nmi, BehaviourClassifier, ClassifierConfig};
use imitate::rng::seeded;

fn main() -> imitate::Result<()> {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "trajectory2d".into());
    let mut env = make(&name, None)?;
    let spec = env.spec().clone();
    let mut ex = make_expert(&spec)?;
    let demos = build_demo_set(
        env.as_mut(),
        ex.as_mut(),
        &DemoConfig::default(),
        &mut |_, _| {},
    )?;
    let mut clf = BehaviourClassifier::train(&demos, &ClassifierConfig::default(), &mut |_, _| {})?;
    println!("classifier held-out accuracy {:.4}", clf.heldout_accuracy);
    for noise in [None, Some(0.0)] {
        let mut params = spec.params.clone();
        if let Some(n) = noise {
            params["expert_noise"] = serde_json::json!(n);
        }
        let cfg = serde_json::from_value(params.clone()).unwrap();
        let mut expert: Box<dyn Expert> = Box::new(imitate::env::Trajectory2dExpert::new(cfg));
        let k = spec.num_modes;
        let mut counts = vec![vec![0.0; k]; k];
        let mut rng = seeded(3);
        let (mut obs, mut act) = (vec![0.0; spec.obs_dim], vec![0.0; spec.act_dim]);
        for (j, row) in counts.iter_mut().enumerate() {
            for e in 0..17 {
                env.reset(e, Some(j), &mut obs);
                loop {
                    expert.act(env.as_ref(), &obs, j, &mut rng, &mut act);
                    let r = env.step(&act, &mut obs);
                    let mut x = obs.clone();
                    x.extend_from_slice(&act);
                    row[clf.predict(&x)[0]] += 1.0;
                    if r.done() {
                        break;
                    }
                }
            }
        }
        println!(
            "expert noise {:?}: NMI {:.3} ENT {:.3} counts {:?}",
            noise.unwrap_or(spec.params["expert_noise"].as_f64().unwrap() as f32),
            nmi(&counts),
            ent(&counts),
            counts
        );
    }
    Ok(())
}
