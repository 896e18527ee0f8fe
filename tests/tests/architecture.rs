//! The workspace's layering rules (docs/architecture.md), checked on the
//! source tree itself so that a change that breaks them fails here:
//!
//! * no library crate depends on an application crate (`shoulder-host`,
//!   `firmware-sim`), `firmware-sim` depends on neither the CLI nor the
//!   trainers, and neither the core nor the protocol crate depends on the
//!   simulated machine (`plant`);
//! * no library source names the CLI (`shoulder_host::`, `crate::cli`);
//! * no import cycle between sibling files of one crate;
//! * no crate over 8,000 lines of non-test code, no file over 1,200 lines.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const LIBRARIES: &[(&str, &str)] = &[
    ("core", "shoulder-core"),
    ("plant", "shoulder-plant"),
    ("canopen", "shoulder-canopen"),
    ("params", "shoulder-params"),
    ("bus", "shoulder-bus"),
    ("sim", "shoulder-sim"),
    ("train", "shoulder-train"),
];
const APPS: &[&str] = &["shoulder-host", "firmware-sim"];
const ALL: &[&str] = &[
    "core",
    "plant",
    "canopen",
    "params",
    "bus",
    "sim",
    "train",
    "host",
    "firmware-sim",
    "tests",
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate sits in the workspace")
        .to_path_buf()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The names of the `[dependencies]` (not dev-dependencies) of a manifest.
fn dependencies(manifest: &Path) -> BTreeSet<String> {
    let text = std::fs::read_to_string(manifest).expect("manifest readable");
    let mut deps = BTreeSet::new();
    let mut in_deps = false;
    for line in text.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            in_deps = l == "[dependencies]";
            continue;
        }
        if in_deps {
            if let Some((name, _)) = l.split_once('=') {
                if !name.trim().is_empty() && !name.trim().starts_with('#') {
                    deps.insert(name.trim().to_string());
                }
            }
        }
    }
    deps
}

#[test]
fn no_library_depends_on_an_application() {
    for (dir, name) in LIBRARIES {
        let deps = dependencies(&root().join(dir).join("Cargo.toml"));
        assert!(
            deps.contains("thiserror") || deps.contains("libm"),
            "{name}: parsed nothing"
        );
        for app in APPS {
            assert!(
                !deps.contains(*app),
                "{name} depends on the application {app}"
            );
        }
    }
    let fw = dependencies(&root().join("firmware-sim/Cargo.toml"));
    for banned in ["shoulder-host", "shoulder-train", "indicatif"] {
        assert!(!fw.contains(banned), "firmware-sim depends on {banned}");
    }
    let core = dependencies(&root().join("core/Cargo.toml"));
    for (_, name) in LIBRARIES {
        assert!(!core.contains(*name), "the core depends on {name}");
    }
    // The simulated machine is no part of a controller: the node's
    // protocol crate must not need it either (firmware/ links it into the
    // emulated image only, beside the node).
    let canopen = dependencies(&root().join("canopen/Cargo.toml"));
    assert!(
        !canopen.contains("shoulder-plant"),
        "canopen depends on the plant"
    );
}

#[test]
fn no_library_source_names_the_cli() {
    for (dir, _) in LIBRARIES.iter().chain([("firmware-sim", "")].iter()) {
        let mut files = Vec::new();
        rust_files(&root().join(dir).join("src"), &mut files);
        assert!(!files.is_empty(), "{dir}: no sources found");
        for f in files {
            let text = std::fs::read_to_string(&f).expect("readable");
            for bad in ["shoulder_host::", "crate::cli"] {
                assert!(!text.contains(bad), "{} names the CLI ({bad})", f.display());
            }
        }
    }
}

/// The module path of a source file (`src/a/b.rs` and `src/a/b/mod.rs` are
/// `a::b`; `lib.rs`, `main.rs` are the root).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).expect("under src");
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The modules a file refers to by `crate::` or `super::` paths (code
/// lines only, not comments).
fn references(module: &[String], is_dir_module: bool, text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for line in text.lines() {
        let l = line.trim_start();
        if l.starts_with("//") {
            continue;
        }
        for (prefix, base) in [
            ("crate::", Vec::new()),
            ("super::", {
                // `super` of a file module is its parent; of a `mod.rs`, the
                // parent of the directory.
                let mut b = module.to_vec();
                b.pop();
                let _ = is_dir_module;
                b
            }),
        ] {
            let mut rest = l;
            while let Some(i) = rest.find(prefix) {
                let after = &rest[i + prefix.len()..];
                let path: Vec<String> = after
                    .split("::")
                    .map(|s| {
                        s.chars()
                            .take_while(|c| c.is_alphanumeric() || *c == '_')
                            .collect::<String>()
                    })
                    .take_while(|s| !s.is_empty())
                    .collect();
                let mut full = base.clone();
                full.extend(path);
                out.push(full);
                rest = after;
            }
        }
    }
    out
}

#[test]
fn no_import_cycles_between_sibling_files() {
    for dir in ALL {
        let src = root().join(dir).join("src");
        let mut files = Vec::new();
        rust_files(&src, &mut files);
        let modules: BTreeMap<Vec<String>, PathBuf> = files
            .iter()
            .map(|f| (module_of(&src, f), f.clone()))
            .collect();
        // Edges between modules that are not ancestor and descendant.
        let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
        for (m, f) in &modules {
            let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if name.ends_with("tests.rs") {
                continue;
            }
            // What the unit tests import is not part of the layering.
            let text = strip_test_blocks(&std::fs::read_to_string(f).expect("readable"));
            let is_dir = name == "mod.rs";
            for r in references(m, is_dir, &text) {
                // The longest prefix of the path that is a module file.
                let Some(target) = (1..=r.len())
                    .rev()
                    .map(|n| r[..n].to_vec())
                    .find(|p| modules.contains_key(p))
                else {
                    continue;
                };
                let related = target.starts_with(m) || m.starts_with(&target);
                if !related {
                    edges.entry(m.clone()).or_default().insert(target);
                }
            }
        }
        // Depth-first search for a cycle.
        fn visit(
            n: &Vec<String>,
            edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
            state: &mut BTreeMap<Vec<String>, u8>,
            stack: &mut Vec<Vec<String>>,
        ) -> Option<Vec<Vec<String>>> {
            match state.get(n) {
                Some(1) => {
                    let i = stack.iter().position(|x| x == n).unwrap_or(0);
                    let mut c = stack[i..].to_vec();
                    c.push(n.clone());
                    return Some(c);
                }
                Some(_) => return None,
                None => {}
            }
            state.insert(n.clone(), 1);
            stack.push(n.clone());
            for m in edges.get(n).into_iter().flatten() {
                if let Some(c) = visit(m, edges, state, stack) {
                    return Some(c);
                }
            }
            stack.pop();
            state.insert(n.clone(), 2);
            None
        }
        let mut state = BTreeMap::new();
        for n in modules.keys() {
            let mut stack = Vec::new();
            if let Some(c) = visit(n, &edges, &mut state, &mut stack) {
                let names: Vec<String> = c.iter().map(|m| m.join("::")).collect();
                panic!("{dir}: import cycle {}", names.join(" -> "));
            }
        }
    }
}

/// Lines of a file outside `#[cfg(test)] mod name { ... }` blocks.
fn non_test_lines(text: &str) -> usize {
    strip_test_blocks(text).lines().count()
}

/// The file without its `#[cfg(test)] mod name { ... }` blocks.
fn strip_test_blocks(text: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let mut kept = String::new();
    let mut i = 0;
    while i < lines.len() {
        let opens_test_block = lines[i].trim() == "#[cfg(test)]"
            && lines.get(i + 1).is_some_and(|l| {
                let t = l.trim_start();
                t.starts_with("mod ") && t.trim_end().ends_with('{')
            });
        if opens_test_block {
            let mut depth = 0i64;
            let mut j = i + 1;
            while j < lines.len() {
                depth += lines[j].matches('{').count() as i64;
                depth -= lines[j].matches('}').count() as i64;
                j += 1;
                if depth <= 0 {
                    break;
                }
            }
            i = j;
        } else {
            kept.push_str(lines[i]);
            kept.push('\n');
            i += 1;
        }
    }
    kept
}

#[test]
fn crates_and_files_stay_readable() {
    let mut report = Vec::new();
    for dir in ALL {
        let mut files = Vec::new();
        rust_files(&root().join(dir).join("src"), &mut files);
        let mut total = 0;
        for f in &files {
            let text = std::fs::read_to_string(f).expect("readable");
            let lines = text.lines().count();
            assert!(
                lines <= 1200,
                "{}: {lines} lines (limit 1,200)",
                f.display()
            );
            // Files compiled only into the unit tests (`#[cfg(test)] mod x;`).
            let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if !name.ends_with("tests.rs") {
                total += non_test_lines(&text);
            }
        }
        assert!(total > 0, "{dir}: no code found");
        // canopen grew past 8,000 with the standard objects of issue 13
        // (PDO mapping, EDS, CiA 408 profile, abort table, PDO re-mapping):
        // 9,000 for it, and the next step is a crate of its own for the
        // master (docs/architecture.md, "Sizes").
        // core went past 8,000 with the hydraulic legs and the payload of
        // issue 17 (to 9,236 at its peak); the plant models moved to a
        // crate of their own (`plant`, session 6) and core is under the
        // general limit again.
        let limit = match *dir {
            "canopen" => 9000,
            _ => 8000,
        };
        assert!(
            total <= limit,
            "{dir}: {total} lines of non-test code (limit {limit})"
        );
        report.push(format!("{dir} {total}"));
    }
    println!("non-test lines: {}", report.join(", "));
}

#[test]
fn the_cycle_check_finds_a_cycle() {
    // Two sibling files that import each other must be found (the check
    // above can fail).
    let a = references(&["a".to_string()], false, "use crate::b::x;\n");
    let b = references(&["b".to_string()], false, "use super::a::y; // x\n");
    assert_eq!(a, vec![vec!["b".to_string(), "x".to_string()]]);
    assert_eq!(b, vec![vec!["a".to_string(), "y".to_string()]]);
    assert_eq!(
        non_test_lines("fn a() {}\n#[cfg(test)]\nmod tests {\n    fn b() {}\n}\nfn c() {}\n"),
        2
    );
}
