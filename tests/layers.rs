//! The crate's layers, checked from its source: each top-level module of `src/` may use only
//! the modules listed before it in `LAYERS`, so the data flows one way and there is no
//! import cycle. Test code (`#[cfg(test)] mod tests`, `tests.rs`) may use any layer.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The data flow, lowest first: infrastructure, the config and its validation, the physics
/// (model, coefficient blocks, heating), the analyses and reductions, the engines, the
/// verification and sweeps, the outputs, and the commands.
const LAYERS: &[&str] = &[
    "error",
    "console",
    "budget",
    "output",
    "paper",
    "config",
    "zoo",
    "model",
    "linear",
    "analysis",
    "reference",
    "engine",
    "gpu",
    "plot",
    "sweep",
    "accuracy",
    "bench",
    "reproduce",
    "app",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level modules each module's non-test code names as `crate::<module>`, with the
/// first place it does.
fn uses() -> BTreeMap<String, BTreeMap<String, String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut uses: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for file in files {
        let rel = file.strip_prefix(&src).unwrap().to_string_lossy().replace('\\', "/");
        let top = rel.split('/').next().unwrap().trim_end_matches(".rs").to_string();
        if ["lib", "main", "cli"].contains(&top.as_str()) || rel.ends_with("/tests.rs") {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap();
        let code = without_test_module(&text);
        let entry = uses.entry(top.clone()).or_default();
        for (n, line) in code.lines().enumerate() {
            for part in line.split("crate::").skip(1) {
                let name: String = part.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                // The crate root re-exports `error::{Error, Result}`.
                let name = if name == "Error" || name == "Result" { "error".to_string() } else { name };
                if name != top && !name.is_empty() {
                    entry.entry(name).or_insert_with(|| format!("src/{rel}:{}", n + 1));
                }
            }
        }
    }
    uses
}

/// The text without its `#[cfg(test)] mod tests { ... }` block (braces matched; braces in
/// strings and comments of a test module are balanced in this code base).
fn without_test_module(text: &str) -> String {
    let marker = "#[cfg(test)]\nmod tests";
    let Some(start) = text.find(marker) else { return text.to_string() };
    let rest = &text[start + marker.len()..];
    if rest.trim_start().starts_with(';') {
        return text[..start].to_string() + &rest[rest.find(';').unwrap() + 1..];
    }
    let mut depth = 0usize;
    for (i, c) in rest.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return text[..start].to_string() + &rest[i + 1..];
                }
            }
            _ => {}
        }
    }
    text[..start].to_string()
}

#[test]
fn the_test_module_is_cut_out_and_code_after_it_is_kept() {
    let text = "use crate::a;\n#[cfg(test)]\nmod tests {\n    fn f() { crate::b::g(); }\n}\nuse crate::c;\n";
    let code = without_test_module(text);
    assert!(code.contains("crate::a") && code.contains("crate::c") && !code.contains("crate::b"), "{code}");
}

#[test]
fn every_module_uses_only_the_layers_below_it() {
    let uses = uses();
    let rank = |m: &str| LAYERS.iter().position(|l| *l == m);
    let mut wrong = Vec::new();
    for (module, used) in &uses {
        let Some(own) = rank(module) else {
            wrong.push(format!("src/{module} is in no layer: add it to LAYERS"));
            continue;
        };
        for (other, at) in used {
            match rank(other) {
                Some(r) if r < own => {}
                Some(_) => wrong.push(format!("{module} uses {other}, a layer above or beside it ({at})")),
                None => wrong.push(format!("{module} uses {other}, which is in no layer ({at})")),
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    // The list names only modules that exist.
    for layer in LAYERS {
        assert!(uses.contains_key(*layer), "LAYERS names {layer}, which src/ does not have");
    }
}

#[test]
fn the_build_links_no_system_font_library() {
    // The figures' font is embedded (plotters' ab_glyph): no fontconfig or freetype, at
    // build time or at run time, on any machine.
    let lock = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.lock")).unwrap();
    let banned = ["yeslogic-fontconfig-sys", "servo-fontconfig", "freetype-sys", "freetype-rs", "font-kit"];
    for line in lock.lines() {
        if let Some(name) = line.strip_prefix("name = ") {
            let name = name.trim_matches('"');
            assert!(!banned.contains(&name), "{name} is in Cargo.lock");
        }
    }
}
