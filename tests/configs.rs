//! Every file in `configs/good` loads; every file in `configs/bad` fails with the error its
//! first line states (`# error: <text the message must contain>`).

use foam::io::config::Config;
use std::path::Path;

fn files(dir: &str) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/configs")
            .join(dir),
    )
    .unwrap()
    .map(|e| e.unwrap().path())
    .filter(|p| p.extension().is_some_and(|e| e == "toml"))
    .collect();
    v.sort();
    v
}

#[test]
fn good_configs_load() {
    let good = files("good");
    assert!(good.len() >= 3);
    for p in good {
        Config::load(Some(&p), &[]).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }
}

#[test]
fn bad_configs_fail_with_their_stated_error() {
    let bad = files("bad");
    assert!(bad.len() >= 10);
    for p in bad {
        let text = std::fs::read_to_string(&p).unwrap();
        let expected = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# error: "))
            .unwrap_or_else(|| panic!("{} lacks its `# error:` line", p.display()));
        let err = Config::load(Some(&p), &[]).expect_err(&format!("{} loaded", p.display()));
        assert!(
            err.0.contains(expected),
            "{}: expected `{expected}` in `{err}`",
            p.display()
        );
    }
}
