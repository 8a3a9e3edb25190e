//! The folders of `src/` are layers (see the crate documentation): outside its tests, code in
//! a layer refers only to the layers below it, so the dependency graph has no cycles.

use std::path::Path;

const LAYERS: [(&str, &[&str]); 8] = [
    ("model", &[]),
    ("dynamics", &["model"]),
    ("protocol", &["model", "dynamics"]),
    ("measure", &["model"]),
    ("io", &["model", "dynamics", "protocol", "measure"]),
    (
        "simulation",
        &["model", "dynamics", "protocol", "measure", "io"],
    ),
    (
        "pictures",
        &[
            "model",
            "dynamics",
            "protocol",
            "measure",
            "io",
            "simulation",
        ],
    ),
    (
        "app",
        &[
            "model",
            "dynamics",
            "protocol",
            "measure",
            "io",
            "simulation",
            "pictures",
        ],
    ),
];

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The layers `code` names as `crate::<layer>`.
fn references(code: &str) -> Vec<String> {
    let mut v = Vec::new();
    let mut rest = code;
    while let Some(k) = rest.find("crate::") {
        rest = &rest[k + "crate::".len()..];
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        v.push(name);
    }
    v
}

#[test]
fn every_layer_uses_only_the_layers_below_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut violations = Vec::new();
    let mut checked = 0;
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        let Some(layer) = rel.iter().next().and_then(|c| c.to_str()) else {
            continue;
        };
        let Some((_, allowed)) = LAYERS.iter().find(|(name, _)| *name == layer) else {
            continue; // lib.rs, main.rs
        };
        let text = std::fs::read_to_string(&f).unwrap();
        // tests sit at the end of each file and may use whatever they need
        let code = text.split("#[cfg(test)]").next().unwrap();
        for r in references(code) {
            if r != layer && !allowed.contains(&r.as_str()) {
                violations.push(format!("{}: uses crate::{r}", rel.display()));
            }
        }
        checked += 1;
    }
    assert!(checked > 30, "only {checked} files checked");
    assert!(violations.is_empty(), "{}", violations.join("\n"));
}

#[test]
fn the_check_sees_a_violation() {
    assert_eq!(
        references("use crate::app::run;\nlet x = crate::model::Foam::len;"),
        ["app", "model"]
    );
}
