//! `imitate sweep`: a tiny grid on two local jobs, run again (nothing to do),
//! with an interrupted cell (resumed) and a failing variant (retried once,
//! then reported; the other cells still finish).

mod common;
use common::imitate;

const SPEC: &str = r#"
name = "tiny"
envs = ["trajectory2d"]
methods = ["gail", "ess-infogail"]
seeds = [0, 1]

[budget]
trajectory2d = 4800

[set]
"ppo.n_envs" = 16
"ppo.n_steps" = 60
"ppo.epochs" = 2
"method.disc.updates" = 2
"method.disc.batch" = 64
"eval.steps_per_code" = 120
"eval.repeats" = 1
"classifier.epochs" = 1
"resume_every" = 1
"threads" = 1

[demos.trajectory2d]
per_mode = 600
label_fraction = 0.05
"#;

fn status(d: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(d.join("sw/sweep.json")).unwrap()).unwrap()
}

#[test]
fn a_sweep_runs_every_cell_once_resumes_and_reports_failures() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    std::fs::write(d.join("s.toml"), SPEC).unwrap();
    let (ok, log) = imitate(d, &["sweep", "s.toml", "--dir", "sw", "--jobs", "2"]);
    assert!(ok, "{log}");
    assert!(log.contains("4 cells, 0 already done, 4 to run"), "{log}");
    let st = status(d);
    for id in ["gail/s0", "gail/s1", "ess-infogail/s0", "ess-infogail/s1"] {
        let cell = format!("trajectory2d/base/{id}");
        assert_eq!(st["cells"][&cell]["status"], "done", "{cell}: {st}");
        assert!(d.join("sw").join(&cell).join("summary.json").is_file());
    }
    // The demonstrations were built once, for all four cells.
    assert_eq!(std::fs::read_dir(d.join("sw/demos")).unwrap().count(), 1);
    // Nothing left to do.
    let (ok, log) = imitate(d, &["sweep", "s.toml", "--dir", "sw"]);
    assert!(ok && log.contains("4 already done, 0 to run"), "{log}");
    // Records left "running" by sweeps that ended: one whose process is gone,
    // one whose process (this test) is alive.
    let mut st = status(d);
    let mut gone = std::process::Command::new("true").spawn().unwrap();
    gone.wait().unwrap();
    let (dead, alive) = (
        "trajectory2d/base/ess-infogail/s0",
        "trajectory2d/base/ess-infogail/s1",
    );
    st["cells"][dead]["status"] = "running".into();
    st["cells"][dead]["pid"] = gone.id().into();
    st["cells"][alive]["status"] = "running".into();
    st["cells"][alive]["pid"] = std::process::id().into();
    std::fs::write(d.join("sw/sweep.json"), st.to_string()).unwrap();
    // A run of a part keeps the other cells' records, and a cell found done
    // keeps the record of the run that trained it.
    let (ok, log) = imitate(
        d,
        &["sweep", "s.toml", "--dir", "sw", "--cells", "*/gail/s1"],
    );
    assert!(ok && log.contains("1 cell, 1 already done"), "{log}");
    let st = status(d);
    assert_eq!(st["cells"][dead]["status"], "interrupted", "{st}");
    assert_eq!(st["cells"][alive]["status"], "running", "{st}");
    assert_eq!(st["cells"].as_object().unwrap().len(), 4, "{st}");
    assert_eq!(
        st["cells"]["trajectory2d/base/ess-infogail/s0"]["attempts"], 1,
        "{st}"
    );
    assert_eq!(
        st["cells"]["trajectory2d/base/gail/s1"]["attempts"], 1,
        "{st}"
    );
    // A part of the grid by glob.
    let (ok, log) = imitate(
        d,
        &[
            "sweep",
            "s.toml",
            "--dir",
            "sw",
            "--dry-run",
            "--cells",
            "*/gail/s[1-9]",
        ],
    );
    assert!(
        ok && log.trim() == "done   trajectory2d/base/gail/s1",
        "{log}"
    );
    let (ok, log) = imitate(
        d,
        &["sweep", "s.toml", "--dir", "sw", "--cells", "reacher6/*"],
    );
    assert!(
        !ok && log.contains("no cell of s.toml matches --cells reacher6/*"),
        "{log}"
    );
    // The paper's Table 1 from the sweep: each method's seeds beside the paper's figures.
    let (ok, log) = imitate(d, &["report", "--table1", "sw", "--out", "t1.md"]);
    assert!(ok, "{log}");
    let t1 = std::fs::read_to_string(d.join("t1.md")).unwrap();
    let row = |m: &str| {
        t1.lines()
            .find(|l| l.starts_with(&format!("| {m} |")))
            .unwrap_or_default()
            .to_string()
    };
    assert!(
        row("gail").contains("| 2/2 |") && row("gail").contains("| 0.392 |"),
        "{t1}"
    );
    assert!(
        row("ess-infogail").contains("| 0.910 |") && row("ess-infogail").contains("| 0.131 |"),
        "{t1}"
    );
    assert!(!t1.contains("acgail") && t1.contains("imbalance"), "{t1}");
    // Fig. 5 from the same sweep: the normalised task reward curves.
    let (ok, log) = imitate(d, &["report", "--fig5", "sw", "--out", "fig5.png"]);
    assert!(
        ok && log.contains("task reward per mode of the experts"),
        "{log}"
    );
    assert!(std::fs::metadata(d.join("fig5.png")).unwrap().len() > 10_000);
    // An interrupted sweep: killed once a cell has a
    // resume point; run again, the cell continues from it and ends as an
    // uninterrupted one.
    let one = SPEC
        .replace(
            "methods = [\"gail\", \"ess-infogail\"]",
            "methods = [\"gail\"]",
        )
        .replace("seeds = [0, 1]", "seeds = [0]")
        .replace("trajectory2d = 4800", "trajectory2d = 57600");
    std::fs::write(d.join("one.toml"), one).unwrap();
    let (ok, log) = imitate(d, &["sweep", "one.toml", "--dir", "full"]);
    assert!(ok, "{log}");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_imitate"))
        .args(["sweep", "one.toml", "--dir", "cut", "-q"])
        .current_dir(d)
        .spawn()
        .unwrap();
    let point = d.join("cut/trajectory2d/base/gail/s0/checkpoints/resume.safetensors");
    let t0 = std::time::Instant::now();
    while !point.exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(std::time::Duration::from_millis(50));
    let interrupted = child.try_wait().unwrap().is_none();
    // SIGKILL the sweep alone: the cell it was training notices and stops too.
    child.kill().unwrap();
    let _ = child.wait();
    assert!(interrupted, "the sweep finished before it could be killed");
    let metrics = d.join("cut/trajectory2d/base/gail/s0/metrics.csv");
    let metrics_len = || std::fs::metadata(&metrics).map_or(0, |m| m.len());
    std::thread::sleep(std::time::Duration::from_millis(300));
    let len = metrics_len();
    std::thread::sleep(std::time::Duration::from_millis(600));
    assert_eq!(
        len,
        metrics_len(),
        "an orphaned cell kept training after the sweep died"
    );
    let (ok, log) = imitate(d, &["sweep", "one.toml", "--dir", "cut", "--dry-run"]);
    assert!(
        ok && log.contains("resume trajectory2d/base/gail/s0"),
        "{log}"
    );
    let (ok, log) = imitate(d, &["sweep", "one.toml", "--dir", "cut"]);
    assert!(ok, "{log}");
    let metrics = |root: &str| -> Vec<String> {
        let text =
            std::fs::read_to_string(d.join(root).join("trajectory2d/base/gail/s0/metrics.csv"))
                .unwrap();
        text.lines()
            .map(|l| {
                l.split(',')
                    .enumerate()
                    .filter(|(i, _)| *i != 2)
                    .map(|(_, v)| v)
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect()
    };
    assert_eq!(metrics("cut"), metrics("full"), "the resumed cell differs");
    // A key no method takes is refused when the spec loads, before any cell trains.
    let typo = format!("{SPEC}\n[[variant]]\nname = \"bad\"\nset = {{ \"ppo.gamma\" = 2.0 }}\n");
    std::fs::write(d.join("t.toml"), typo).unwrap();
    let (ok, log) = imitate(d, &["sweep", "t.toml", "--dir", "sw1"]);
    assert!(
        !ok && log.contains("ppo.gamma") && log.contains("variant `bad`"),
        "{log}"
    );
    assert!(
        !d.join("sw1/trajectory2d").exists(),
        "a cell trained: {log}"
    );
    // A variant that cannot run (its demonstration file is damaged): retried
    // once, reported, the others finish.
    let bad = format!("{SPEC}\n[[variant]]\nname = \"ok\"\n\n[[variant]]\nname = \"bad\"\ndemos = {{ imbalance = 3.0 }}\n");
    std::fs::write(d.join("b.toml"), &bad).unwrap();
    let spec = imitate::sweep::SweepSpec::load(&d.join("b.toml")).unwrap();
    let cells = spec.cells(&d.join("sw2"));
    let damaged = &cells.iter().find(|c| c.variant == "bad").unwrap().demos;
    std::fs::create_dir_all(damaged.parent().unwrap()).unwrap();
    std::fs::write(damaged, b"not an npz file").unwrap();
    let (ok, log) = imitate(d, &["sweep", "b.toml", "--dir", "sw2", "--jobs", "2"]);
    assert!(!ok, "{log}");
    let name = damaged.file_name().unwrap().to_string_lossy();
    assert!(
        log.contains("4 of 8 cells failed") && log.contains(name.as_ref()),
        "{log}"
    );
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("sw2/sweep.json")).unwrap()).unwrap();
    assert_eq!(st["cells"]["trajectory2d/ok/gail/s0"]["status"], "done");
    assert_eq!(st["cells"]["trajectory2d/bad/gail/s0"]["status"], "failed");
    assert_eq!(st["cells"]["trajectory2d/bad/gail/s0"]["attempts"], 2);
}

#[test]
fn every_committed_spec_parses_and_expands() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments");
    let mut n = 0;
    for e in std::fs::read_dir(&root).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            // On every machine: a spec's bf16 cells are refused when they
            // run where the CPU lacks bf16, not when the spec is read.
            let spec = imitate::sweep::SweepSpec::load(&p)
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert!(!spec.cells(std::path::Path::new("x")).is_empty());
            n += 1;
        }
    }
    assert!(n >= 1);
}

#[test]
fn the_papers_figures_are_drawn_from_a_sweep() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let spec = SPEC
        .replace(r#"methods = ["gail", "ess-infogail"]"#, r#"methods = ["ess-infogail"]"#)
        .replace("seeds = [0, 1]", "seeds = [0]")
        + "\n[[variant]]\nname = \"l5\"\ndemos = { label_fraction = 0.05 }\n\n[[variant]]\nname = \"l20\"\ndemos = { label_fraction = 0.2, experts = \"elsewhere\" }\nset = { total_env_steps = 2880, \"eval.final_repeats\" = 2 }\n";
    std::fs::write(d.join("f.toml"), spec).unwrap();
    let (ok, log) = imitate(d, &["sweep", "f.toml", "--dir", "f", "--jobs", "2"]);
    assert!(ok, "{log}");
    let (ok, log) = imitate(d, &["report", "--fig6", "f", "--out", "fig6.png"]);
    assert!(ok, "{log}");
    // One row per labeled fraction, each with its seed's Q^c accuracy.
    assert!(
        log.contains("| ess-infogail | 5% | 1 |") && log.contains("| ess-infogail | 20% | 1 |"),
        "{log}"
    );
    assert!(std::fs::metadata(d.join("fig6.png")).unwrap().len() > 10_000);
    // The same table beside the figure, linking it; not overwritten unasked.
    let md = std::fs::read_to_string(d.join("fig6.md")).unwrap();
    assert!(
        md.contains("| ess-infogail | 5% | 1 |") && md.contains("](fig6.png)"),
        "{md}"
    );
    let (ok, log) = imitate(d, &["report", "--fig6", "f", "--out", "other.png"]);
    assert!(ok, "{log}");
    std::fs::write(d.join("mine.md"), "notes").unwrap();
    let (ok, log) = imitate(d, &["report", "--fig6", "f", "--out", "mine.png"]);
    assert!(!ok && log.contains("mine.md"), "{log}");
    assert_eq!(std::fs::read_to_string(d.join("mine.md")).unwrap(), "notes");
    // Fig. 5 needs the base variant; this sweep has none: a clear error.
    let (ok, log) = imitate(d, &["report", "--fig5", "f", "--out", "fig5.png"]);
    assert!(
        !ok && log.contains("no finished cell of trajectory2d"),
        "{log}"
    );
    let (ok, log) = imitate(d, &["report", "--fig6", "f"]);
    assert!(!ok && log.contains("--out"), "{log}");
    // Every variant beside the others, without paper columns.
    let (ok, v) = imitate(d, &["report", "--variants", "f"]);
    assert!(ok, "{v}");
    for l in ["l5", "l20"] {
        let row = v
            .lines()
            .find(|x| x.starts_with(&format!("| {l} · ess-infogail | 1/1 |")))
            .unwrap_or_else(|| panic!("no row of {l}: {v}"));
        assert_eq!(row.matches('|').count(), 10, "{row}");
        // and each finished seed on its own row of the per-seed table
        let seed_row = v
            .lines()
            .find(|x| x.starts_with(&format!("| {l} · ess-infogail · s0 | 1/1 |")))
            .unwrap_or_else(|| panic!("no per-seed row of {l}: {v}"));
        assert_eq!(seed_row.matches('|').count(), 10, "{seed_row}");
    }
    assert!(v.contains("### trajectory2d, per seed"), "{v}");
    assert!(
        v.contains("1 the experts of the demonstrations (scripted: "),
        "{v}"
    );
    // A variant's own demonstrations are named, and normalised against their
    // experts (on the 2D task the scripted ones, whatever the folder).
    assert!(
        v.contains("Variant `l20`'s demonstrations: `imitate demos --per-mode 600 --label-fraction 0.2 --experts elsewhere`."),
        "{v}"
    );
    assert!(
        v.contains(
            "Variant `l20` is normalised against its own demonstrations' experts (scripted: "
        ),
        "{v}"
    );
    // A variant's own budget and last evaluation are named beside the sweep's.
    assert!(
        v.contains("4800 env steps per run, variant l20: 2880;"),
        "{v}"
    );
    assert!(
        v.contains(
            "the last evaluation over 1 repeat of 120 steps per code, variant l20: 2 repeats."
        ),
        "{v}"
    );
    // A part of the sweep: only the variants with a matching cell, and the
    // command that made it, so the page can be regenerated.
    let (ok, v) = imitate(d, &["report", "--variants", "f", "--cells", "*/l20/*"]);
    assert!(ok, "{v}");
    assert!(v.contains("| l20 · ess-infogail | 1/1 |"), "{v}");
    assert!(!v.contains("| l5 · "), "{v}");
    assert!(
        v.contains("`imitate report --variants f --cells '*/l20/*'` (1 cells"),
        "{v}"
    );
    let (ok, log) = imitate(d, &["report", "--variants", "f", "--cells", "*/l7/*"]);
    assert!(
        !ok && log.contains("no cell of f matches --cells */l7/*"),
        "{log}"
    );
    // Table 2: a row per imbalance and method, beside the paper's figures.
    let spec = SPEC.replace(r#"methods = ["gail", "ess-infogail"]"#, r#"methods = ["infogail", "ess-infogail"]"#)
        .replace("seeds = [0, 1]", "seeds = [0]")
        + "\n[[variant]]\nname = \"imb20\"\ndemos = { imbalance = 20.0 }\n\n[[variant]]\nname = \"imb100\"\ndemos = { imbalance = 100.0 }\n";
    std::fs::write(d.join("t2.toml"), spec).unwrap();
    let (ok, log) = imitate(d, &["sweep", "t2.toml", "--dir", "t2", "--jobs", "2"]);
    assert!(ok, "{log}");
    let (ok, t2) = imitate(d, &["report", "--table2", "t2"]);
    assert!(ok, "{t2}");
    let row = |l: &str| {
        t2.lines()
            .find(|x| x.starts_with(&format!("| {l} |")))
            .unwrap_or_default()
            .to_string()
    };
    assert!(
        row("20 · infogail").contains("| 1/1 |") && row("20 · infogail").contains("| 0.328 |"),
        "{t2}"
    );
    assert!(
        row("100 · ess-infogail").contains("| 0.662 |")
            && row("100 · ess-infogail").contains("| 0.587 |"),
        "{t2}"
    );
    // The normalised task reward is measured for every row group.
    for l in ["20 · infogail", "100 · ess-infogail"] {
        let r = row(l);
        let normalised = r.split('|').nth(10).unwrap_or_default().trim().to_string();
        assert!(normalised.parse::<f64>().is_ok(), "{l}: {r}");
    }
}
