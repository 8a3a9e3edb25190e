//! A mutation fuzzer over everything `foam` reads: configuration files, `--set` values,
//! start files, sweep files, checkpoints and GSD trajectories. Every input must give a result or a clean
//! error, never a panic. Inputs are mutated from real files with a fixed seed, so a failure
//! is reproducible; it is saved under `target/fuzz-failures/` with its case number.
//!
//! The budget is `FOAM_FUZZ_CASES` cases per target (default 300; `.ci/run` sets more).
//! Inputs it found that used to fail are kept as regression files in `tests/configs/bad`
//! (each with the error it must give) and are checked by `tests/configs.rs`.

mod common;

use foam::io::config::{commented_default, Config};
use foam::io::run_folder;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

fn cases() -> usize {
    std::env::var("FOAM_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300)
}

/// xorshift64*: deterministic and fast.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Tokens that make parsers work: numbers at the edges, separators, names of the format.
const TOKENS: &[&str] = &[
    "0",
    "-1",
    "1e308",
    "-1e308",
    "1e-320",
    "nan",
    "inf",
    "-inf",
    "NaN",
    "9999999999999999999",
    "18446744073709551616",
    // the classes of issue 27: extreme but finite floats, counts past any allocation
    "1e300",
    "1e-300",
    "1e-17",
    "1e15",
    "9223372036854775807",
    "100000000000",
    "1000000000",
    "seeds",
    "n",
    "log",
    "0.0",
    "-0",
    "\"",
    "'",
    "[",
    "]",
    "{",
    "}",
    "=",
    ",",
    "\n",
    "#",
    "true",
    "interior",
    "top",
    "bottom",
    "lx=",
    "ly=",
    "1e9",
    "[system]",
    "[shear]",
    "rate",
    "phi",
    "\u{0}",
    "\u{feff}",
    "é",
];

/// One random edit of `input`: a byte flipped, a range deleted or repeated, a token
/// inserted, lines swapped, or the end cut off.
fn mutate(rng: &mut Rng, input: &[u8]) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = v.len().max(1);
        match rng.below(6) {
            0 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] ^= 1 << rng.below(8);
            }
            1 if !v.is_empty() => {
                let a = rng.below(v.len());
                let b = (a + 1 + rng.below(16)).min(v.len());
                v.drain(a..b);
            }
            2 => {
                let a = rng.below(len).min(v.len());
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                v.splice(a..a, t.iter().copied());
            }
            3 if !v.is_empty() => {
                let a = rng.below(v.len());
                let b = (a + 1 + rng.below(64)).min(v.len());
                let chunk: Vec<u8> = v[a..b].to_vec();
                v.splice(b..b, chunk);
            }
            4 => {
                let text = String::from_utf8_lossy(&v).into_owned();
                let mut lines: Vec<&str> = text.lines().collect();
                if lines.len() > 1 {
                    let (a, b) = (rng.below(lines.len()), rng.below(lines.len()));
                    lines.swap(a, b);
                }
                v = lines.join("\n").into_bytes();
            }
            _ => v.truncate(rng.below(len)),
        }
    }
    v
}

/// Runs `f` on `cases()` mutations of each seed input; a panic fails the test with the
/// saved input's path.
fn fuzz(target: &str, seeds: &[Vec<u8>], mut f: impl FnMut(&[u8])) {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ target.len() as u64);
    let prev = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut failure = None;
    for case in 0..cases() {
        let input = mutate(&mut rng, &seeds[case % seeds.len()]);
        if let Err(e) = catch_unwind(AssertUnwindSafe(|| f(&input))) {
            let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/fuzz-failures");
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join(format!("{target}-{case}.bin"));
            std::fs::write(&path, &input).unwrap();
            let msg = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            failure = Some(format!(
                "{target} case {case} panicked ({msg}); input in {}",
                path.display()
            ));
            break;
        }
    }
    std::panic::set_hook(prev);
    if let Some(f) = failure {
        panic!("{f}");
    }
}

fn panic_message(e: &Box<dyn std::any::Any + Send>) -> String {
    e.downcast_ref::<String>()
        .cloned()
        .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_default()
}

fn config_seeds() -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/configs/good");
    let mut seeds: Vec<Vec<u8>> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| std::fs::read(e.unwrap().path()).unwrap())
        .collect();
    seeds.push(commented_default().into_bytes());
    seeds
}

/// A short simulation of a valid configuration or start file must not panic either.
fn try_a_few_steps(cfg: &Config, start: &foam::model::Foam) {
    if let Ok(mut sim) = foam::simulation::Simulation::new(start, cfg) {
        if sim.start().is_ok() {
            for _ in 0..30 {
                if sim.step(cfg.shear.transient + cfg.shear.strain).is_err() {
                    break;
                }
            }
        }
    }
}

#[test]
fn config_files_give_a_config_or_a_clean_error() {
    let mut ran = 0;
    fuzz("config", &config_seeds(), |input| {
        let text = String::from_utf8_lossy(input);
        if let Ok(mut cfg) = Config::from_toml_str(&text, &[]) {
            cfg.validate().expect("a parsed config is valid");
            // pack and shear the small ones briefly: valid values must run or fail cleanly
            if cfg.system.n_bubbles <= 64 && ran < 40 {
                ran += 1;
                cfg.packing.max_iterations = cfg.packing.max_iterations.min(20_000);
                if let Ok((f, _)) =
                    foam::model::packing::generate(&cfg.packing_spec(), &mut |_, _, _| {})
                {
                    try_a_few_steps(&cfg, &f);
                }
            }
        }
    });
}

#[test]
fn set_values_give_a_config_or_a_clean_error() {
    let table = toml::Table::try_from(Config::default()).unwrap();
    let mut keys = Vec::new();
    for (k, v) in &table {
        match v.as_table() {
            Some(t) => keys.extend(t.keys().map(|kk| format!("{k}.{kk}"))),
            None => keys.push(k.clone()),
        }
    }
    assert!(keys.len() > 20, "{keys:?}");
    let seeds: Vec<Vec<u8>> = keys.iter().map(|k| format!("{k}=1").into_bytes()).collect();
    fuzz("set", &seeds, |input| {
        let item = String::from_utf8_lossy(input).into_owned();
        let _ = Config::from_toml_str("", &[item]);
    });
}

/// A real run folder (a small run killed after its first checkpoint).
fn crashed_run(dir: &Path) -> PathBuf {
    let run = dir.join("run");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(["run", "-q", "--out", run.to_str().unwrap()])
        .args(["--set", "system.n_bubbles=36", "--set", "shear.rate=3e-2"])
        .args(["--set", "shear.strain=0.3", "--set", "shear.transient=0.05"])
        .args(["--set", "output.checkpoint_interval=0.1"])
        .args(["--set", "output.trajectory_interval=0.02"])
        .env("FOAM_ABORT_AFTER_CHECKPOINT", "1,5")
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(run.join(foam::io::checkpoint::FILE).is_file());
    run
}

#[test]
fn start_files_give_a_foam_or_a_clean_error() {
    let d = tempfile::tempdir().unwrap();
    let run = crashed_run(d.path());
    let cfg = Config::load(Some(&run.join(run_folder::CONFIG)), &[]).unwrap();
    let start = std::fs::read_to_string(run.join(run_folder::START)).unwrap();
    // issue 27's classes among the seeds: a bubble far outside the box in x, and a box far
    // too small for its bubbles (the mutations then vary them)
    let mut lines: Vec<String> = start.lines().map(String::from).collect();
    let mut row: Vec<&str> = lines[2].split(',').collect();
    row[1] = "1e300";
    let row = row.join(",");
    lines[2] = row;
    let far_out = lines.join("\n");
    let overdense: Vec<String> = start
        .lines()
        .enumerate()
        .map(|(k, l)| {
            let mut f: Vec<String> = l.split(',').map(String::from).collect();
            if k >= 2 {
                f[3] = (3.0 * f[3].parse::<f64>().unwrap()).to_string();
            }
            f.join(",")
        })
        .collect();
    let overdense = overdense.join("\n");
    for (text, needle) in [(&far_out, "box widths"), (&overdense, "area fraction")] {
        let e = format!("{:#}", foam::io::files::parse_foam_csv(text).unwrap_err());
        assert!(e.contains(needle), "{e}");
    }
    let seeds = vec![
        start.clone().into_bytes(),
        far_out.into_bytes(),
        overdense.into_bytes(),
    ];
    let mut ran = 0;
    fuzz("start", &seeds, |input| {
        if let Ok(f) = foam::io::files::parse_foam_csv(&String::from_utf8_lossy(input)) {
            if ran < 100 {
                ran += 1;
                try_a_few_steps(&cfg, &f);
            }
        }
    });
}

/// Sweep files, from the project's own studies and one with every kind of axis: a sweep
/// loads (and lists its points) or is refused, never panics, and never builds more than
/// `MAX_POINTS` points (issue 27: `seeds = 9223372036854775807` panicked, `seeds =
/// 100000000000` aborted, a range of 10^8 values allocated gigabytes).
#[test]
fn sweep_files_load_or_are_refused_cleanly() {
    use foam::app::sweep::{Sweep, MAX_POINTS};
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/studies");
    let mut seeds: Vec<Vec<u8>> = [
        "floor/floor.toml",
        "quasistatic/rates-144.toml",
        "aqs_method/local.toml",
    ]
    .iter()
    .map(|f| std::fs::read(root.join(f)).unwrap())
    .collect();
    seeds.push(
        b"dir = \"out\"\nseeds = [1, 5]\n[base]\nsystem.n_bubbles = 36\n[vary]\n\"shear.rate\" = { log = [1e-4, 1e-2], n = 3 }\n\"system.phi\" = { lin = [0.9, 1.0], n = 2 }\n\"dynamics.dissipation\" = [\"mean-field\", \"local\"]\n"
            .to_vec(),
    );
    let d = tempfile::tempdir().unwrap();
    let file = d.path().join("sweep.toml");
    fuzz("sweep", &seeds, |input| {
        std::fs::write(&file, input).unwrap();
        if let Ok(sweep) = Sweep::load(&file) {
            assert!(
                sweep.points.len() <= MAX_POINTS,
                "{} points",
                sweep.points.len()
            );
        }
    });
}

#[test]
fn checkpoints_resume_or_are_refused_cleanly() {
    let d = tempfile::tempdir().unwrap();
    let run = crashed_run(d.path());
    let text = std::fs::read_to_string(run.join(foam::io::checkpoint::FILE)).unwrap();
    let body: serde_json::Value = serde_json::from_str(text.split_once('\n').unwrap().1).unwrap();
    let mut rng = Rng(7);
    let scratch = d.path().join("scratch");
    // raw bytes (the checksum refuses nearly all) and, with a valid checksum, edited values;
    // strict, so a refused checkpoint is an error rather than a restart
    let budget = (cases() / 10).max(20);
    let prev = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut failure = None;
    for case in 0..budget {
        let _ = std::fs::remove_dir_all(&scratch);
        copy_dir(&run, &scratch);
        if case % 4 == 0 {
            let bytes = mutate(&mut rng, text.as_bytes());
            std::fs::write(scratch.join(foam::io::checkpoint::FILE), bytes).unwrap();
        } else {
            let mut v = body.clone();
            for _ in 0..1 + rng.below(3) {
                edit_value(&mut rng, &mut v);
            }
            foam::io::checkpoint::write(&scratch.join(foam::io::checkpoint::FILE), &v).unwrap();
        }
        let r = catch_unwind(AssertUnwindSafe(|| {
            foam::app::run::resume(&scratch, true, Box::new(foam::app::run::Silent))
        }));
        if let Err(e) = r {
            let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/fuzz-failures");
            std::fs::create_dir_all(&dir).unwrap();
            let keep = dir.join(format!("checkpoint-{case}.json"));
            std::fs::copy(scratch.join(foam::io::checkpoint::FILE), &keep).unwrap();
            failure = Some(format!(
                "checkpoint case {case} panicked ({}); checkpoint in {}",
                panic_message(&e),
                keep.display()
            ));
            break;
        }
    }
    std::panic::set_hook(prev);
    if let Some(f) = failure {
        panic!("{f}");
    }
}

/// Replaces one random leaf of a JSON value: a number by an extreme one, an array cut or
/// grown, a string by a token.
fn edit_value(rng: &mut Rng, v: &mut serde_json::Value) {
    use serde_json::Value;
    match v {
        Value::Object(m) if !m.is_empty() => {
            let k = m.keys().nth(rng.below(m.len())).unwrap().clone();
            edit_value(rng, m.get_mut(&k).unwrap());
        }
        Value::Array(a) if !a.is_empty() => match rng.below(4) {
            0 => a.truncate(rng.below(a.len())),
            1 => {
                let x = a[rng.below(a.len())].clone();
                a.push(x);
            }
            _ => {
                let i = rng.below(a.len());
                edit_value(rng, &mut a[i]);
            }
        },
        Value::Number(_) => {
            *v = [
                serde_json::json!(0),
                serde_json::json!(-1),
                serde_json::json!(1e300),
                serde_json::json!(-1e300),
                serde_json::json!(u64::MAX),
                serde_json::json!(0.5),
            ][rng.below(6)]
            .clone();
        }
        Value::String(_) => *v = serde_json::json!(TOKENS[rng.below(TOKENS.len())]),
        Value::Bool(b) => *b = !*b,
        _ => *v = serde_json::json!(null),
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, to.join(p.file_name().unwrap())).unwrap();
        }
    }
}

#[test]
fn trajectories_read_or_are_refused_cleanly() {
    let d = tempfile::tempdir().unwrap();
    let run = crashed_run(d.path());
    let seeds = vec![std::fs::read(run.join(run_folder::TRAJECTORY)).unwrap()];
    fuzz("gsd", &seeds, |input| {
        foam::io::gsd::fuzz_read(input);
        foam::io::gsd::fuzz_append(input);
    });
}
