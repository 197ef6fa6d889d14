//! Behavioural tests of the adversarial methods on a tiny budget: the 2D task
//! with two modes, a few thousand demonstration steps and ~24k env steps.

use imitate::algos::{train, Learner, TrainConfig};
use imitate::data::build::build_demo_set;
use imitate::data::{DemoConfig, DemoSet};
use imitate::env::{make, make_expert, Env};
use imitate::metrics::{evaluate, BehaviourClassifier, ClassifierConfig, EvalConfig};

fn params() -> serde_json::Value {
    serde_json::json!({ "num_modes": 2 })
}

fn make_env() -> imitate::Result<Box<dyn Env>> {
    make("trajectory2d", Some(&params()))
}

fn demos() -> DemoSet {
    let mut env = make_env().unwrap();
    let mut ex = make_expert(env.spec()).unwrap();
    let cfg = DemoConfig {
        per_mode: 2000,
        label_fraction: 0.05,
        ..Default::default()
    };
    build_demo_set(env.as_mut(), ex.as_mut(), &cfg, &mut |_, _| {}).unwrap()
}

fn tiny(algo: &str, seed: u64) -> TrainConfig {
    let mut c = TrainConfig::for_method(algo).unwrap();
    c.env_params = params().as_object().unwrap().clone();
    c.total_env_steps = 24_000;
    c.seed = seed;
    c.ppo.n_envs = 16;
    c.ppo.n_steps = 60;
    c.ppo.epochs = 10;
    if !algo.starts_with("bc") {
        c.set("method.disc.batch", 256).unwrap();
        c.set("method.disc.updates", 10).unwrap();
    }
    c.eval = EvalConfig {
        steps_per_code: 1000,
        repeats: 1,
        every_env_steps: 0,
        sample_eps: false,
        ..Default::default()
    };
    c
}

fn classifier(d: &DemoSet) -> BehaviourClassifier {
    BehaviourClassifier::train(
        d,
        &ClassifierConfig {
            epochs: 5,
            ..Default::default()
        },
        &mut |_, _| {},
    )
    .unwrap()
}

fn final_nmi(algo: &str, seed: u64, d: &DemoSet, clf: &mut BehaviourClassifier) -> f64 {
    final_summary(algo, seed, d, clf).eval.unwrap().nmi
}

fn final_summary(
    algo: &str,
    seed: u64,
    d: &DemoSet,
    clf: &mut BehaviourClassifier,
) -> imitate::algos::TrainSummary {
    let (s, _) = train(
        &tiny(algo, seed),
        &make_env,
        d,
        Some(clf),
        None,
        &mut |_| Ok(()),
    )
    .unwrap();
    s
}

#[test]
fn classifier_separates_the_expert_modes() {
    let d = demos();
    let clf = classifier(&d);
    assert!(
        clf.heldout_accuracy > 0.85,
        "held-out accuracy {}",
        clf.heldout_accuracy
    );
}

#[test]
fn labels_let_ess_infogail_separate_modes_that_gail_does_not() {
    let d = demos();
    let mut clf = classifier(&d);
    let ess_runs: Vec<_> = (0..2)
        .map(|s| final_summary("ess-infogail", s, &d, &mut clf))
        .collect();
    let ess: Vec<f64> = ess_runs
        .iter()
        .map(|s| s.eval.as_ref().unwrap().nmi)
        .collect();
    let gail: Vec<f64> = (0..2).map(|s| final_nmi("gail", s, &d, &mut clf)).collect();
    // Fig. 6's measure: the semi-supervised Q^c names the modes of the expert rows
    // without labels, every mode (balanced accuracy).
    let qc: Vec<f64> = ess_runs
        .iter()
        .map(|s| s.qc_expert_accuracy.unwrap())
        .collect();
    eprintln!("Q^c balanced accuracy on the expert rows without labels {qc:?}");
    assert!(qc.iter().all(|&a| a > 0.5), "{qc:?}");
    for s in &ess_runs {
        // Every mode of the pool is measured (the held-back split alone holds
        // none of the largest mode), and the figure is their mean.
        let per_mode: Vec<f64> = s
            .qc_accuracy_per_mode
            .as_ref()
            .unwrap()
            .iter()
            .map(|a| a.unwrap())
            .collect();
        assert_eq!(per_mode.len(), d.num_modes);
        assert!(
            per_mode.iter().all(|a| (0.0..=1.0).contains(a)),
            "{per_mode:?}"
        );
        let mean = per_mode.iter().sum::<f64>() / per_mode.len() as f64;
        assert!((mean - s.qc_expert_accuracy.unwrap()).abs() < 1e-12);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    eprintln!("NMI ess-infogail {ess:?}, gail {gail:?}");
    assert!(mean(&ess) > 0.6, "Ess-InfoGAIL NMI {ess:?}");
    assert!(
        mean(&ess) > mean(&gail) + 0.3,
        "Ess-InfoGAIL {ess:?} vs GAIL {gail:?}"
    );
}

#[test]
fn gail_discriminator_learns_and_policy_moves_toward_the_experts() {
    let d = demos();
    let mut curve = Vec::new();
    train(&tiny("gail", 0), &make_env, &d, None, None, &mut |p| {
        curve.push((p.record.disc.gan_loss, p.record.disc.acc_expert));
        Ok(())
    })
    .unwrap();
    // Early on the discriminator wins easily; its loss is well below chance (ln 2).
    assert!(curve[2].0 < 0.6, "{curve:?}");
    // As the policy imitates, the discriminator's job gets harder: the loss rises again.
    let late = curve[curve.len() - 5..].iter().map(|c| c.0).sum::<f32>() / 5.0;
    assert!(late > curve[2].0, "{curve:?}");
}

#[test]
fn checkpoints_restore_the_same_policy() {
    checkpoint_round_trip(false);
}

/// With `obs_norm` the networks standardise the observation columns with the
/// demonstrations' statistics, and a checkpoint carries them.
#[test]
fn checkpoints_restore_the_observation_standardisation() {
    checkpoint_round_trip(true);
}

/// `learner` written to a checkpoint file and read into fresh networks.
fn reloaded(learner: &Learner, cfg: &TrainConfig) -> Learner {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.safetensors");
    learner.to_store(cfg).unwrap().save(&p).unwrap();
    let mut back = Learner::new(cfg, 10, 2, 2, &mut imitate::rng::seeded(99)).unwrap();
    back.load(&imitate::nn::TensorStore::load(&p).unwrap())
        .unwrap();
    back
}

/// A discriminator that sees the first 4 observation columns and no action
/// (`method.disc.obs_columns`, `method.disc.actions`) trains, its body's view
/// is the observations' standardisation with the other columns at
/// `inv_std = 0`, and a checkpoint carries that view.
#[test]
fn a_discriminator_on_some_columns_trains_and_round_trips() {
    let d = demos();
    let mut cfg = tiny("ess-infogail", 3);
    cfg.total_env_steps = 2000;
    cfg.set("obs_norm", true).unwrap();
    cfg.set("method.disc.obs_columns", 4).unwrap();
    cfg.set("method.disc.actions", false).unwrap();
    let (_, learner) = train(&cfg, &make_env, &d, None, None, &mut |_| Ok(())).unwrap();
    let obs = learner.ppo.policy.net.input_norm().cloned().unwrap();
    let view = learner
        .disc
        .as_ref()
        .unwrap()
        .body
        .input_norm()
        .cloned()
        .unwrap();
    assert_eq!(view.inv_std.len(), 10 + 2);
    assert_eq!(view.inv_std[..4], obs.inv_std[..4]);
    assert_eq!(view.mean[..10], obs.mean[..]);
    assert!(
        view.inv_std[4..].iter().all(|&s| s == 0.0),
        "{:?}",
        view.inv_std
    );
    let back = reloaded(&learner, &cfg);
    assert_eq!(back.disc.unwrap().body.input_norm(), Some(&view));
    // More columns than the env has: an error naming the key, not a panic.
    cfg.set("method.disc.obs_columns", 11).unwrap();
    let e = Learner::new(&cfg, 10, 2, 2, &mut imitate::rng::seeded(1))
        .err()
        .unwrap();
    assert!(e.to_string().contains("method.disc.obs_columns"), "{e}");
}

/// `bc_init_epochs`: cloning before the adversarial training lowers the
/// regression error epoch by epoch, moves the policy's deterministic action
/// toward the experts', and a run with it trains.
#[test]
fn cloning_gives_the_policy_a_head_start() {
    let d = demos();
    let cfg = tiny("ess-infogail", 3);
    let fresh = || Learner::new(&cfg, 10, 2, 2, &mut imitate::rng::seeded(5)).unwrap();
    let gap = |l: &mut Learner| -> f32 {
        // Mean |deterministic action − expert action| over the first 200 rows, code 0.
        let t = &d.data;
        use imitate::rl::LatentSource;
        let ld = l.latent.dim();
        let x: Vec<f32> = (0..200)
            .flat_map(|i| {
                let mut r = t.obs[i * 10..(i + 1) * 10].to_vec();
                r.extend((0..ld).map(|j| if j == 0 { 1.0 } else { 0.0 }));
                r
            })
            .collect();
        let (mut u, mut a, mut lp) = (vec![0.0; 400], vec![0.0; 400], vec![0.0; 200]);
        let mut rng = imitate::rng::seeded(0);
        l.ppo
            .policy
            .act(&x, 200, true, &mut rng, &mut u, &mut a, &mut lp);
        a.iter()
            .zip(&t.actions[..400])
            .map(|(p, e)| (p - e).abs())
            .sum::<f32>()
            / 400.0
    };
    let mut before = fresh();
    let g0 = gap(&mut before);
    let pretrained = |epochs| {
        let mut l = fresh();
        let mut c = imitate::algos::bc::adversarial_cloning(&l, &d, 1e-3, Default::default(), None)
            .unwrap();
        let mut rng = imitate::rng::seeded(7);
        let e = imitate::algos::bc::pretrain(&mut l, &mut c, epochs, &mut rng).unwrap();
        (l, e)
    };
    let (_, e1) = pretrained(1);
    let (mut ten, e10) = pretrained(10);
    assert!(e10 < e1, "error after 10 epochs {e10}, after 1 {e1}");
    let g10 = gap(&mut ten);
    assert!(g10 < 0.5 * g0, "action gap {g0} -> {g10}");
    let mut with = cfg.clone();
    with.total_env_steps = 2000;
    with.set("bc_init_epochs", 3).unwrap();
    with.set("bc_init_pseudo_labels", true).unwrap();
    let (_, mut after_init) = train(&with, &make_env, &d, None, None, &mut |_| Ok(())).unwrap();
    // Cloning steps after every PPO update (`bc_steps`) keep the policy
    // nearer the experts than the head start alone, and are logged.
    with.set("bc_steps", 20).unwrap();
    let mut mse = Vec::new();
    let (_, mut held) = train(&with, &make_env, &d, None, None, &mut |r| {
        mse.push(r.record.bc_mse);
        Ok(())
    })
    .unwrap();
    assert!(
        !mse.is_empty() && mse.iter().all(|e| e.is_finite()),
        "{mse:?}"
    );
    let (g_init, g_held) = (gap(&mut after_init), gap(&mut held));
    assert!(
        g_held < g_init,
        "action gap with bc_steps {g_held}, without {g_init}"
    );
    // Pseudo-labels from the labeled rows alone: labeled rows keep their
    // label, and the unlabeled rows' codes are mostly their true modes.
    let t = &d.data;
    let codes = imitate::algos::bc::pseudo_labels(&d, &with.classifier).unwrap();
    let lab = imitate::data::Split::Labeled as u8;
    let (mut right, mut n) = (0, 0);
    for (i, &code) in codes.iter().enumerate() {
        if t.split[i] == lab && t.label[i] >= 0 {
            assert_eq!(code, t.label[i]);
        } else if t.mode[i] >= 0 {
            n += 1;
            right += usize::from(code == t.mode[i]);
        }
    }
    assert!(
        n > 0 && right as f64 > 0.9 * n as f64,
        "{right} of {n} unlabeled rows"
    );
}

fn checkpoint_round_trip(obs_norm: bool) {
    let d = demos();
    let mut cfg = tiny("ess-infogail", 3);
    cfg.total_env_steps = 2000;
    cfg.set("obs_norm", obs_norm).unwrap();
    let (_, learner) = train(&cfg, &make_env, &d, None, None, &mut |_| Ok(())).unwrap();
    let norm = learner.ppo.policy.net.input_norm().cloned();
    assert_eq!(norm.is_some(), obs_norm);
    if let Some(n) = &norm {
        // The obs columns only (10 of the policy's 10 + K + ε inputs), with
        // the training rows' mean (the held-back split left out).
        let t = &d.data;
        assert_eq!(n.mean.len(), t.obs_dim);
        let (sum, rows) = (t.obs.chunks_exact(t.obs_dim).zip(&t.split))
            .filter(|(_, &s)| s != imitate::data::Split::HeldBack as u8)
            .fold((0.0f64, 0usize), |(a, n), (r, _)| {
                (a + f64::from(r[0]), n + 1)
            });
        assert!((f64::from(n.mean[0]) - sum / rows as f64).abs() < 1e-4);
        assert_eq!(learner.ppo.value.input_norm(), Some(n));
        assert_eq!(learner.disc.as_ref().unwrap().body.input_norm(), Some(n));
    }
    let mut back = reloaded(&learner, &cfg);
    assert_eq!(back.ppo.policy.net.params, learner.ppo.policy.net.params);
    assert_eq!(back.ppo.policy.net.input_norm().cloned(), norm);
    assert_eq!(back.latent.theta, learner.latent.theta);
    let mut clf = classifier(&d);
    let mut a = learner;
    let e = EvalConfig {
        steps_per_code: 200,
        repeats: 1,
        every_env_steps: 0,
        sample_eps: false,
        ..Default::default()
    };
    let r1 = evaluate(
        &make_env,
        &mut a.ppo.policy,
        &a.latent,
        &mut clf,
        &e,
        5,
        None,
    )
    .unwrap();
    let r2 = evaluate(
        &make_env,
        &mut back.ppo.policy,
        &back.latent,
        &mut clf,
        &e,
        5,
        None,
    )
    .unwrap();
    assert_eq!(r1, r2);
}

/// An evaluation with the demonstrations' action noise is seeded (the same
/// figures twice), is not the deterministic one, and refuses a negative σ.
#[test]
fn a_noisy_evaluation_is_seeded_and_not_the_deterministic_one() {
    let d = demos();
    let mut cfg = tiny("ess-infogail", 2);
    cfg.total_env_steps = 960;
    let (_, mut learner) = train(&cfg, &make_env, &d, None, None, &mut |_| Ok(())).unwrap();
    let mut clf = classifier(&d);
    let mut run = |action_noise: f32| {
        let e = EvalConfig {
            steps_per_code: 200,
            repeats: 1,
            every_env_steps: 0,
            action_noise,
            ..Default::default()
        };
        let (p, l) = (&mut learner.ppo.policy, &learner.latent);
        evaluate(&make_env, p, l, &mut clf, &e, 5, None)
    };
    let (plain, noisy, again) = (run(0.0).unwrap(), run(0.1).unwrap(), run(0.1).unwrap());
    assert_eq!(noisy, again);
    assert_ne!(noisy.task_reward_per_mode, plain.task_reward_per_mode);
    let err = run(-0.1).unwrap_err().to_string();
    assert!(err.contains("eval.action_noise"), "{err}");
}

#[test]
fn methods_that_need_labels_refuse_unlabeled_demos() {
    let mut d = demos();
    d.data = d.data.of_split(imitate::data::Split::Unlabeled);
    let err = train(
        &tiny("ess-infogail", 0),
        &make_env,
        &d,
        None,
        None,
        &mut |_| Ok(()),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("labeled"), "{err}");
    // InfoGAIL uses no labels and trains.
    let mut c = tiny("infogail", 0);
    c.total_env_steps = 960;
    train(&c, &make_env, &d, None, None, &mut |_| Ok(())).unwrap();
}

#[test]
fn ablations_differ_from_the_full_method_only_where_documented() {
    let table = |name: &str| (imitate::algos::entry(name).unwrap().defaults)();
    let (full, mut no_gs, mut no_rim) = (
        table("ess-infogail"),
        table("ess-infogail-no-gs"),
        table("ess-infogail-no-rim"),
    );
    assert_eq!(full["learnable_prior"].as_bool(), Some(true));
    assert_eq!(no_gs["learnable_prior"].as_bool(), Some(false));
    // fixed one-hot codes have nothing to pass straight through
    assert_eq!(no_gs["gumbel_hard"].as_bool(), Some(false));
    no_gs.insert("learnable_prior".into(), true.into());
    no_gs.insert("gumbel_hard".into(), full["gumbel_hard"].clone());
    assert_eq!(no_gs, full);
    no_rim.insert("rim".into(), full["rim"].clone());
    assert_eq!(no_rim, full);
    assert!(imitate::algos::entry("nope").is_err());
}

#[test]
fn every_method_config_survives_a_toml_round_trip() {
    // A run's config.toml must rebuild exactly the method that was trained.
    for m in imitate::algos::METHODS {
        let cfg = TrainConfig::for_method(m.name).unwrap();
        let back = TrainConfig::from_toml(&toml::to_string(&cfg).unwrap(), "test").unwrap();
        assert_eq!(back, cfg, "{}", m.name);
    }
}

#[test]
fn a_run_written_before_a_key_existed_reads_as_it_trained() {
    // Runs trained with soft Gumbel-softmax codes before `method.gumbel_hard`
    // existed, and before straight-through codes became the default.
    let dir = tempfile::tempdir().unwrap();
    let run = imitate::experiment::RunDir::create(dir.path(), false).unwrap();
    let ess = TrainConfig::for_method("ess-infogail").unwrap();
    assert!(ess.method["gumbel_hard"].as_bool().unwrap(), "the default");
    let mut old = toml::Table::try_from(&ess).unwrap();
    old["method"].as_table_mut().unwrap().remove("gumbel_hard");
    std::fs::write(
        dir.path().join("config.toml"),
        toml::to_string(&old).unwrap(),
    )
    .unwrap();
    let back = TrainConfig::from_run(&run).unwrap();
    assert_eq!(back.method["gumbel_hard"].as_bool(), Some(false));
    // a key the file has is kept, and a method without the key is left alone
    std::fs::write(
        dir.path().join("config.toml"),
        toml::to_string(&ess).unwrap(),
    )
    .unwrap();
    assert_eq!(TrainConfig::from_run(&run).unwrap(), ess);
    let gail = TrainConfig::for_method("gail").unwrap();
    std::fs::write(
        dir.path().join("config.toml"),
        toml::to_string(&gail).unwrap(),
    )
    .unwrap();
    assert_eq!(TrainConfig::from_run(&run).unwrap(), gail);
    // a hand-written config file takes today's defaults
    let text = toml::to_string(&old).unwrap();
    let today = TrainConfig::from_toml(&text, "c.toml").unwrap();
    assert_eq!(today.method["gumbel_hard"].as_bool(), Some(true));
}

#[test]
fn a_preset_lies_under_the_file_and_the_flags_and_the_run_records_it() {
    use imitate::algos::Preset;
    use toml::Value;
    let build = |text: &str, sets: &[(&str, Value)]| {
        let t: toml::Table = toml::from_str(text).unwrap();
        let sets: Vec<_> = sets
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        TrainConfig::build(Some(&t), &sets).unwrap()
    };
    let s = |v: &str| Value::String(v.into());
    // The paper's preset is the methods' own defaults, exactly.
    for m in imitate::algos::METHODS {
        let algo = format!("algo = \"{}\"\npreset = \"paper\"\n", m.name);
        assert_eq!(
            build(&algo, &[]),
            TrainConfig::for_method(m.name).unwrap(),
            "{}",
            m.name
        );
    }
    // Recommended puts each of its settings over the defaults of a method
    // that has the key, and leaves out those it lacks (GAIL: no skill prior).
    let rec = build("preset = \"recommended\"\n", &[]);
    assert_eq!(rec.preset, Preset::Recommended);
    assert_ne!(rec, TrainConfig::for_method("ess-infogail").unwrap());
    for (key, v) in Preset::Recommended.settings() {
        let t = toml::Table::try_from(&rec).unwrap();
        let got = key.split('.').fold(Value::Table(t), |n, p| n[p].clone());
        assert_eq!(got, v, "{key}");
    }
    let gail = build("algo = \"gail\"\n", &[("preset", s("recommended"))]);
    assert!(gail.obs_norm && !gail.method.contains_key("learnable_prior"));
    // The file's value and a flag win over the preset's; a flag's preset over the file's.
    let c = build("preset = \"recommended\"\nobs_norm = false\n", &[]);
    assert!(!c.obs_norm && c.method["learnable_prior"].as_bool() == Some(false));
    let c = build("preset = \"recommended\"\n", &[("preset", s("paper"))]);
    assert_eq!(c, TrainConfig::for_method("ess-infogail").unwrap());
    let c = build(
        "",
        &[
            ("preset", s("recommended")),
            ("obs_norm", Value::Boolean(false)),
        ],
    );
    assert!(!c.obs_norm && c.preset == Preset::Recommended);
    // No preset anywhere: the default one.
    assert_eq!(build("", &[]).preset, Preset::default());
    // An unknown preset is refused, naming the known ones.
    let t: toml::Table = toml::from_str("preset = \"fast\"\n").unwrap();
    let e = TrainConfig::build(Some(&t), &[]).unwrap_err().to_string();
    assert!(e.contains("preset") && e.contains("recommended"), "{e}");
    // The written config names its preset and reads back as the same run.
    let text = toml::to_string(&rec).unwrap();
    assert!(text.starts_with("preset = \"recommended\"\n"), "{text}");
    assert_eq!(TrainConfig::from_toml(&text, "c.toml").unwrap(), rec);
}

#[test]
fn a_run_written_before_presets_existed_reads_as_the_papers() {
    let dir = tempfile::tempdir().unwrap();
    let run = imitate::experiment::RunDir::create(dir.path(), false).unwrap();
    let paper = TrainConfig::for_method("ess-infogail").unwrap();
    let mut old = toml::Table::try_from(&paper).unwrap();
    old.remove("preset");
    // and a key that came with the recommended preset's needs
    old["method"]["disc"].as_table_mut().unwrap().remove("loss");
    let text = toml::to_string(&old).unwrap();
    std::fs::write(dir.path().join("config.toml"), &text).unwrap();
    assert_eq!(TrainConfig::from_run(&run).unwrap(), paper);
}

#[test]
fn a_config_file_trains_the_method_it_names_and_nothing_else() {
    // `algo` alone picks that method's defaults for [method].
    let c = TrainConfig::from_toml("algo = \"gail\"\npreset = \"paper\"\n", "c.toml").unwrap();
    assert_eq!(c, TrainConfig::for_method("gail").unwrap());
    let err = |text: &str| {
        TrainConfig::from_toml(text, "c.toml")
            .unwrap_err()
            .to_string()
    };
    // A misspelled key anywhere in a file is refused, naming it.
    let e = err("algo = \"gail\"\n[ppo]\nn_env = 3\n");
    assert!(e.contains("ppo.n_env"), "{e}");
    let e = err("seeed = 3\n");
    assert!(e.contains("seeed"), "{e}");
    // A setting of another method is refused: GAIL has no RIM, CGAIL's labels are not optional.
    let e = err("algo = \"gail\"\n[method.rim]\nprior = 1.0\n");
    assert!(e.contains("method.rim"), "{e}");
    let e = err("algo = \"cgail\"\n[method]\nfull_labels = false\n");
    assert!(e.contains("full_labels"), "{e}");
    let e = err("algo = \"foo\"\n");
    assert!(e.contains("unknown method `foo`"), "{e}");
    // Out-of-range values are refused by the method's validate().
    let e = err("algo = \"ess-infogail\"\n[method]\ngumbel_tau = 0.0\n");
    assert!(e.contains("method.gumbel_tau"), "{e}");
    let e = err("algo = \"ess-infogail\"\n[method]\nuniform_mix = 1.0\n");
    assert!(e.contains("method.uniform_mix"), "{e}");
    let e = err("algo = \"triple-gail\"\n[method.selector]\nomega = 1.5\n");
    assert!(e.contains("method.selector.omega"), "{e}");
    let e = err("algo = \"bc\"\n[method]\nepochs = 0\n");
    assert!(e.contains("method.epochs"), "{e}");
    let e = err("[method.disc]\nbatch = 0\n");
    assert!(e.contains("method.disc.batch"), "{e}");
}

#[test]
fn missing_labels_are_a_data_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.npz");
    let mut d = demos();
    d.data = d.data.of_split(imitate::data::Split::Unlabeled);
    d.save(&p, false).unwrap();
    let d = DemoSet::load(&p).unwrap();
    for algo in ["ess-infogail", "triple-gail", "bc"] {
        let err = train(&tiny(algo, 0), &make_env, &d, None, None, &mut |_| Ok(()))
            .err()
            .unwrap();
        assert!(matches!(err, imitate::Error::Data { .. }), "{algo}: {err}");
        let e = err.to_string();
        assert!(e.contains("d.npz") && e.contains("labeled"), "{algo}: {e}");
    }
}

/// At this tiny budget (24k env steps) whether a run separates the modes is
/// close to a coin flip per seed (measured over 8 seeds: CGAIL and ACGAIL
/// end near NMI 1 in about half of them, near 0 in the rest; GAIL never
/// above 0.11), so a mean over two seeds passes or fails by luck. What must
/// hold: a labeled method separates the modes fully in some seeds and GAIL,
/// which never sees a label, in none.
#[test]
fn fully_labeled_methods_separate_modes() {
    let d = demos();
    let mut clf = classifier(&d);
    let mut nmis =
        |algo: &str| -> Vec<f64> { (0..8).map(|s| final_nmi(algo, s, &d, &mut clf)).collect() };
    let (cgail, acgail, gail) = (nmis("cgail"), nmis("acgail"), nmis("gail"));
    eprintln!("NMI per seed: cgail {cgail:?}, acgail {acgail:?}, gail {gail:?}");
    let max = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(
        max(&gail) < 0.3,
        "GAIL separated modes it has no labels for: {gail:?}"
    );
    for (name, v) in [("CGAIL", &cgail), ("ACGAIL", &acgail)] {
        assert!(max(v) > 0.9, "{name} never separated the modes: {v:?}");
        assert!(mean(v) > mean(&gail) + 0.2, "{name} {v:?} vs GAIL {gail:?}");
    }
}

#[test]
fn intention_gan_learns_a_posterior_over_its_intentions() {
    // Balanced demonstrations: without labels the intentions can still become
    // distinguishable (which intention maps to which mode is arbitrary).
    let mut env = make_env().unwrap();
    let mut ex = make_expert(env.spec()).unwrap();
    let cfg = DemoConfig {
        per_mode: 2000,
        imbalance_ratio: 1.0,
        label_fraction: 0.05,
        ..Default::default()
    };
    let d = build_demo_set(env.as_mut(), ex.as_mut(), &cfg, &mut |_, _| {}).unwrap();
    let (mut first, mut late) = (0.0, 0.0);
    for seed in 0..2 {
        let mut cfg = tiny("intention-gan", seed);
        cfg.total_env_steps = 48_000;
        let mut acc = Vec::new();
        let (_, learner) = train(&cfg, &make_env, &d, None, None, &mut |p| {
            acc.push(p.record.disc.qc_policy_acc);
            Ok(())
        })
        .unwrap();
        // The entropy bonus λ_H reaches PPO.
        assert!((learner.ppo.config.entropy_coef - cfg.ppo.entropy_coef - 1e-3).abs() < 1e-9);
        first += acc[0] / 2.0;
        late += acc[acc.len() - 5..].iter().sum::<f32>() / 10.0;
    }
    eprintln!("posterior accuracy on policy data: first {first}, late {late}");
    assert!(
        late > 0.75 && late > first + 0.1,
        "first {first}, late {late}"
    );
}

#[test]
fn per_mode_behaviour_cloning_follows_its_label_and_unconditional_does_not() {
    let d = demos();
    let mut clf = classifier(&d);
    let run = |algo: &str, clf: &mut BehaviourClassifier| {
        let mut cfg = tiny(algo, 0);
        cfg.set("method.epochs", 100).unwrap();
        let (s, _) = train(&cfg, &make_env, &d, Some(clf), None, &mut |_| Ok(())).unwrap();
        s.eval.unwrap()
    };
    let per_mode = run("bc", &mut clf);
    let uncond = run("bc-unconditional", &mut clf);
    eprintln!(
        "bc NMI {} reward {}, unconditional NMI {}",
        per_mode.nmi, per_mode.task_reward, uncond.nmi
    );
    assert!(per_mode.nmi > 0.6, "{per_mode:?}");
    assert!(uncond.nmi < 0.2, "{uncond:?}");
    assert!(per_mode.task_reward > uncond.task_reward);
}

#[test]
fn elastic_infogail_contrastive_loss_falls_and_its_prior_moves() {
    let d = demos();
    let mut cfg = tiny("elastic-infogail", 0);
    cfg.total_env_steps = 12_000;
    let mut rec = Vec::new();
    train(&cfg, &make_env, &d, None, None, &mut |p| {
        rec.push((p.record.disc.contrastive, p.record.prior_max));
        Ok(())
    })
    .unwrap();
    let (first, last) = (rec[0], rec[rec.len() - 1]);
    eprintln!(
        "contrastive {} -> {}, p(c) max {} -> {}",
        first.0, last.0, first.1, last.1
    );
    // ln(256) = 5.55 is chance for a batch of 256.
    assert!(last.0 < first.0 - 0.1 && last.0 < 5.0, "{rec:?}");
    // Learned, not fixed: p(c) leaves its start (which way, and how far, in
    // 12k steps depends on the seed's stream: +0.034, -0.001 and +0.002
    // measured on three streams).
    assert!(
        (last.1 - first.1).abs() > 5e-4,
        "p(c) did not move: {rec:?}"
    );
}

#[test]
fn triple_gail_selector_labels_the_unlabeled_demos_and_codes_separate_modes() {
    let d = demos();
    let mut clf = classifier(&d);
    let (mut nmi, mut sel_acc) = (0.0, 0.0);
    for seed in 0..2 {
        let (s, learner) = train(
            &tiny("triple-gail", seed),
            &make_env,
            &d,
            Some(&mut clf),
            None,
            &mut |_| Ok(()),
        )
        .unwrap();
        nmi += s.eval.unwrap().nmi / 2.0;
        // The selector's labels of the unlabeled split against the true modes
        // (which training never saw).
        let u = d.data.of_split(imitate::data::Split::Unlabeled);
        let x: Vec<f32> = (0..u.len())
            .flat_map(|i| {
                let (o, a) = (u.obs_dim, u.act_dim);
                u.obs[i * o..(i + 1) * o]
                    .iter()
                    .chain(&u.actions[i * a..(i + 1) * a])
                    .copied()
                    .collect::<Vec<_>>()
            })
            .collect();
        // The selector, restored from the run's tensors.
        let store = learner.to_store(&tiny("triple-gail", seed)).unwrap();
        let mut sel = imitate::algos::triple_gail::Selector::new(
            u.obs_dim + u.act_dim,
            2,
            &Default::default(),
            &mut imitate::rng::seeded(0),
        )
        .unwrap();
        sel.net.load("selector", &store).unwrap();
        let z = sel.logits(&x, u.len());
        let hits = z
            .chunks_exact(2)
            .zip(&u.mode)
            .filter(|(r, &m)| (r[1] > r[0]) as i64 == m)
            .count();
        sel_acc += hits as f64 / u.len() as f64 / 2.0;
    }
    let gail = (0..2)
        .map(|s| final_nmi("gail", s, &d, &mut clf))
        .sum::<f64>()
        / 2.0;
    eprintln!("triple-gail NMI {nmi}, selector accuracy on unlabeled {sel_acc}, gail NMI {gail}");
    assert!(sel_acc > 0.8, "selector accuracy {sel_acc}");
    assert!(
        nmi > 0.5 && nmi > gail + 0.2,
        "Triple-GAIL {nmi} vs GAIL {gail}"
    );
}

/// `method.uniform_mix` reaches the latent space of Ess-InfoGAIL (not of its
/// \GS ablation, which has no learned `p(c)` to mix with), and a run with
/// it trains to finite metrics, its `p(c)` still learning.
#[test]
fn uniform_mix_reaches_the_skill_distribution_and_trains() {
    let mut rng = imitate::rng::seeded(0);
    let mut cfg = tiny("ess-infogail", 0);
    cfg.set("method.uniform_mix", 0.5).unwrap();
    let l = Learner::new(&cfg, 4, 2, 2, &mut rng).unwrap();
    assert_eq!(l.latent.uniform_mix, 0.5);
    let mut gs = tiny("ess-infogail-no-gs", 0);
    gs.set("method.uniform_mix", 0.5).unwrap();
    assert_eq!(
        Learner::new(&gs, 4, 2, 2, &mut rng)
            .unwrap()
            .latent
            .uniform_mix,
        0.0
    );
    let d = demos();
    let mut finite = true;
    let (s, learner) = train(&cfg, &make_env, &d, None, None, &mut |p| {
        finite &= p.record.disc.gan_loss.is_finite() && p.record.reward_mean.is_finite();
        Ok(())
    })
    .unwrap();
    assert!(finite && s.iterations > 0);
    assert!(
        learner.latent.theta.iter().any(|&t| t != 0.0),
        "p(c) did not learn"
    );
}

/// `method.encoder_code_weights` reaches `D`'s loss (other GAN losses than
/// without it, from the first iteration on, where the rollout's codes follow
/// the initial uniform `p(c)` but `Q^c` does not yet split the expert rows
/// evenly) and trains to finite metrics.
#[test]
fn encoder_code_weights_reach_the_discriminators_loss() {
    let d = demos();
    let run = |on: bool| {
        let mut cfg = tiny("ess-infogail", 0);
        cfg.set("method.encoder_code_weights", on).unwrap();
        let mut losses = Vec::new();
        train(&cfg, &make_env, &d, None, None, &mut |p| {
            losses.push(p.record.disc.gan_loss);
            Ok(())
        })
        .unwrap();
        losses
    };
    let (off, on) = (run(false), run(true));
    assert!(on.iter().all(|l| l.is_finite()), "{on:?}");
    assert_ne!(off[0], on[0], "the weights changed nothing");
}

/// `matmul = "bf16"` (AMX tiles) learns what f32 products learn: the same
/// bar as Ess-InfoGAIL's at f32 above, with other bits (the setting reaches
/// the kernels). Where the CPU has no AMX, the run is refused naming the key.
#[test]
fn bf16_products_learn_what_f32_products_learn() {
    use imitate::nn::linalg::Precision;
    let d = demos();
    let mut clf = classifier(&d);
    let run = |matmul: Precision, seed: u64, clf: &mut BehaviourClassifier| {
        let mut c = tiny("ess-infogail", seed);
        // A step well below a bf16 step at 1.0 (0.008), where rounded
        // operands would bias the finite difference. (The CPU's bf16 is
        // checked when the run starts, not by `set`.)
        c.set("method.disc.gp_sigma", 1e-3).unwrap();
        c.matmul = matmul;
        let mut losses = Vec::new();
        let r = train(&c, &make_env, &d, Some(clf), None, &mut |p| {
            losses.push((p.record.disc.gan_loss, p.record.disc.grad_penalty));
            Ok(())
        });
        r.map(|(s, _)| (s.eval.unwrap().nmi, losses))
    };
    if !Precision::Bf16.available() {
        let e = run(Precision::Bf16, 0, &mut clf).unwrap_err().to_string();
        assert!(e.contains("matmul") && e.contains("AMX"), "{e}");
        eprintln!("no AMX-BF16 here: only the refusal is checked");
        return;
    }
    let (_, f32_losses) = run(Precision::F32, 0, &mut clf).unwrap();
    let runs: Vec<_> = (0..2)
        .map(|s| run(Precision::Bf16, s, &mut clf).unwrap())
        .collect();
    assert_ne!(runs[0].1, f32_losses, "bf16 gave the f32 bits");
    assert!(runs
        .iter()
        .all(|r| r.1.iter().all(|l| l.0.is_finite() && l.1.is_finite())));
    // The penalty's finite difference is taken in f32: in the first
    // iteration (the same weights at first) it matches the f32 run's, to
    // 0.04% here. Taken at bf16 it came out 4% larger (the hidden layers'
    // rounded inputs).
    let (gp16, gp32) = (runs[0].1[0].1, f32_losses[0].1);
    eprintln!("first iteration's gradient penalty: bf16 {gp16}, f32 {gp32}");
    assert!(
        (gp16 - gp32).abs() < 0.01 * gp32,
        "bf16 {gp16} vs f32 {gp32}"
    );
    let nmi: Vec<f64> = runs.iter().map(|r| r.0).collect();
    eprintln!("NMI ess-infogail at bf16 {nmi:?}");
    assert!(nmi.iter().sum::<f64>() / 2.0 > 0.6, "{nmi:?}");
}

/// `lr_anneal` brings the policy's rate from its set value down to `to` ×
/// it by the last update, and `eval.final_repeats` makes the last
/// evaluation longer than those along the way.
#[test]
fn rates_decay_to_their_end_value_and_the_last_evaluation_takes_its_repeats() {
    let d = demos();
    let mut clf = classifier(&d);
    let mut cfg = tiny("ess-infogail", 0);
    cfg.total_env_steps = 8 * cfg.ppo.batch_size();
    cfg.set("ppo.kl_schedule.enabled", false).unwrap();
    cfg.set("lr_anneal.from", 0.5).unwrap();
    cfg.set("lr_anneal.to", 0.1).unwrap();
    cfg.eval.every_env_steps = 4 * cfg.ppo.batch_size();
    cfg.set("eval.final_repeats", 3).unwrap();
    let (mut lrs, mut evals) = (Vec::new(), Vec::new());
    train(&cfg, &make_env, &d, Some(&mut clf), None, &mut |p| {
        lrs.push(p.record.ppo.policy_lr);
        if let Some(e) = &p.record.eval {
            evals.push(e.counts.iter().flatten().sum::<f64>());
        }
        Ok(())
    })
    .unwrap();
    let lr = cfg.ppo.policy_lr;
    assert_eq!(lrs.len(), 8);
    assert!(lrs[..5].iter().all(|&x| x == lr), "{lrs:?}");
    assert!(lrs.windows(2).all(|w| w[1] <= w[0]), "{lrs:?}");
    // the last update: 7/8 of the way, 3/4 of the decay to 0.1
    assert!((lrs[7] / lr - (1.0 - 0.9 * 0.75)).abs() < 1e-5, "{lrs:?}");
    assert_eq!(evals.len(), 2, "{evals:?}");
    assert_eq!(evals[1], 3.0 * evals[0], "{evals:?}");
    // and a decay the KL schedule would fight is refused, naming the key
    let e = cfg
        .set("ppo.kl_schedule.enabled", true)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("lr_anneal.from") && e.contains("kl_schedule"),
        "{e}"
    );
}
