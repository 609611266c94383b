//! The store's readers: the classes and figure cells of a finished store (a sharded
//! sweep's finalize), the verification's engine side of picked instances, and the rows of
//! the CSV tables (`wingsweep export`). Every chunk is read through `integrity`, which
//! refuses a missing or corrupt one.

use std::path::Path;
use std::sync::Arc;

use serde_json::Value;
use zarrs::array::{data_type, Array};

use super::fields::*;
use super::integrity::{self, read_error};
use super::tables::{self, At, BifurcationRow, DensityRow, InstanceRow, SpeedAt};
use crate::analysis::Class;
use crate::config::AxisValue;
use crate::error::{Error, Result};
use crate::sweep::cells::{Cell, Cells};
use crate::sweep::layout;
use crate::sweep::points::PointRow;
use crate::sweep::SweepPlan;
use crate::verify::EngineSide;

/// The f64 fields the store at `dir` holds (layout 1 lacks `beta_late_amplitude_rad`).
fn stored_fields(dir: &Path) -> Vec<&'static F64Field> {
    f64_fields(exists(dir, "lyapunov_per_s")).into_iter().filter(|f| exists(dir, f.name)).collect()
}

/// The class a store's `class` array holds for instance `i` (`code`): an unwritten chunk's
/// fill (255) is an error.
fn stored_class(dir: &Path, code: u8, i: usize) -> Result<Class> {
    Class::ALL.get(code as usize).copied().ok_or_else(|| {
        read_error(dir, format!("array class: instance {i} has no class (code {code}): its chunk was never written"))
    })
}

/// The verification's engine side of the instances `picks` of `plan`, read back from the
/// store at `dir`: each chunk that holds one is read once.
pub fn engine_sides(dir: &Path, plan: &SweepPlan, picks: &[usize]) -> Result<Vec<EngineSide>> {
    let store = open_store(dir)?;
    let grid = Grid::of(plan);
    let chunks = grid.chunk_list();
    let mut by_chunk: std::collections::BTreeMap<usize, Vec<(usize, usize)>> = Default::default();
    for (k, &i) in picks.iter().enumerate() {
        let pos = plan.position_of(i);
        by_chunk.entry(chunks.partition_point(|c| c.positions.end <= pos)).or_default().push((k, pos));
    }
    let open = |name: &str| open_array(&store, dir, name);
    let lyapunov = plan.reducer.lyapunov.is_some();
    let mut names = vec!["duration_s", "beta_max_rad", "envelope_growth_per_s", "envelope_growth_stderr_per_s"];
    if lyapunov {
        names.extend(["lyapunov_per_s", "lyapunov_stderr_per_s"]);
    }
    let arrays: Vec<Array<Store>> = names.iter().map(|n| open(n)).collect::<Result<_>>()?;
    let (beta, class_array) = (open("poincare_beta_rad")?, open("class")?);
    let k = plan.reducer.poincare_capacity;
    let mut out: Vec<Option<EngineSide>> = vec![None; picks.len()];
    for (c, list) in by_chunk {
        let chunk = &chunks[c];
        let index = chunk.index(&grid.chunks);
        let values: Vec<Vec<f64>> =
            arrays.iter().map(|a| integrity::chunk::<f64>(a, dir, &index)).collect::<Result<_>>()?;
        let mut pindex = index.clone();
        pindex.push(0);
        let points: Vec<f64> = integrity::chunk(&beta, dir, &pindex)?;
        let codes: Vec<u8> = integrity::chunk(&class_array, dir, &index)?;
        for (slot, pos) in list {
            let j = pos - chunk.positions.start;
            let v = |f: usize| finite(values[f][j]);
            let class = stored_class(dir, codes[j], picks[slot])?;
            out[slot] = Some(EngineSide {
                class,
                duration_s: values[0][j],
                beta_max_rad: values[1][j],
                poincare_beta_rad: points[j * k..(j + 1) * k].iter().copied().filter(|b| !b.is_nan()).collect(),
                envelope_per_s: (v(2), v(3)),
                lyapunov_per_s: if lyapunov { (v(4), v(5)) } else { (None, None) },
            });
        }
    }
    out.into_iter().map(|e| e.ok_or_else(|| read_error(dir, "an instance to verify is outside the store"))).collect()
}

/// Deletes the temporary files of writers killed mid-write (`atomic`); none may run.
pub fn remove_temporaries(dir: &Path) -> Result<usize> {
    super::atomic::remove_temporaries(dir).map_err(|cause| Error::Io {
        action: "cannot clean the temporary files of",
        path: dir.to_path_buf(),
        cause,
    })
}

/// Each instance of `chunks` with its class, read from the store at `dir` a chunk at a
/// time: `each(instance, class)`.
pub fn classes_of_chunks(
    dir: &Path,
    plan: &SweepPlan,
    chunks: &[layout::Chunk],
    mut each: impl FnMut(usize, Class),
) -> Result<()> {
    let store = open_store(dir)?;
    let grid = Grid::of(plan);
    let array = open_array(&store, dir, "class")?;
    for chunk in chunks {
        let codes: Vec<u8> = integrity::chunk(&array, dir, &chunk.index(&grid.chunks))?;
        for (j, pos) in chunk.positions.clone().enumerate() {
            let i = plan.instance_at(pos);
            each(i, stored_class(dir, codes[j], i)?);
        }
    }
    Ok(())
}

/// The classes (in instance order) and the figures' cells of the sweep `plan` in the store
/// at `dir`, read a chunk at a time: what a sharded sweep's `finalize` draws from.
pub fn classes_and_cells(dir: &Path, plan: &SweepPlan) -> Result<(Vec<Class>, Cells)> {
    let store = open_store(dir)?;
    let grid = Grid::of(plan);
    let chunks = grid.chunk_list();
    let mut classes = vec![Class::Unsettled; plan.instance_count()];
    classes_of_chunks(dir, plan, &chunks, |i, c| classes[i] = c)?;
    let mut cells = Cells::new(plan.axes.point_count(), plan.speeds_m_s.len(), plan.beta0_rad.len());
    let lyapunov = plan.reducer.lyapunov.is_some();
    let mut names = vec!["beta_late_amplitude_rad", "envelope_growth_per_s", "envelope_growth_stderr_per_s"];
    if lyapunov {
        names.extend(["lyapunov_per_s", "lyapunov_stderr_per_s"]);
    }
    let open = |name: &str| open_array(&store, dir, name);
    let arrays: Vec<Array<Store>> = names.iter().map(|n| open(n)).collect::<Result<_>>()?;
    let beta = open("poincare_beta_rad")?;
    let k = plan.reducer.poincare_capacity;
    for chunk in chunks {
        let index = chunk.index(&grid.chunks);
        let get = |a: &Array<Store>| integrity::chunk::<f64>(a, dir, &index);
        let values: Vec<Vec<f64>> = arrays.iter().map(get).collect::<Result<_>>()?;
        let points: Vec<f64> = if cells.scatter {
            let mut pindex = index.clone();
            pindex.push(0);
            integrity::chunk(&beta, dir, &pindex)?
        } else {
            Vec::new()
        };
        let scatter = cells.scatter;
        for (j, pos) in chunk.positions.clone().enumerate() {
            let i = plan.instance_at(pos);
            let v = |f: usize| finite(values[f][j]);
            cells.put_with(plan.meta(i), || Cell {
                class: classes[i],
                beta_late_amplitude_rad: values[0][j],
                envelope: crate::analysis::EnvelopeGrowth {
                    per_s: v(1),
                    stderr_per_s: v(2),
                    early_per_s: None,
                    late_per_s: None,
                },
                lyapunov: lyapunov.then(|| crate::analysis::LyapunovExponent { per_s: v(3), stderr_per_s: v(4) }),
                poincare_beta_rad: if scatter {
                    points[j * k..(j + 1) * k].iter().copied().filter(|b| !b.is_nan()).collect()
                } else {
                    Vec::new()
                },
            });
        }
    }
    Ok((classes, cells))
}

/// A row of `points.csv`: the point's axis cells and its results.
pub type PointRows = (Vec<AxisValue>, PointRow);

/// A table row read back: its place, its axes' values and its fields.
pub type Row<P, R> = (P, Vec<AxisValue>, R);

/// A store read back: its grid and the rows of its three tables, in instance order.
#[derive(Debug, Clone)]
pub struct StoredTables {
    /// The further axes' keys.
    pub keys: Vec<String>,
    pub instances: Vec<Row<At, InstanceRow>>,
    pub bifurcation: Vec<Row<At, BifurcationRow>>,
    /// None without a density.
    pub density: Option<Vec<Row<SpeedAt, DensityRow>>>,
    /// `points.csv`'s rows; None without further axes.
    pub points: Option<Vec<PointRows>>,
}

/// Opens the array `name` of the store at `dir`.
fn open_array(store: &Arc<Store>, dir: &Path, name: &str) -> Result<Array<Store>> {
    Array::open(store.clone(), &format!("/{name}")).map_err(|e| read_error(dir, format!("array {name}: {e}")))
}

/// Opens the store at `dir`, refusing a folder that is not one.
pub fn open_store(dir: &Path) -> Result<Arc<Store>> {
    if !dir.join("zarr.json").is_file() {
        return Err(Error::invalid("STORE", format!("{} is not a Zarr store (no zarr.json)", dir.display())));
    }
    Ok(Arc::new(Store::new(dir).map_err(|e| read_error(dir, e))?))
}

/// Reads one array whole, each chunk checked (`integrity::whole`).
fn read<T: zarrs::array::ElementOwned>(store: &Arc<Store>, dir: &Path, name: &str) -> Result<Vec<T>> {
    integrity::whole(&open_array(store, dir, name)?, dir)
}

fn exists(dir: &Path, name: &str) -> bool {
    dir.join(name).join("zarr.json").is_file()
}

/// A coordinate's values: numbers, or names.
fn read_coordinate(store: &Arc<Store>, dir: &Path, name: &str) -> Result<Vec<AxisValue>> {
    let array = open_array(store, dir, name)?;
    if array.data_type() == &data_type::string() {
        let v: Vec<String> = read(store, dir, name)?;
        return Ok(v.into_iter().map(AxisValue::Text).collect());
    }
    if array.data_type() == &data_type::uint64() {
        let v: Vec<u64> = read(store, dir, name)?;
        return Ok(v.into_iter().map(AxisValue::Index).collect());
    }
    let v: Vec<f64> = read(store, dir, name)?;
    Ok(v.into_iter().map(AxisValue::Number).collect())
}

/// A store's grid: its further axes, airspeeds and beta0 values.
struct StoredGrid {
    axes: crate::sweep::axes::Axes,
    speeds: Vec<f64>,
    beta0: Vec<f64>,
}

impl StoredGrid {
    fn read(store: &Arc<Store>, dir: &Path) -> Result<Self> {
        let class = open_array(store, dir, "class")?;
        let dims: Vec<String> =
            class.dimension_names().clone().unwrap_or_default().into_iter().map(|d| d.unwrap_or_default()).collect();
        if dims.len() < 2 || dims[0] != "speed_m_s" || dims[1] != "beta0_rad" {
            return Err(read_error(dir, "array class has no speed_m_s x beta0_rad dimensions: not a wingsweep store"));
        }
        let coords: Vec<Vec<AxisValue>> = dims.iter().map(|d| read_coordinate(store, dir, d)).collect::<Result<_>>()?;
        let number = |v: &AxisValue| if let AxisValue::Number(x) = v { *x } else { f64::NAN };
        let sampled_keys = class.attributes().get("coordinates").and_then(Value::as_str).unwrap_or_default();
        let sampled: Vec<(String, Vec<f64>)> = sampled_keys
            .split_whitespace()
            .map(|k| Ok((k.to_string(), read(store, dir, k)?)))
            .collect::<Result<_>>()?;
        let axes = dims[2..].iter().cloned().zip(coords[2..].iter().cloned()).collect();
        Ok(StoredGrid {
            axes: crate::sweep::axes::Axes::from_store(axes, sampled),
            speeds: coords[0].iter().map(number).collect(),
            beta0: coords[1].iter().map(number).collect(),
        })
    }

    fn len(&self) -> usize {
        self.speeds.len() * self.beta0.len() * self.axes.point_count()
    }

    /// Instance `i`'s position in the store's C order (`Grid::order` inverted).
    fn position(&self, i: usize) -> usize {
        let cells = self.speeds.len() * self.beta0.len();
        (i % cells) * self.axes.point_count() + i / cells
    }

    /// Instance `i`'s place and its axes' cells.
    fn at(&self, i: usize) -> (At, Vec<AxisValue>) {
        let (ns, nb) = (self.speeds.len(), self.beta0.len());
        let at = At { speed_m_s: self.speeds[(i / nb) % ns], beta0_rad: self.beta0[i % nb] };
        (at, self.axes.cells(i / (ns * nb)))
    }
}

/// The per-instance arrays of a store, whole.
struct StoredFields {
    class: Vec<u8>,
    periodicity: Vec<u8>,
    counts: Vec<u64>,
    distinct: Vec<u64>,
    fields: Vec<&'static F64Field>,
    values: Vec<Vec<f64>>,
}

impl StoredFields {
    /// One chunk of each array (edge chunks padded: their positions come first).
    fn read_chunk(store: &Arc<Store>, dir: &Path, index: &[u64]) -> Result<Self> {
        let chunk = |name: &str| open_array(store, dir, name);
        fn get<T: zarrs::array::ElementOwned>(a: &Array<Store>, dir: &Path, index: &[u64]) -> Result<Vec<T>> {
            integrity::chunk(a, dir, index)
        }
        let fields = stored_fields(dir);
        let values = fields.iter().map(|f| get(&chunk(f.name)?, dir, index)).collect::<Result<_>>()?;
        Ok(StoredFields {
            class: get(&chunk("class")?, dir, index)?,
            periodicity: get(&chunk("periodicity")?, dir, index)?,
            counts: get(&chunk("poincare_count")?, dir, index)?,
            distinct: get(&chunk("poincare_distinct")?, dir, index)?,
            values,
            fields,
        })
    }

    /// The row of an instance whose chunk is damaged (`--allow-damaged`): class
    /// `damaged`, every field empty.
    fn damaged_row() -> InstanceRow {
        InstanceRow { class: DAMAGED_CLASS, duration_s: f64::NAN, ..Default::default() }
    }

    /// The row at store position `k`.
    fn row(&self, k: usize, periodicity_names: &[String]) -> InstanceRow {
        let mut row = InstanceRow {
            class: Class::ALL.get(self.class[k] as usize).map_or("unknown", |c| c.as_str()),
            poincare_count: self.counts[k],
            poincare_distinct: self.distinct[k] as usize,
            periodicity: Some(self.periodicity[k])
                .filter(|&c| c > 0)
                .and_then(|c| periodicity_names.get(c as usize).cloned()),
            ..Default::default()
        };
        for (f, v) in self.fields.iter().zip(&self.values) {
            (f.set)(&mut row, finite(v[k]));
        }
        row
    }
}

/// The rows of `instances.csv` and `bifurcation.csv` read a chunk at a time, for a store
/// without further axes: its positions are the instances' order, so the tables stream
/// with one chunk in memory (`read_tables` reads every row at once).
pub struct ChunkRows {
    store: Arc<Store>,
    dir: std::path::PathBuf,
    grid: StoredGrid,
    chunk_shape: Vec<u64>,
    chunks: Vec<layout::Chunk>,
    names: Vec<String>,
    /// A damaged chunk's rows marked (`damaged`) instead of refused.
    allow_damaged: bool,
}

/// The class an exported row of a damaged chunk has (`export --allow-damaged`).
pub const DAMAGED_CLASS: &str = "damaged";

/// The chunk shape and the chunks of the store's per-instance arrays (those of `class`).
fn instance_chunks(store: &Arc<Store>, dir: &Path) -> Result<(Vec<u64>, Vec<layout::Chunk>)> {
    let class = open_array(store, dir, "class")?;
    let origin = vec![0; class.dimensionality()];
    let chunk_shape: Vec<u64> = class
        .chunk_shape(&origin)
        .map_err(|e| read_error(dir, format!("array class: {e}")))?
        .iter()
        .map(|n| n.get())
        .collect();
    let chunks = layout::chunks(class.shape(), &chunk_shape);
    Ok((chunk_shape, chunks))
}

impl ChunkRows {
    /// None for a store with further axes. With `allow_damaged`, a chunk that cannot be
    /// read gives rows of class `damaged` and no Poincare points.
    pub fn open(dir: &Path, allow_damaged: bool) -> Result<Option<Self>> {
        let store = open_store(dir)?;
        let grid = StoredGrid::read(&store, dir)?;
        if !grid.axes.axes.is_empty() {
            return Ok(None);
        }
        let (chunk_shape, chunks) = instance_chunks(&store, dir)?;
        let names = tables::periodicity_names();
        Ok(Some(ChunkRows { store, dir: dir.to_path_buf(), grid, chunk_shape, chunks, names, allow_damaged }))
    }

    /// The chunks, in the store's order (the instances').
    pub fn chunk_count(&self) -> usize {
        self.chunks.len()
    }

    fn index(&self, c: usize) -> Vec<u64> {
        self.chunks[c].index(&self.chunk_shape)
    }

    /// Chunk `c`'s rows of `instances.csv`.
    pub fn instances(&self, c: usize) -> Result<Vec<Row<At, InstanceRow>>> {
        let fields = tolerated(StoredFields::read_chunk(&self.store, &self.dir, &self.index(c)), self.allow_damaged)?;
        let chunk = &self.chunks[c];
        Ok(chunk
            .positions
            .clone()
            .enumerate()
            .map(|(j, i)| {
                let (at, values) = self.grid.at(i);
                let row = fields.as_ref().map_or_else(StoredFields::damaged_row, |f| f.row(j, &self.names));
                (at, values, row)
            })
            .collect())
    }

    /// `density.csv`'s rows (None without a density).
    pub fn density(&self) -> Result<Option<Vec<Row<SpeedAt, DensityRow>>>> {
        read_density(&self.store, &self.dir, &self.grid.speeds, &self.grid.axes)
    }

    /// Chunk `c`'s rows of `bifurcation.csv`.
    pub fn bifurcation(&self, c: usize) -> Result<Vec<Row<At, BifurcationRow>>> {
        let mut index = self.index(c);
        index.push(0);
        let get = |name: &str| open_array(&self.store, &self.dir, name);
        let (beta_array, max_array) = (get("poincare_beta_rad")?, get("poincare_maximum")?);
        let read = integrity::chunk::<f64>(&beta_array, &self.dir, &index)
            .and_then(|b| Ok((b, integrity::chunk::<u8>(&max_array, &self.dir, &index)?)));
        let Some((beta, maximum)) = tolerated(read, self.allow_damaged)? else {
            return Ok(Vec::new());
        };
        let k = *beta_array.shape().last().unwrap_or(&0) as usize;
        let mut rows = Vec::new();
        for (j, i) in self.chunks[c].positions.clone().enumerate() {
            let (at, values) = self.grid.at(i);
            for p in j * k..(j + 1) * k {
                if !beta[p].is_nan() {
                    rows.push((at, values.clone(), BifurcationRow { beta_rad: beta[p], maximum: maximum[p] == 1 }));
                }
            }
        }
        Ok(rows)
    }
}

/// `r`'s value, or None for a failed read that `allow_damaged` lets pass.
fn tolerated<T>(r: Result<T>, allow_damaged: bool) -> Result<Option<T>> {
    match r {
        Ok(v) => Ok(Some(v)),
        Err(_) if allow_damaged => Ok(None),
        Err(e) => Err(e),
    }
}

/// Reads a store `write` made back into its tables' rows, a chunk at a time into their
/// places. With `allow_damaged`, a chunk that cannot be read gives rows of class
/// `damaged` and no Poincare points, and a damaged density or per-point array is left out.
pub fn read_tables(dir: &Path, allow_damaged: bool) -> Result<StoredTables> {
    let store = open_store(dir)?;
    let grid = StoredGrid::read(&store, dir)?;
    let names = tables::periodicity_names();
    let (chunk_shape, chunks) = instance_chunks(&store, dir)?;
    let (beta_array, max_array) =
        (open_array(&store, dir, "poincare_beta_rad")?, open_array(&store, dir, "poincare_maximum")?);
    let k = *beta_array.shape().last().unwrap_or(&0) as usize;
    let n = grid.len();
    let mut rows: Vec<InstanceRow> = vec![InstanceRow::default(); n];
    let mut points: Vec<Vec<BifurcationRow>> = vec![Vec::new(); n];
    for chunk in &chunks {
        let index = chunk.index(&chunk_shape);
        let fields = tolerated(StoredFields::read_chunk(&store, dir, &index), allow_damaged)?;
        let mut pindex = index.clone();
        pindex.push(0);
        let read_points = integrity::chunk::<f64>(&beta_array, dir, &pindex)
            .and_then(|b| Ok((b, integrity::chunk::<u8>(&max_array, dir, &pindex)?)));
        let poincare = tolerated(read_points, allow_damaged)?;
        for (j, pos) in chunk.positions.clone().enumerate() {
            rows[pos] = fields.as_ref().map_or_else(StoredFields::damaged_row, |f| f.row(j, &names));
            if let (Some((beta, maximum)), Some(_)) = (&poincare, &fields) {
                points[pos] = (j * k..(j + 1) * k)
                    .filter(|&p| !beta[p].is_nan())
                    .map(|p| BifurcationRow { beta_rad: beta[p], maximum: maximum[p] == 1 })
                    .collect();
            }
        }
    }
    let mut instances = Vec::with_capacity(n);
    let mut bifurcation = Vec::new();
    for i in 0..n {
        let (pos, (at, values)) = (grid.position(i), grid.at(i));
        bifurcation.extend(points[pos].iter().map(|&p| (at, values.clone(), p)));
        instances.push((at, values, std::mem::take(&mut rows[pos])));
    }
    let density = tolerated(read_density(&store, dir, &grid.speeds, &grid.axes), allow_damaged)?.flatten();
    let points = tolerated(read_points(&store, dir, &grid.axes), allow_damaged)?.flatten();
    let keys = grid.axes.column_keys().into_iter().map(String::from).collect();
    Ok(StoredTables { keys, instances, bifurcation, density, points })
}

/// The per-point arrays back as `points.csv`'s rows.
fn read_points(store: &Arc<Store>, dir: &Path, axes: &crate::sweep::axes::Axes) -> Result<Option<Vec<PointRows>>> {
    if axes.axes.is_empty() || !exists(dir, "flutter_speed_m_s") {
        return Ok(None);
    }
    let flutter: Vec<f64> = read(store, dir, "flutter_speed_m_s")?;
    let onset: Vec<f64> = read(store, dir, "lco_onset_min_m_s")?;
    let rows = (0..axes.point_count())
        .map(|pt| {
            let row = PointRow { flutter_speed_m_s: finite(flutter[pt]), lco_onset_min_m_s: finite(onset[pt]) };
            (axes.cells(pt), row)
        })
        .collect();
    Ok(Some(rows))
}

fn read_density(
    store: &Arc<Store>,
    dir: &Path,
    speeds: &[f64],
    axes: &crate::sweep::axes::Axes,
) -> Result<Option<Vec<Row<SpeedAt, DensityRow>>>> {
    if !exists(dir, "density") {
        return Ok(None);
    }
    let array = open_array(store, dir, "density")?;
    let bound = |key: &str| {
        array
            .attributes()
            .get(key)
            .and_then(Value::as_f64)
            .ok_or_else(|| read_error(dir, format!("array density has no {key}")))
    };
    let bins = *array.shape().last().unwrap_or(&0);
    let d = crate::engine::DensitySpec {
        rows: 0,
        beta_bins: u32::try_from(bins).map_err(|e| read_error(dir, format!("array density: {e}")))?,
        beta_lo_rad: bound("beta_lo_rad")?,
        beta_hi_rad: bound("beta_hi_rad")?,
    };
    let counts: Vec<u32> = read(store, dir, "density")?;
    let np = axes.point_count();
    let bins = bins as usize;
    Ok(Some(tables::density_rows(speeds, axes, &d, |pt, s, b| counts[(s * np + pt) * bins + b])))
}
