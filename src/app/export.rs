//! `wingsweep export STORE --csv`: a sweep's Zarr store back to its CSV tables, the same
//! bytes the sweep itself writes with `outputs = ["csv"]`.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::output::OutputSet;
use crate::sweep::store;
use crate::sweep::tables::{columns, At, BifurcationRow, DensityRow, InstanceRow, SpeedAt};

/// Options of `wingsweep export`.
#[derive(Debug, Clone)]
pub struct ExportJob {
    pub store: PathBuf,
    pub out: PathBuf,
}

impl ExportJob {
    /// `out` left out: a `csv` folder beside the store.
    pub fn new(store: PathBuf, csv: bool, out: Option<PathBuf>) -> Result<Self> {
        if !csv {
            return Err(Error::invalid("export", "name the format to write: --csv"));
        }
        if !store.join("zarr.json").is_file() {
            return Err(Error::invalid("STORE", format!("{} is not a Zarr store (no zarr.json)", store.display())));
        }
        let out = out.unwrap_or_else(|| store.parent().unwrap_or(Path::new(".")).join("csv"));
        Ok(ExportJob { store, out })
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
        out.add_table("points.csv", &crate::sweep::study::point_columns(&keys), points)?;
    }
    Ok(())
}

/// Writes `instances.csv`, `bifurcation.csv`, and with a density `density.csv`, and with
/// further axes `points.csv`.
pub fn run_export(job: &ExportJob) -> Result<String> {
    let t = store::read_tables(&job.store)?;
    let mut out = OutputSet::prepare(&job.out)?;
    add_tables(&mut out, &t)?;
    out.commit()?;
    Ok(format!(
        "exported {} instances and {} Poincare points from {} to {}",
        t.instances.len(),
        t.bifurcation.len(),
        job.store.display(),
        job.out.display()
    ))
}
