//! The configuration reference's tables (docs/configuration.md, which the README points
//! to) against the code's defaults: every default the tables
//! state in plain values (numbers, quoted strings, booleans, `-` for "unset", `[]`) must be
//! the value a config that leaves the key out gets. The model table is checked against
//! `WingConfig::default()`, the `[sweep]` table against the embedded `sweep_default.toml`.

use wingsweep::config::WingConfig;

/// `key` (dotted) in `table`.
fn lookup<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut parts = key.split('.');
    let mut value = table.get(parts.next()?)?;
    for part in parts {
        value = value.as_table()?.get(part)?;
    }
    Some(value)
}

/// The value in force for keys that are unset by default and fall back to one value.
fn in_force(key: &str) -> Option<toml::Value> {
    let h = WingConfig::default().hinge;
    match key {
        "hinge.freeplay_law" => toml::Value::try_from(h.law()).ok(),
        "hinge.cubic_sign" => toml::Value::try_from(h.sign()).ok(),
        "hinge.cubic_mode" => toml::Value::try_from(h.mode()).ok(),
        _ => None,
    }
}

/// A stated default as a TOML value: `Some(None)` for `-` (unset), `None` when it is prose.
fn stated(text: &str) -> Option<Option<toml::Value>> {
    let t = text.trim().trim_matches('`');
    if t == "-" {
        return Some(None);
    }
    let parsed: toml::Table = toml::from_str(&format!("v = {t}")).ok()?;
    Some(parsed.get("v").cloned())
}

fn same(a: &toml::Value, b: &toml::Value) -> bool {
    match (a.as_float().or(a.as_integer().map(|i| i as f64)), b.as_float().or(b.as_integer().map(|i| i as f64))) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// Checks the rows of the table under `heading`; returns how many keys it checked.
fn check_table(readme: &str, heading: &str, prefix: &str, defaults: &toml::Table, wrong: &mut Vec<String>) -> usize {
    let section = readme.split(heading).nth(1).unwrap_or_else(|| panic!("docs/configuration.md has no {heading}"));
    let mut checked = 0;
    for line in section.lines().skip_while(|l| !l.starts_with('|')).take_while(|l| l.starts_with('|') || l.is_empty()) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() < 4 || !cells[1].starts_with('`') {
            continue;
        }
        let keys: Vec<&str> = cells[1].split(", ").map(|k| k.trim_matches('`')).collect();
        let values: Vec<&str> = cells[2].split(", ").collect();
        if keys.len() != values.len() || keys.iter().any(|k| k.starts_with('.')) {
            continue;
        }
        for (key, value) in keys.iter().zip(values) {
            let Some(expected) = stated(value) else { continue };
            let full = format!("{prefix}{key}");
            let actual = lookup(defaults, &full).cloned().or_else(|| in_force(&full));
            let actual = actual.as_ref();
            let ok = match (&expected, actual) {
                (None, None) => true,
                (Some(e), Some(a)) => same(e, a),
                _ => false,
            };
            if !ok {
                wrong.push(format!("{full}: docs/configuration.md says {value}, the code {actual:?}"));
            }
            checked += 1;
        }
    }
    checked
}

#[test]
fn the_readme_configuration_tables_state_the_code_s_defaults() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/configuration.md")).unwrap();
    let model = toml::Table::try_from(WingConfig::default()).unwrap();
    let sweep = toml::Table::try_from(WingConfig::embedded_sweep_default()).unwrap();
    let mut wrong = Vec::new();
    let model_keys = check_table(&readme, "## Configuration reference", "", &model, &mut wrong);
    let sweep_keys = check_table(&readme, "### `[sweep]`", "sweep.", &sweep, &mut wrong);
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    // The check covers most of each table, not a handful of rows.
    assert!(model_keys >= 25 && sweep_keys >= 15, "checked {model_keys} model and {sweep_keys} sweep keys");
}

/// The keys whose value a `[sweep]` table that leaves them out gets differs from the
/// embedded default sweep's: the grid's size and the density's range. The reference table
/// says so under its heading; every other key, the window included, is the same.
const LEAVE_OUT_DIFFERS: [&str; 3] = ["speed_count", "beta0_count", "density_beta_limit_rad"];

#[test]
fn a_sweep_table_that_leaves_a_key_out_gets_the_embedded_default_but_the_grid_size() {
    let embedded = toml::Table::try_from(WingConfig::embedded_sweep_default().sweep).unwrap();
    let left_out = toml::Table::try_from(wingsweep::config::SweepConfig::default()).unwrap();
    let mut differ: Vec<&str> = embedded
        .keys()
        .chain(left_out.keys())
        .filter(|k| match (embedded.get(*k), left_out.get(*k)) {
            (Some(a), Some(b)) => !same(a, b) && a.as_table().is_none(),
            _ => true,
        })
        .map(String::as_str)
        .collect();
    differ.sort_unstable();
    differ.dedup();
    let mut expected = LEAVE_OUT_DIFFERS.to_vec();
    expected.sort_unstable();
    assert_eq!(differ, expected);
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/configuration.md")).unwrap();
    let section = readme.split("### `[sweep]`").nth(1).unwrap();
    let intro: String = section.lines().take_while(|l| !l.starts_with('|')).collect();
    for key in LEAVE_OUT_DIFFERS {
        let value = lookup(&left_out, key).unwrap();
        assert!(
            intro.contains(&format!("`{key} = {value}`")),
            "docs/configuration.md's [sweep] heading does not say that a left-out {key} is {value}"
        );
    }
    // One default window: the embedded file's, stated in the table.
    assert_eq!(
        (lookup(&left_out, "transient_s"), lookup(&left_out, "duration_s")),
        (lookup(&embedded, "transient_s"), lookup(&embedded, "duration_s"))
    );
}

#[test]
fn a_drifted_default_is_caught() {
    let model = toml::Table::try_from(WingConfig::default()).unwrap();
    let mut wrong = Vec::new();
    let table = "## Configuration reference\n| key | default | meaning |\n|---|---|---|\n\
                 | `plate.spanwise_panels`, `plate.chordwise_panels` | 20, 20 | N_s, N_c |\n";
    assert_eq!(check_table(table, "## Configuration reference", "", &model, &mut wrong), 2);
    assert_eq!(wrong.len(), 1, "{wrong:?}");
    assert!(wrong[0].contains("plate.chordwise_panels"));
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(rel))
        .unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The README is a manual: at most this many lines.
const README_MAX_LINES: usize = 200;
/// No line of the README or of a document under `docs/` is longer (a table cell that
/// needs more is a section).
const MAX_LINE_CHARS: usize = 400;
/// `docs/performance.md` holds the current figures and the method; the dated rounds go to
/// `docs/performance-log.md`.
const PERFORMANCE_MAX_LINES: usize = 250;

#[test]
fn the_readme_is_a_short_manual_and_no_document_line_is_a_wall() {
    let readme = read("README.md");
    let lines = readme.lines().count();
    assert!(lines <= README_MAX_LINES, "README.md has {lines} lines; at most {README_MAX_LINES}");
    let mut docs: Vec<String> = vec!["README.md".into(), "CONTRIBUTING.md".into()];
    for entry in std::fs::read_dir(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs")).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if name.ends_with(".md") && name != "performance-log.md" {
            docs.push(format!("docs/{name}"));
        }
    }
    for doc in docs {
        for (i, line) in read(&doc).lines().enumerate() {
            let n = line.chars().count();
            assert!(n <= MAX_LINE_CHARS, "{doc}:{}: {n} characters; at most {MAX_LINE_CHARS}", i + 1);
        }
    }
    let performance = read("docs/performance.md").lines().count();
    assert!(performance <= PERFORMANCE_MAX_LINES, "docs/performance.md has {performance} lines");
}

#[test]
fn the_readme_starts_with_the_two_commands_and_ci_runs_the_second() {
    let readme = read("README.md");
    let block: Vec<&str> = readme.split("```sh\n").nth(1).unwrap().split("```").next().unwrap().lines().collect();
    let commands: Vec<&str> = block.iter().map(|l| l.split('#').next().unwrap().trim()).collect();
    assert_eq!(commands, ["cargo run --release -- sweep", "bash scripts/test.sh"]);
    assert!(read(".ci/run").lines().any(|l| l.trim() == "bash scripts/test.sh"));
}

#[test]
fn the_commit_msg_hook_refuses_a_subject_over_100_characters() {
    let dir = tempfile::tempdir().unwrap();
    let hook = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/commit-msg");
    let run = |message: &str| {
        let file = dir.path().join("COMMIT_EDITMSG");
        std::fs::write(&file, message).unwrap();
        std::process::Command::new("bash").arg(&hook).arg(&file).output().unwrap()
    };
    let long = format!("docs: {}\n\nbody\n", "x".repeat(95));
    let out = run(&long);
    assert!(!out.status.success(), "a 101-character subject passed");
    assert!(String::from_utf8_lossy(&out.stderr).contains("101 characters"));
    assert!(run(&format!("docs: {}\n", "x".repeat(94))).status.success(), "a 100-character subject was refused");
    assert!(run("store: write chunks by rename\n\nwhy\n").status.success());
    assert!(!run("# only a comment\n\n").status.success(), "an empty subject passed");
}
