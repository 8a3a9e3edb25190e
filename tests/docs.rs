//! The project stands on its own: a clone has only its own files, so no text in it may send
//! a reader outside the repository for a definition, and every "MODEL.md §n" it cites must
//! be a section of docs/MODEL.md.

use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Text files of the repository (source, docs, configs, scripts), not build output.
fn text_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if p.is_dir() {
            if !name.starts_with('.') && name != "target" {
                text_files(&p, out);
            }
        } else if ["rs", "md", "toml", "py", "sh", "txt"]
            .iter()
            .any(|ext| name.ends_with(&format!(".{ext}")))
        {
            out.push(p);
        }
    }
}

/// The section numbers of docs/MODEL.md (`## n. Title`).
fn model_sections() -> Vec<u32> {
    let text = std::fs::read_to_string(Path::new(ROOT).join("docs/MODEL.md")).unwrap();
    text.lines()
        .filter_map(|l| l.strip_prefix("## "))
        .filter_map(|l| l.split_once('.'))
        .filter_map(|(n, _)| n.parse().ok())
        .collect()
}

/// Citations `MODEL.md §n` in `text` (the numbers).
fn citations(text: &str) -> Vec<u32> {
    text.match_indices("MODEL.md §")
        .map(|(i, m)| {
            let digits: String = text[i + m.len()..]
                .chars()
                .take_while(|c| c.is_ascii_digit())
                .collect();
            digits.parse().unwrap_or(0)
        })
        .collect()
}

#[test]
fn nothing_points_outside_the_repository_and_every_citation_resolves() {
    let sections = model_sections();
    assert_eq!(sections, (1..=10).collect::<Vec<_>>(), "MODEL.md sections");
    let mut files = Vec::new();
    text_files(Path::new(ROOT), &mut files);
    let outside = ["../shared", "SPEC.md", "SPEC "];
    let this = Path::new(file!()).file_name().unwrap();
    let mut cited = 0;
    for f in files.iter().filter(|f| f.file_name().unwrap() != this) {
        let text = std::fs::read_to_string(f).unwrap_or_default();
        for o in &outside {
            assert!(!text.contains(o), "{} mentions {o}", f.display());
        }
        for n in citations(&text) {
            assert!(sections.contains(&n), "{} cites MODEL.md §{n}", f.display());
            cited += 1;
        }
    }
    assert!(
        cited > 50,
        "only {cited} citations found: is the scan reading the tree?"
    );
}

#[test]
fn the_scan_sees_a_bad_citation() {
    assert_eq!(citations("see MODEL.md §4 and MODEL.md §12."), vec![4, 12]);
}
