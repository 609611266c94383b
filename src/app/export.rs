//! `wingsweep export STORE --csv`: a sweep's Zarr store back to its CSV tables, the same
//! bytes the sweep itself writes with `outputs = ["csv"]`.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::output::OutputSet;
use crate::store;
use crate::store::tables::{columns, At, BifurcationRow, DensityRow, InstanceRow, SpeedAt};

/// Options of `wingsweep export`.
#[derive(Debug, Clone)]
pub struct ExportJob {
    pub store: PathBuf,
    pub out: PathBuf,
    /// Export a damaged store, its damaged chunks' rows marked (class `damaged`).
    pub allow_damaged: bool,
}

impl ExportJob {
    /// `out` left out: a `csv` folder beside the store.
    pub fn new(store: PathBuf, csv: bool, out: Option<PathBuf>, allow_damaged: bool) -> Result<Self> {
        if !csv {
            return Err(Error::invalid("export", "name the format to write: --csv"));
        }
        store::open_store(&store)?;
        let out = out.unwrap_or_else(|| store.parent().unwrap_or(Path::new(".")).join("csv"));
        Ok(ExportJob { store, out, allow_damaged })
    }
}

/// Adds `instances.csv`, `bifurcation.csv`, and with a density `density.csv`, and with
/// further axes `points.csv`, to `out` (`wingsweep sweep` writes its CSV this way too).
pub fn add_tables(out: &mut OutputSet, t: &store::StoredTables) -> Result<()> {
    let keys: Vec<&str> = t.keys.iter().map(String::as_str).collect();
    out.add_table("instances.csv", &columns::<At, InstanceRow>(&keys), &t.instances)?;
    out.add_table("bifurcation.csv", &columns::<At, BifurcationRow>(&keys), &t.bifurcation)?;
    if let Some(d) = &t.density {
        out.add_table("density.csv", &columns::<SpeedAt, DensityRow>(&keys), d)?;
    }
    if let Some(points) = &t.points {
        out.add_table("points.csv", &crate::store::tables::point_columns(&keys), points)?;
    }
    Ok(())
}

/// Adds the tables of the store at `dir` to `out`: a store without further axes a chunk
/// at a time (`store::ChunkRows`), any other whole. Returns how many instances and
/// Poincare points the tables have. Nothing comes from a store that its manifest does not
/// vouch for (`integrity`), unless `allow_damaged`: then a damaged chunk's rows are marked.
pub fn add_store_tables(out: &mut OutputSet, dir: &Path, allow_damaged: bool) -> Result<(usize, usize)> {
    if !allow_damaged {
        crate::store::integrity::verify(dir)?;
    }
    let Some(rows) = store::ChunkRows::open(dir, allow_damaged)? else {
        let t = store::read_tables(dir, allow_damaged)?;
        add_tables(out, &t)?;
        return Ok((t.instances.len(), t.bifurcation.len()));
    };
    let keys: [&str; 0] = [];
    let mut failed = None;
    let mut counted = (0, 0);
    let instances = (0..rows.chunk_count())
        .map_while(|c| rows.instances(c).map_err(|e| failed = Some(e)).ok())
        .flatten()
        .inspect(|_| counted.0 += 1);
    out.add_table("instances.csv", &columns::<At, InstanceRow>(&keys), instances)?;
    if let Some(e) = failed.take() {
        return Err(e);
    }
    let points = (0..rows.chunk_count())
        .map_while(|c| rows.bifurcation(c).map_err(|e| failed = Some(e)).ok())
        .flatten()
        .inspect(|_| counted.1 += 1);
    out.add_table("bifurcation.csv", &columns::<At, BifurcationRow>(&keys), points)?;
    if let Some(e) = failed {
        return Err(e);
    }
    if let Some(d) = rows.density()? {
        out.add_table("density.csv", &columns::<SpeedAt, DensityRow>(&keys), d)?;
    }
    Ok(counted)
}

/// `wingsweep check-store DIR`: the store (DIR, or DIR's `results.zarr`) checked whole; its
/// damage printed as a table and refused in one error line.
pub fn run_check_store(dir: &Path) -> Result<String> {
    let inner = dir.join(store::STORE_NAME);
    let dir = if inner.join("zarr.json").is_file() { inner } else { dir.to_path_buf() };
    let report = crate::store::integrity::check(&dir)?;
    if report.damage.is_empty() {
        return Ok(report.verdict());
    }
    crate::console::print_stdout(&report.table())?;
    Err(crate::store::integrity::damage_error(&dir, &report.damage))
}

/// Writes `instances.csv`, `bifurcation.csv`, and with a density `density.csv`, and with
/// further axes `points.csv`.
pub fn run_export(job: &ExportJob) -> Result<String> {
    // With --allow-damaged, the damage is said before anything is written.
    let damage = if job.allow_damaged { crate::store::integrity::check(&job.store)?.damage } else { Vec::new() };
    for d in &damage {
        crate::console::note(&format!("warning: {}: {d}", job.store.display()));
    }
    let mut out = OutputSet::prepare(&job.out)?;
    let (instances, points) = add_store_tables(&mut out, &job.store, job.allow_damaged)?;
    out.commit()?;
    let marked = if damage.is_empty() {
        String::new()
    } else {
        format!(
            " ({} problems in the store; the rows of its damaged chunks have class `{}`)",
            damage.len(),
            store::DAMAGED_CLASS
        )
    };
    Ok(format!(
        "exported {instances} instances and {points} Poincare points from {} to {}{marked}",
        job.store.display(),
        job.out.display()
    ))
}
