//! The layering of `p2x-core` (see the table in `src/lib.rs`): a module of
//! one folder names only modules of its own folder or of folders on lower
//! layers, so the strategies, the fleet decision and the allocation can be
//! read and changed one at a time. Also keeps every file under the size
//! the project allows.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// Every top-level module of the crate and its layer, lowest first.
const LAYERS: &[(&str, u32)] = &[
    ("rng", 0),
    ("grid", 1),
    ("tsp", 2),
    ("frontier", 2),
    ("nav", 2),
    ("predict", 2),
    ("rooms", 3),
    ("plan", 4),
    ("explore", 5),
    ("fleet", 6),
];

/// The most lines a source file may have.
const MAX_LINES: usize = 600;

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a file of `src/` belongs to (`None` for `lib.rs`).
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel.components().next()?.as_os_str().to_str()?.to_string();
    match first.strip_suffix(".rs") {
        Some("lib") => None,
        Some(stem) => Some(stem.to_string()),
        None => Some(first),
    }
}

/// The top-level modules `text` names as `crate::<module>`, comments left out.
fn named_modules(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(at) = rest.find("crate::") {
            let after = &rest[at + "crate::".len()..];
            let name: String = after.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            if !name.is_empty() && name.chars().next().is_some_and(|c| c.is_ascii_lowercase()) {
                out.push((line_no + 1, name));
            }
            rest = after;
        }
    }
    out
}

/// Layer violations in the files of `src`: (file, line, module, named).
fn violations(src: &Path) -> Vec<String> {
    let layer: BTreeMap<&str, u32> = LAYERS.iter().copied().collect();
    let mut files = Vec::new();
    sources(src, &mut files);
    files.sort();
    let mut bad = Vec::new();
    for file in &files {
        let Some(own) = module_of(src, file) else { continue };
        let Some(&own_layer) = layer.get(own.as_str()) else {
            bad.push(format!("{}: module `{own}` has no layer in LAYERS", file.display()));
            continue;
        };
        let text = fs::read_to_string(file).unwrap();
        for (line, named) in named_modules(&text) {
            if named == own {
                continue;
            }
            match layer.get(named.as_str()) {
                Some(&l) if l < own_layer => {}
                Some(&l) => bad.push(format!(
                    "{}:{line}: `{own}` (layer {own_layer}) names `crate::{named}` (layer {l})",
                    file.display()
                )),
                None => {}
            }
        }
    }
    bad
}

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn no_module_names_one_on_its_own_or_a_higher_layer() {
    let bad = violations(&src_dir());
    assert!(bad.is_empty(), "layering broken:\n{}", bad.join("\n"));
}

#[test]
fn every_top_level_module_has_a_layer() {
    let lib = fs::read_to_string(src_dir().join("lib.rs")).unwrap();
    let declared: Vec<&str> =
        lib.lines().filter_map(|l| l.strip_prefix("pub mod ").or_else(|| l.strip_prefix("mod "))).collect();
    assert!(!declared.is_empty());
    for module in declared {
        let module = module.trim_end_matches(';');
        assert!(LAYERS.iter().any(|(m, _)| *m == module), "`{module}` is missing from LAYERS");
    }
}

#[test]
fn the_check_finds_an_upward_or_sideways_name() {
    let dir = std::env::temp_dir().join(format!("p2x-layers-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(dir.join("plan")).unwrap();
    fs::create_dir_all(dir.join("nav")).unwrap();
    fs::write(dir.join("lib.rs"), "pub mod plan;\n").unwrap();
    fs::write(
        dir.join("plan/mod.rs"),
        "use crate::grid::Grid;\n// crate::fleet in a comment is fine\nuse crate::explore::Nearest;\n",
    )
    .unwrap();
    fs::write(dir.join("nav/mod.rs"), "use crate::frontier::NEIGHBOURS_8;\n").unwrap();
    let bad = violations(&dir);
    fs::remove_dir_all(&dir).unwrap();
    assert_eq!(bad.len(), 2, "{bad:?}");
    assert!(bad[0].contains("names `crate::frontier`"), "{bad:?}");
    assert!(bad[1].contains("names `crate::explore`"), "{bad:?}");
}

#[test]
fn no_source_file_is_longer_than_the_limit() {
    let mut files = Vec::new();
    sources(&src_dir(), &mut files);
    let long: Vec<String> = files
        .iter()
        .map(|f| (f, fs::read_to_string(f).unwrap().lines().count()))
        .filter(|(_, n)| *n > MAX_LINES)
        .map(|(f, n)| format!("{}: {n} lines", f.display()))
        .collect();
    assert!(long.is_empty(), "files over {MAX_LINES} lines: {long:?}");
}
