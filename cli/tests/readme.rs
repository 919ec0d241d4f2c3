//! The README and the guide cannot drift from the binary: every `p2x …`
//! command line in their shell blocks names a real subcommand, and every
//! `--flag` on it is one that subcommand's `--help` lists.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// The `p2x` command lines of the ```sh blocks of a Markdown file: (line
/// number, the words after `p2x`). `cargo run --release --bin p2x -- ARGS`
/// counts as `p2x ARGS`; a line ending in `\` continues on the next, and
/// a line of bracketed options (`[--seed 7]`) belongs to the one above.
fn command_lines(markdown: &str) -> Vec<(usize, Vec<String>)> {
    let mut out: Vec<(usize, Vec<String>)> = Vec::new();
    let mut in_sh = false;
    let mut pending: Option<(usize, String)> = None;
    for (i, line) in markdown.lines().enumerate() {
        let trimmed = line.trim();
        if trimmed.starts_with("```") {
            in_sh = !in_sh && (trimmed == "```sh" || trimmed == "```bash");
            continue;
        }
        if !in_sh {
            continue;
        }
        // an option list wrapped onto lines of their own (`    [--seed 7]`)
        // belongs to the command line above it
        if pending.is_none() && trimmed.starts_with("[-") {
            if let Some((_, words)) = out.last_mut() {
                words.extend(trimmed.split_whitespace().map(str::to_string));
            }
            continue;
        }
        let (start, mut text) = match pending.take() {
            Some((start, before)) => (start, format!("{before} {trimmed}")),
            None => (i + 1, trimmed.to_string()),
        };
        if let Some(stripped) = text.strip_suffix('\\') {
            pending = Some((start, stripped.trim_end().to_string()));
            continue;
        }
        if let Some(comment) = text.find(" #") {
            text.truncate(comment);
        }
        let args = if let Some(rest) = text.strip_prefix("cargo run --release --bin p2x --") {
            rest.to_string()
        } else if let Some(rest) = text.strip_prefix("p2x ") {
            rest.to_string()
        } else {
            continue;
        };
        out.push((start, args.split_whitespace().map(str::to_string).collect()));
    }
    out
}

/// The long flags a command line uses (`--flag`, `--flag=value`, `[--flag`).
fn flags(words: &[String]) -> Vec<String> {
    words
        .iter()
        .filter_map(|w| {
            let w = w.trim_start_matches(['[', '(']);
            let name: String =
                w.strip_prefix("--")?.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '-').collect();
            (!name.is_empty()).then(|| format!("--{name}"))
        })
        .collect()
}

fn help_of(subcommand: &str) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_p2x")).args([subcommand, "--help"]).output().unwrap();
    assert!(out.status.success(), "`p2x {subcommand} --help` failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Every problem with the command lines of `file`.
fn check(file: &Path, helps: &mut BTreeMap<String, String>) -> (usize, Vec<String>) {
    let text = std::fs::read_to_string(file).unwrap();
    let lines = command_lines(&text);
    let mut bad = Vec::new();
    for (line, words) in &lines {
        let Some(sub) = words.first() else { continue };
        if sub.starts_with('-') || sub == "help" {
            continue;
        }
        let help = helps.entry(sub.clone()).or_insert_with(|| help_of(sub));
        for flag in flags(&words[1..]) {
            let listed = help
                .split(|c: char| c.is_whitespace() || c == ',' || c == '=' || c == '[')
                .any(|w| w == flag || w.strip_suffix(']').is_some_and(|w| w == flag));
            if !listed {
                bad.push(format!("{}:{line}: `p2x {sub}` has no {flag}", file.display()));
            }
        }
    }
    (lines.len(), bad)
}

#[test]
fn every_command_line_in_the_docs_names_real_subcommands_and_flags() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut helps = BTreeMap::new();
    let mut problems = Vec::new();
    for doc in ["README.md", "docs/GUIDE.md"] {
        let (count, bad) = check(&root.join(doc), &mut helps);
        assert!(count >= 10, "{doc}: only {count} `p2x` command lines found");
        problems.extend(bad);
    }
    assert!(problems.is_empty(), "the docs drifted from the binary:\n{}", problems.join("\n"));
}

#[test]
fn the_extractor_reads_continued_lines_comments_and_cargo_run() {
    let md = "text p2x explore --not-this\n```sh\np2x bench --manifest M \\\n    [--threads 2] --json OUT   # a comment --nope\ncargo run --release --bin p2x -- explore\n    [--seed 7] [--out F]\n```\n```json\np2x x --y\n```\n";
    let lines = command_lines(md);
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert_eq!(lines[0].0, 3);
    assert_eq!(flags(&lines[0].1), ["--manifest", "--threads", "--json"]);
    assert_eq!(lines[1].1[0], "explore");
    assert_eq!(flags(&lines[1].1), ["--seed", "--out"]);
    assert_eq!(flags(&["[--seed".into(), "7]".into(), "--x=1".into()]), ["--seed", "--x"]);
}

#[test]
fn a_flag_the_binary_lacks_is_found() {
    let dir = std::env::temp_dir().join(format!("p2x-readme-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("README.md");
    std::fs::write(&file, "```sh\np2x explore --robots 2 --no-such-flag\n```\n").unwrap();
    let (count, bad) = check(&file, &mut BTreeMap::new());
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(count, 1);
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert!(bad[0].contains("--no-such-flag"), "{bad:?}");
}
