//! The crate's layers, checked from its source: each top-level module of `src/` may use only
//! the modules listed before it in `LAYERS`, so the data flows one way and there is no
//! import cycle; and no file reaches, through the files it names, back to itself, and no
//! folder holds more than `FOLDER_SHARE` of `src/`. Test code (`#[cfg(test)] mod tests`,
//! `tests.rs`) may use anything.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The data flow, lowest first: infrastructure, the config and its validation, the physics
/// (model, coefficient blocks, heating), the analyses and reductions, the engines, the
/// sweeps (plan and run), their verification, the store, the cluster's shards, the
/// figures and study statistics, the studies, and the commands.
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
    "orbits",
    "engine",
    "gpu",
    "plot",
    "sweep",
    "verify",
    "store",
    "shard",
    "report",
    "studies",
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
        let code = without_comments(&without_test_module(&text));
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

/// The largest share of `src/`'s lines that one folder (with its subfolders) may hold.
const FOLDER_SHARE: f64 = 0.15;

/// One source file as a module: its path from the crate root, its non-test code with the
/// comments taken out, and what it re-exports (`pub use`).
struct ModuleFile {
    rel: String,
    path: Vec<String>,
    code: String,
}

fn module_files() -> Vec<ModuleFile> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut out = Vec::new();
    for file in files {
        let rel = file.strip_prefix(&src).unwrap().to_string_lossy().replace('\\', "/");
        if ["lib.rs", "main.rs"].contains(&rel.as_str()) || rel.ends_with("/tests.rs") || rel == "tests.rs" {
            continue;
        }
        let mut path: Vec<String> = rel.trim_end_matches(".rs").split('/').map(str::to_string).collect();
        if path.last().is_some_and(|l| l == "mod") {
            path.pop();
        }
        let text = std::fs::read_to_string(&file).unwrap();
        let code = without_comments(&without_test_module(&text));
        out.push(ModuleFile { rel: format!("src/{rel}"), path, code });
    }
    out
}

/// The code without `//` comments (line and doc comments); the code base writes no `//`
/// inside strings.
fn without_comments(code: &str) -> String {
    code.lines().map(|l| l.find("//").map_or(l, |i| &l[..i])).collect::<Vec<_>>().join("\n")
}

/// Every path a `use` tree names, its braces expanded: `a::{b, c::{d, e}}` gives `a::b`,
/// `a::c::d` and `a::c::e` (`self` in braces names the prefix itself).
fn expand_use(tree: &str) -> Vec<String> {
    let tree: String = tree.chars().filter(|c| !c.is_whitespace()).collect();
    let Some(open) = tree.find('{') else {
        let name = tree.split(" as ").next().unwrap_or(&tree);
        return vec![name.split("as").next().unwrap_or(name).to_string()];
    };
    let prefix = &tree[..open];
    let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0usize, 0usize);
    for (i, c) in inner.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&inner[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&inner[start..]);
    let mut out = Vec::new();
    for part in parts.into_iter().filter(|p| !p.is_empty()) {
        for sub in expand_use(part) {
            if sub == "self" {
                out.push(prefix.trim_end_matches("::").to_string());
            } else {
                out.push(format!("{prefix}{sub}"));
            }
        }
    }
    out
}

/// The `use` statements of some code, each as (line number, is it `pub`, the paths it names).
fn use_statements(code: &str) -> Vec<(usize, bool, Vec<String>)> {
    let mut out = Vec::new();
    let mut rest = code;
    let mut offset = 0;
    while let Some(i) = find_use(rest) {
        let start = offset + i;
        let Some(end) = code[start..].find(';') else { break };
        let stmt = &code[start..start + end];
        let is_pub = stmt.trim_start().starts_with("pub");
        let tree = &stmt[stmt.find("use ").unwrap() + 4..];
        let line = code[..start].matches('\n').count() + 1;
        out.push((line, is_pub, expand_use(tree)));
        offset = start + end + 1;
        rest = &code[offset..];
    }
    out
}

/// Where the next `use ` statement starts (at a line's start, after any `pub(..)`).
fn find_use(code: &str) -> Option<usize> {
    let mut at = 0;
    for line in code.split_inclusive('\n') {
        let t = line.trim_start();
        let t2 =
            t.strip_prefix("pub(crate) ").or_else(|| t.strip_prefix("pub(super) ")).or_else(|| t.strip_prefix("pub "));
        if t.starts_with("use ") || t2.is_some_and(|t| t.starts_with("use ")) {
            return Some(at + line.len() - t.len());
        }
        at += line.len();
    }
    None
}

/// The child modules a file declares (`mod x;`, `pub mod x;`).
fn child_modules(code: &str) -> Vec<String> {
    code.lines()
        .filter_map(|l| {
            let t = l.trim_start();
            let t = t.strip_prefix("pub(crate) ").or_else(|| t.strip_prefix("pub ")).unwrap_or(t);
            let name = t.strip_prefix("mod ")?.strip_suffix(';')?;
            Some(name.trim().to_string())
        })
        .collect()
}

/// The paths the code names outside `use` statements: `crate::a::b`, `super::c`, `self::d`,
/// and `x::e` for a child module `x` the file declares (as `self::x::e`).
fn inline_paths(code: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let children: Vec<String> = child_modules(code).into_iter().map(|c| format!("{c}::")).collect();
    for (n, line) in code.lines().enumerate() {
        let t = line.trim_start();
        if t.starts_with("use ") || t.starts_with("pub use ") || t.starts_with("pub(crate) use ") {
            continue;
        }
        for root in ["crate::", "super::", "self::"].into_iter().chain(children.iter().map(String::as_str)) {
            let mut from = 0;
            while let Some(i) = line[from..].find(root) {
                let at = from + i;
                let before = line[..at].chars().last();
                from = at + root.len();
                if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                    continue;
                }
                let path: String =
                    line[at..].chars().take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':').collect();
                let path = path.trim_end_matches(':');
                let path = if ["crate::", "super::", "self::"].contains(&root) {
                    path.to_string()
                } else {
                    format!("self::{path}")
                };
                out.push((n + 1, path));
            }
        }
    }
    out
}

/// A path as named in module `here`, made absolute (from the crate root), or `None` for an
/// outside crate's path.
fn absolute(here: &[String], path: &str) -> Option<Vec<String>> {
    let mut segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let mut base: Vec<String> = match segs.first() {
        Some(&"crate") => {
            segs.remove(0);
            Vec::new()
        }
        Some(&"super") | Some(&"self") => here.to_vec(),
        _ => return None,
    };
    while let Some(&s) = segs.first() {
        match s {
            "super" => {
                base.pop();
            }
            "self" => {}
            _ => break,
        }
        segs.remove(0);
    }
    base.extend(segs.into_iter().map(str::to_string));
    Some(base)
}

/// The file-to-file edges of the crate's non-test code: (from, to) with the first place
/// that names it. A name reached through a `pub use` re-export counts as an edge to the file
/// that defines it, not to the one that re-exports it; re-exports themselves are no edge.
fn file_edges(files: &[ModuleFile]) -> BTreeMap<(String, String), String> {
    let by_path: BTreeMap<Vec<String>, usize> = files.iter().enumerate().map(|(i, f)| (f.path.clone(), i)).collect();
    // Each file's re-exports: name -> absolute path; and its glob re-exports.
    let mut reexports: Vec<BTreeMap<String, Vec<String>>> = vec![BTreeMap::new(); files.len()];
    let mut globs: Vec<Vec<Vec<String>>> = vec![Vec::new(); files.len()];
    for (i, f) in files.iter().enumerate() {
        for (_, is_pub, paths) in use_statements(&f.code) {
            if !is_pub {
                continue;
            }
            for p in paths {
                let rel = if p.starts_with("crate") || p.starts_with("super") || p.starts_with("self") {
                    p.clone()
                } else {
                    format!("self::{p}")
                };
                let Some(abs) = absolute(&f.path, &rel) else { continue };
                if abs.last().is_some_and(|l| l == "*") {
                    globs[i].push(abs[..abs.len() - 1].to_vec());
                } else if let Some(name) = abs.last() {
                    reexports[i].insert(name.clone(), abs.clone());
                }
            }
        }
    }
    let defines = |file: usize, name: &str| {
        let code = &files[file].code;
        ["struct", "enum", "fn", "const", "type", "trait", "static", "mod"]
            .iter()
            .any(|kw| code.contains(&format!("{kw} {name}")))
            || code.contains(&format!("macro_rules! {name}"))
    };
    // The file an absolute path lands in, following re-exports (a bounded number of times).
    let resolve = |abs: &[String]| -> Option<usize> {
        let mut abs = abs.to_vec();
        for _ in 0..8 {
            let n = (1..=abs.len()).rev().find(|n| by_path.contains_key(&abs[..*n]))?;
            let file = by_path[&abs[..n]];
            let Some(name) = abs.get(n) else { return Some(file) };
            if let Some(target) = reexports[file].get(name) {
                let mut next = target.clone();
                next.extend(abs[n + 1..].iter().cloned());
                abs = next;
                continue;
            }
            if !defines(file, name) {
                if let Some(glob) = globs[file].iter().find(|g| by_path.get(*g).is_some_and(|&t| defines(t, name))) {
                    let mut next = glob.clone();
                    next.extend(abs[n..].iter().cloned());
                    abs = next;
                    continue;
                }
            }
            return Some(file);
        }
        None
    };
    let mut edges = BTreeMap::new();
    for (i, f) in files.iter().enumerate() {
        let mut named: Vec<(usize, String)> = Vec::new();
        let children = child_modules(&f.code);
        for (line, is_pub, paths) in use_statements(&f.code) {
            if !is_pub {
                // `use child::x` names a child module the file declares.
                let local = |p: &String| children.iter().any(|c| p.starts_with(&format!("{c}::")));
                named.extend(paths.into_iter().map(|p| (line, if local(&p) { format!("self::{p}") } else { p })));
            }
        }
        named.extend(inline_paths(&f.code));
        for (line, p) in named {
            let Some(abs) = absolute(&f.path, &p) else { continue };
            let abs: Vec<String> = abs.into_iter().filter(|s| s != "*").collect();
            // `crate::Error` and `crate::Result` are the root's re-exports of `error`.
            let abs = if abs.len() == 1 && (abs[0] == "Error" || abs[0] == "Result") {
                vec!["error".to_string()]
            } else {
                abs
            };
            if let Some(j) = resolve(&abs) {
                if j != i {
                    edges.entry((f.rel.clone(), files[j].rel.clone())).or_insert_with(|| format!("{}:{line}", f.rel));
                }
            }
        }
    }
    edges
}

/// The strongly connected groups of more than one file (Tarjan's algorithm).
fn cycles(edges: &BTreeMap<(String, String), String>) -> Vec<Vec<String>> {
    let mut nodes: Vec<&String> = edges.keys().flat_map(|(a, b)| [a, b]).collect();
    nodes.sort();
    nodes.dedup();
    let index_of: BTreeMap<&String, usize> = nodes.iter().enumerate().map(|(i, n)| (*n, i)).collect();
    let mut next = vec![Vec::new(); nodes.len()];
    for (a, b) in edges.keys() {
        next[index_of[a]].push(index_of[b]);
    }
    struct Tarjan {
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on_stack: Vec<bool>,
        stack: Vec<usize>,
        counter: usize,
        groups: Vec<Vec<usize>>,
    }
    fn visit(t: &mut Tarjan, next: &[Vec<usize>], v: usize) {
        t.index[v] = Some(t.counter);
        t.low[v] = t.counter;
        t.counter += 1;
        t.stack.push(v);
        t.on_stack[v] = true;
        for &w in &next[v] {
            match t.index[w] {
                None => {
                    visit(t, next, w);
                    t.low[v] = t.low[v].min(t.low[w]);
                }
                Some(iw) if t.on_stack[w] => t.low[v] = t.low[v].min(iw),
                _ => {}
            }
        }
        if Some(t.low[v]) == t.index[v] {
            let mut group = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on_stack[w] = false;
                group.push(w);
                if w == v {
                    break;
                }
            }
            if group.len() > 1 {
                t.groups.push(group);
            }
        }
    }
    let n = nodes.len();
    let mut t = Tarjan {
        index: vec![None; n],
        low: vec![0; n],
        on_stack: vec![false; n],
        stack: Vec::new(),
        counter: 0,
        groups: Vec::new(),
    };
    for v in 0..n {
        if t.index[v].is_none() {
            visit(&mut t, &next, v);
        }
    }
    t.groups
        .into_iter()
        .map(|g| {
            let mut names: Vec<String> = g.into_iter().map(|i| nodes[i].clone()).collect();
            names.sort();
            names
        })
        .collect()
}

#[test]
fn use_trees_expand_and_paths_resolve() {
    assert_eq!(expand_use("super::{a, b::{c, self}}"), ["super::a", "super::b::c", "super::b"]);
    let here: Vec<String> = ["sweep", "store"].iter().map(|s| s.to_string()).collect();
    assert_eq!(absolute(&here, "super::shard::Record").unwrap(), ["sweep", "shard", "Record"]);
    assert_eq!(absolute(&here, "crate::model::Model").unwrap(), ["model", "Model"]);
    assert_eq!(absolute(&here, "self::inner").unwrap(), ["sweep", "store", "inner"]);
    assert!(absolute(&here, "serde::Serialize").is_none());
    let code = "use super::a;\npub use b::X;\nfn f() { crate::c::g(); super::d::h(); }\n";
    let uses = use_statements(code);
    assert_eq!(uses.len(), 2);
    assert!(!uses[0].1 && uses[1].1);
    let inline: Vec<String> = inline_paths(code).into_iter().map(|(_, p)| p).collect();
    assert_eq!(inline, ["crate::c::g", "super::d::h"]);
    let with_child = "mod inner;\nfn f() { inner::g(); }\n";
    assert_eq!(inline_paths(with_child), [(2, "self::inner::g".to_string())]);
}

#[test]
fn a_cycle_of_files_is_found() {
    let edge = |a: &str, b: &str| ((a.to_string(), b.to_string()), String::new());
    let edges: BTreeMap<_, _> = [edge("a", "b"), edge("b", "c"), edge("c", "a"), edge("c", "d")].into_iter().collect();
    assert_eq!(cycles(&edges), vec![vec!["a".to_string(), "b".to_string(), "c".to_string()]]);
    let acyclic: BTreeMap<_, _> = [edge("a", "b"), edge("b", "c"), edge("a", "c")].into_iter().collect();
    assert!(cycles(&acyclic).is_empty());
}

#[test]
fn no_file_reaches_back_to_itself() {
    let files = module_files();
    let edges = file_edges(&files);
    let found = cycles(&edges);
    let mut report = Vec::new();
    for group in &found {
        report.push(format!("a cycle between {} files:", group.len()));
        for ((a, b), at) in &edges {
            if group.contains(a) && group.contains(b) {
                report.push(format!("  {a} -> {b} ({at})"));
            }
        }
    }
    assert!(found.is_empty(), "{}", report.join("\n"));
}

#[test]
fn no_folder_holds_more_than_its_share_of_src() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let lines = |p: &Path| std::fs::read_to_string(p).unwrap().lines().count();
    let total: usize = files.iter().map(|f| lines(f)).sum();
    let mut per_folder: BTreeMap<String, usize> = BTreeMap::new();
    for file in &files {
        let rel = file.strip_prefix(&src).unwrap().to_string_lossy().replace('\\', "/");
        let parts: Vec<&str> = rel.split('/').collect();
        for depth in 1..parts.len() {
            *per_folder.entry(parts[..depth].join("/")).or_default() += lines(file);
        }
    }
    let over: Vec<String> = per_folder
        .iter()
        .filter(|(_, &n)| n as f64 > FOLDER_SHARE * total as f64)
        .map(|(f, n)| format!("src/{f}/ holds {n} of {total} lines ({:.1} %)", 100.0 * *n as f64 / total as f64))
        .collect();
    assert!(over.is_empty(), "{}", over.join("\n"));
}
