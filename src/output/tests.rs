use super::*;

fn listing(d: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

fn write_set(dir: &Path, files: &[(&str, &str)]) -> Result<Vec<PathBuf>> {
    let mut out = OutputSet::prepare(dir)?;
    for (name, text) in files {
        out.add(name, text.as_bytes().to_vec())?;
    }
    out.commit()
}

#[test]
fn a_folder_made_for_a_run_that_never_commits_is_removed_and_others_stay() {
    let root = tempfile::tempdir().unwrap();
    drop(OutputSet::prepare(&root.path().join("a/b/c")).unwrap());
    assert!(listing(root.path()).is_empty(), "the run left {:?}", listing(root.path()));
    let existing = root.path().join("keep");
    std::fs::create_dir(&existing).unwrap();
    drop(OutputSet::prepare(&existing).unwrap());
    assert!(existing.is_dir());
    assert_eq!(listing(root.path()), ["keep"]);
    write_set(&root.path().join("x/y"), &[("f.txt", "hi")]).unwrap();
    assert_eq!(std::fs::read(root.path().join("x/y/f.txt")).unwrap(), b"hi");
}

#[test]
fn nothing_appears_under_the_target_before_commit_and_a_later_set_replaces_the_whole_folder() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("run");
    let mut out = OutputSet::prepare(&dir).unwrap();
    out.add_csv::<(u32, u32)>("t.csv", (0..3).map(|k| (k, 2 * k))).unwrap();
    out.add("sub/note.txt", b"n".to_vec()).unwrap();
    assert!(!dir.exists(), "the target exists before commit");
    out.commit().unwrap();
    assert_eq!(listing(&dir), [MARKER, "sub", "t.csv"]);
    assert_eq!(std::fs::read_to_string(dir.join("t.csv")).unwrap(), "0,0\n1,2\n2,4\n");
    // A second run with fewer files: the first run's extra files do not survive.
    write_set(&dir, &[("t.csv", "new\n")]).unwrap();
    assert_eq!(listing(&dir), [MARKER, "t.csv"]);
    assert_eq!(std::fs::read_to_string(dir.join("t.csv")).unwrap(), "new\n");
    assert_eq!(listing(root.path()), ["run"], "no staging folder stays beside the result");
    let manifest: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join(MARKER)).unwrap()).unwrap();
    assert_eq!(manifest["files"], serde_json::json!(["t.csv"]));
}

#[test]
fn a_folder_of_other_files_is_refused_untouched_and_an_empty_one_is_taken() {
    let root = tempfile::tempdir().unwrap();
    std::fs::write(root.path().join("thesis.tex"), b"years of work").unwrap();
    let e = write_set(root.path(), &[("t.csv", "x")]).unwrap_err().to_string();
    assert!(e.contains("holds files that no wingsweep run wrote") && e.contains(MARKER), "{e}");
    assert_eq!(listing(root.path()), ["thesis.tex"]);
    let file = root.path().join("thesis.tex");
    assert!(write_set(&file, &[("t.csv", "x")]).unwrap_err().to_string().contains("is a file, not a folder"));
    let empty = root.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    write_set(&empty, &[("t.csv", "x")]).unwrap();
    assert_eq!(listing(&empty), [MARKER, "t.csv"]);
    assert!(write_set(Path::new("/"), &[("t.csv", "x")]).is_err());
}

#[test]
fn a_killed_run_s_staging_folder_is_removed_by_the_next_run_and_a_live_one_is_left_alone() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("run");
    write_set(&dir, &[("a.txt", "old")]).unwrap();
    // What SIGKILL leaves: a staging folder no process holds.
    let dead = root.path().join(".run.wingsweep-999999-0-0");
    std::fs::create_dir(&dead).unwrap();
    std::fs::write(dead.join("a.txt"), b"half").unwrap();
    // A live run's: held by its lock.
    let live = root.path().join(".run.wingsweep-live");
    std::fs::create_dir(&live).unwrap();
    let held = File::open(&live).unwrap();
    held.lock().unwrap();
    // Another target's staging folder is not ours to remove.
    let other = root.path().join(".runs.wingsweep-1-0-0");
    std::fs::create_dir(&other).unwrap();
    write_set(&dir, &[("a.txt", "new")]).unwrap();
    assert_eq!(listing(root.path()), [".run.wingsweep-live", ".runs.wingsweep-1-0-0", "run"]);
    assert_eq!(std::fs::read_to_string(dir.join("a.txt")).unwrap(), "new");
}

#[test]
fn a_set_swapped_aside_by_the_fallback_is_put_back_when_the_run_died_before_the_second_rename() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("run");
    write_set(&dir, &[("a.txt", "old")]).unwrap();
    std::fs::rename(&dir, root.path().join(".run.wingsweep-7-0-0-old")).unwrap();
    let out = OutputSet::prepare(&dir).unwrap();
    assert_eq!(std::fs::read_to_string(dir.join("a.txt")).unwrap(), "old", "the old set is back in place");
    drop(out);
    assert_eq!(listing(root.path()), ["run"]);
}

#[test]
fn a_failed_late_product_leaves_the_rest_committed_and_says_what_failed() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("run");
    let mut out = OutputSet::prepare(&dir).unwrap();
    out.add("table.csv", b"a\n".to_vec()).unwrap();
    out.add_late("map.png", Err(Error::Output { path: "figure".into(), reason: "no font".into() })).unwrap();
    out.add_late("ok.png", Ok(b"png".to_vec())).unwrap();
    let e = out.commit().unwrap_err().to_string();
    assert!(e.contains("map.png") && e.contains("no font") && !e.contains('\n'), "{e}");
    assert_eq!(listing(&dir), [MARKER, "ok.png", "table.csv"]);
    let manifest: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join(MARKER)).unwrap()).unwrap();
    assert_eq!(manifest["failed"][0][0], "map.png");
}

#[test]
fn an_empty_table_still_has_its_header() {
    #[derive(Serialize, Default)]
    struct Row {
        speed_m_s: f64,
        count: Option<u32>,
    }
    let root = tempfile::tempdir().unwrap();
    let mut out = OutputSet::prepare(root.path()).unwrap();
    out.add_csv::<Row>("empty.csv", std::iter::empty::<Row>()).unwrap();
    out.add_csv::<Row>("one.csv", [Row { speed_m_s: 2.0, count: Some(3) }]).unwrap();
    out.commit().unwrap();
    assert_eq!(std::fs::read_to_string(root.path().join("empty.csv")).unwrap(), "speed_m_s,count\n");
    assert_eq!(std::fs::read_to_string(root.path().join("one.csv")).unwrap(), "speed_m_s,count\n2.0,3\n");
}

#[test]
fn names_that_leave_the_folder_are_refused() {
    let root = tempfile::tempdir().unwrap();
    let mut out = OutputSet::prepare(&root.path().join("run")).unwrap();
    for bad in ["../escape.txt", "/abs.txt", "", "a/../../b"] {
        assert!(out.add(bad, b"x".to_vec()).is_err(), "{bad:?} accepted");
    }
    drop(out);
    assert!(listing(root.path()).is_empty());
}

#[cfg(unix)]
#[test]
fn results_get_the_permissions_of_plainly_created_files_and_folders() {
    use std::os::unix::fs::PermissionsExt;
    let root = tempfile::tempdir().unwrap();
    let plain = root.path().join("plain.txt");
    std::fs::write(&plain, b"x").unwrap();
    let plain_dir = root.path().join("plain_dir");
    std::fs::create_dir(&plain_dir).unwrap();
    let dir = root.path().join("run");
    write_set(&dir, &[("result.csv", "a,b\n")]).unwrap();
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(&dir.join("result.csv")), mode(&plain));
    assert_eq!(mode(&dir), mode(&plain_dir));
    // A folder the user restricted keeps its permissions when a run replaces it.
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o750)).unwrap();
    write_set(&dir, &[("result.csv", "c,d\n")]).unwrap();
    assert_eq!(mode(&dir), 0o750);
}

#[test]
fn a_single_file_is_replaced_atomically_beside_other_files() {
    let root = tempfile::tempdir().unwrap();
    std::fs::write(root.path().join("other"), b"stays").unwrap();
    let path = root.path().join("cache/tuning.json");
    write_file_atomically(&path, b"{}").unwrap();
    write_file_atomically(&path, b"{\"a\":1}").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"{\"a\":1}");
    assert_eq!(listing(root.path()), ["cache", "other"]);
    assert_eq!(listing(&root.path().join("cache")), ["tuning.json"]);
}
