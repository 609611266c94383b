//! The sweep's primary result: a Zarr v3 store (`results.zarr`) that xarray opens.
//!
//! Every per-instance field is an array over the grid's dimensions, named after what they
//! sweep: `speed_m_s`, `beta0_rad`, then each further axis by its config key
//! (`hinge.delta_rad`). Each dimension has a coordinate array of the same name with
//! `units` and `long_name`. The kept Poincare points add a trailing `poincare` dimension,
//! NaN-padded; the density is its own array over airspeed, the further axes and its beta
//! bins. The class and the periodicity are small integers with CF-style `flag_values` and
//! `flag_meanings`. The root group's attributes hold the resolved config (TOML) and its
//! SHA-256, the version, the device, the step and the durations. Every file is written by
//! rename (`atomic_store`), so a reader never meets a torn one.
//!
//! Arrays are chunked along the grid's dimensions (`sweep.chunk_instances` instances a
//! chunk, the trailing dimensions whole) and gzip-compressed (a pure-Rust codec that
//! zarr-python reads without plugins). The root's `zarr.json` also carries the arrays'
//! metadata consolidated inline, as zarr-python writes it, so `xarray.open_zarr` needs no
//! listing of the store.
//!
//! Every chunk is checksummed and written, and the store's last write is its manifest
//! (`integrity`); the readers here read chunks through `integrity`, which refuses a
//! missing or corrupt one.
//!
//! `read_tables` reads a store back into the rows of `tables`, for `wingsweep export`.

use std::path::Path;
use std::sync::Arc;

use serde_json::{json, Map, Value};
use zarrs::array::{data_type, Array, ArrayBuilder, DataType, FillValue};
use zarrs::group::GroupBuilder;

use super::axes::SAMPLE_DIM;
use super::integrity::{self, read_error};
use super::layout::{self, chunk_shape};
use super::stream::Group;
use super::tables::{self, At, BifurcationRow, DensityRow, InstanceRow, SpeedAt};
use super::verify::EngineSide;
use super::{SweepPlan, SweepRun};
use crate::analysis::{Class, TrajectorySummary};
use crate::config::AxisValue;
use crate::error::{Error, Result};

/// The store's folder name inside a result folder.
pub const STORE_NAME: &str = "results.zarr";

/// Instances a chunk holds by default (`sweep.chunk_instances`; its trailing dimensions whole): 0.5 MB of one f64 field,
/// 8 MB of the Poincare points at 16 per instance, before compression.
pub const INSTANCES_PER_CHUNK: u64 = 1 << 16;

/// gzip's level: 5 of 9 (level 9 took twice the time for a few per cent).
const GZIP_LEVEL: u32 = 5;

/// The store's version of its own layout, in the root attributes.
pub const LAYOUT_VERSION: u32 = 3;

/// Every write whole or absent (`atomic_store`).
pub type Store = super::atomic_store::AtomicStore;

/// The codec options of every write: each chunk is written, fill-valued ones too, so a
/// missing chunk is damage that readers refuse (`integrity`), never one that Zarr reads as
/// fill values.
fn every_chunk() -> zarrs::array::CodecOptions {
    zarrs::array::CodecOptions::default().with_store_empty_chunks(true)
}

fn store_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output { path: path.to_path_buf(), reason: e.to_string() }
}

/// One f64 field of `instances.csv`: its array's name, long name and units, how the run
/// gives it, and where a read-back row takes it. NaN stands for an empty cell.
struct F64Field {
    name: &'static str,
    long_name: &'static str,
    units: &'static str,
    get: fn(&TrajectorySummary, f64) -> Option<f64>,
    set: fn(&mut InstanceRow, Option<f64>),
}

fn finite(v: f64) -> Option<f64> {
    Some(v).filter(|v| v.is_finite())
}

const F64_FIELDS: [F64Field; 8] = [
    F64Field {
        name: "duration_s",
        long_name: "simulated time at the end of the last record window",
        units: "s",
        get: |_, d| Some(d),
        set: |r, v| r.duration_s = v.unwrap_or(f64::NAN),
    },
    F64Field {
        name: "beta_min_rad",
        long_name: "least control rotation beta over the record window",
        units: "rad",
        get: |s, _| finite(s.q_min_rad[2]),
        set: |r, v| r.beta_min_rad = v,
    },
    F64Field {
        name: "beta_max_rad",
        long_name: "greatest control rotation beta over the record window",
        units: "rad",
        get: |s, _| finite(s.q_max_rad[2]),
        set: |r, v| r.beta_max_rad = v,
    },
    F64Field {
        name: "beta_rms_rad",
        long_name: "RMS of the control rotation beta over the record window",
        units: "rad",
        get: |s, _| finite(s.q_rms_rad[2]),
        set: |r, v| r.beta_rms_rad = v,
    },
    F64Field {
        name: "fundamental_hz",
        long_name: "fundamental frequency of beta",
        units: "Hz",
        get: |s, _| s.fundamental_hz,
        set: |r, v| r.fundamental_hz = v,
    },
    F64Field {
        name: "envelope_growth_per_s",
        long_name: "envelope growth rate sigma of beta",
        units: "1/s",
        get: |s, _| s.envelope.per_s,
        set: |r, v| r.envelope_growth_per_s = v,
    },
    F64Field {
        name: "envelope_growth_stderr_per_s",
        long_name: "standard error of the envelope growth rate",
        units: "1/s",
        get: |s, _| s.envelope.stderr_per_s,
        set: |r, v| r.envelope_growth_stderr_per_s = v,
    },
    // Not a CSV column: the amplitude map draws it, so a sharded sweep's finalize reads it
    // back (`Cells::from_store`).
    F64Field {
        name: "beta_late_amplitude_rad",
        long_name: "amplitude of beta over the late half of the record window",
        units: "rad",
        get: |s, _| Some(s.beta_late_amplitude_rad),
        set: |_, _| {},
    },
];

const LYAPUNOV_FIELDS: [F64Field; 2] = [
    F64Field {
        name: "lyapunov_per_s",
        long_name: "largest Lyapunov exponent lambda",
        units: "1/s",
        get: |s, _| s.lyapunov.and_then(|l| l.per_s),
        set: |r, v| r.lyapunov_per_s = v,
    },
    F64Field {
        name: "lyapunov_stderr_per_s",
        long_name: "standard error of the largest Lyapunov exponent",
        units: "1/s",
        get: |s, _| s.lyapunov.and_then(|l| l.stderr_per_s),
        set: |r, v| r.lyapunov_stderr_per_s = v,
    },
];

const DIVERGED_FIELD: F64Field = F64Field {
    name: "diverged_at_s",
    long_name: "time the motion passed the divergence bound",
    units: "s",
    get: |s, _| s.diverged_at_s,
    set: |r, v| r.diverged_at_s = v,
};

/// The grid's dimensions: names, sizes and chunks.
struct Grid {
    names: Vec<String>,
    shape: Vec<u64>,
    chunks: Vec<u64>,
}

impl Grid {
    fn of(p: &SweepPlan) -> Self {
        let mut names = vec!["speed_m_s".to_string(), "beta0_rad".to_string()];
        names.extend(p.axes.axes.iter().map(|a| a.key.clone()));
        let shape = p.store_shape();
        let chunks = chunk_shape(&shape, p.config.sweep.chunk_instances);
        Grid { names, shape, chunks }
    }

    /// Its chunks, in the store's order.
    fn chunk_list(&self) -> Vec<layout::Chunk> {
        layout::chunks(&self.shape, &self.chunks)
    }

    /// The further axes' dimensions: their names and sizes (after airspeed and beta0).
    fn axes(&self) -> (&[String], &[u64]) {
        (&self.names[2..], &self.shape[2..])
    }

    /// The grid with a trailing dimension `name` of `n`, chunked whole.
    fn with_trailing(&self, name: &str, n: u64) -> (Vec<String>, Vec<u64>, Vec<u64>) {
        let mut names = self.names.clone();
        names.push(name.to_string());
        let (mut shape, mut chunks) = (self.shape.clone(), self.chunks.clone());
        shape.push(n);
        chunks.push(n);
        (names, shape, chunks)
    }
}

/// The chunks of `plan`'s store, in its order (the units a sweep streams: `stream`).
pub fn chunks(plan: &SweepPlan) -> Vec<layout::Chunk> {
    Grid::of(plan).chunk_list()
}

/// Writes arrays into one store.
struct Writer {
    store: Arc<Store>,
    path: std::path::PathBuf,
    /// Each array's metadata, for the root's consolidated copy.
    written: Map<String, Value>,
    /// The sampled keys, named (CF's `coordinates`) on every array over `sample`.
    coordinates: Option<String>,
    /// Whether arrays are written, or only opened (a store that a sharded sweep's first
    /// shard made: `StoreWriter::open`).
    writes: bool,
}

/// What one array is: its dimensions, chunks, type, fill and attributes.
struct Spec<'a> {
    name: &'a str,
    dims: &'a [String],
    shape: &'a [u64],
    chunks: &'a [u64],
    data_type: DataType,
    fill: FillValue,
    attributes: Value,
}

impl Writer {
    fn array(&mut self, s: Spec<'_>) -> Result<Array<Store>> {
        let gzip = zarrs::array::codec::GzipCodec::new(GZIP_LEVEL).map_err(|e| store_error(&self.path, e))?;
        // Each chunk's CRC-32C after its compressed bytes: a reader refuses a chunk whose
        // bytes changed, even one that still decompresses (`integrity`).
        let crc = zarrs::array::codec::Crc32cCodec::new();
        let mut attributes = s.attributes.as_object().cloned().unwrap_or_default();
        if let Some(c) =
            self.coordinates.as_ref().filter(|_| s.dims.len() > 1 && s.dims.iter().any(|d| d == SAMPLE_DIM))
        {
            attributes.insert("coordinates".into(), json!(c));
        }
        let array = ArrayBuilder::new(s.shape.to_vec(), s.chunks.to_vec(), s.data_type, s.fill)
            .bytes_to_bytes_codecs(vec![Arc::new(gzip), Arc::new(crc)])
            // Chunk keys `c.0.1` in the array's folder: no folder per chunk index.
            .chunk_key_encoding_default_separator(zarrs::array::ChunkKeySeparator::Dot)
            .dimension_names(Some(s.dims.to_vec()))
            .attributes(attributes)
            .build(self.store.clone(), &format!("/{}", s.name))
            .map_err(|e| store_error(&self.path, format!("array {}: {e}", s.name)))?;
        if self.writes {
            array.store_metadata().map_err(|e| store_error(&self.path, format!("array {}: {e}", s.name)))?;
        }
        let meta = serde_json::to_value(array.metadata()).map_err(|e| store_error(&self.path, e))?;
        self.written.insert(s.name.to_string(), meta);
        Ok(array)
    }

    fn put<T: zarrs::array::Element>(&mut self, s: Spec<'_>, data: Vec<T>) -> Result<()> {
        let name = s.name.to_string();
        let array = self.array(s)?;
        if !self.writes {
            return Ok(());
        }
        array
            .store_array_subset_opt(&array.subset_all(), data, &every_chunk())
            .map_err(|e| store_error(&self.path, format!("array {name}: {e}")))
    }

    /// A one-dimensional array along the dimension `dim`.
    fn vector<T: zarrs::array::Element>(
        &mut self,
        name: &str,
        dim: &str,
        data: Vec<T>,
        (data_type, fill): (DataType, FillValue),
        attributes: Value,
    ) -> Result<()> {
        let (dims, n) = ([dim.to_string()], [data.len() as u64]);
        self.put(Spec { name, dims: &dims, shape: &n, chunks: &n, data_type, fill, attributes }, data)
    }

    /// A coordinate: a one-dimensional array named after its dimension.
    fn coordinate(&mut self, name: &str, values: &[AxisValue], long_name: &str) -> Result<()> {
        let attributes = json!({"units": super::axes::unit_of(name), "long_name": long_name});
        if values.iter().all(|v| matches!(v, AxisValue::Index(_))) {
            let data: Vec<u64> = values.iter().map(|v| if let AxisValue::Index(i) = v { *i } else { 0 }).collect();
            return self.vector(name, name, data, (data_type::uint64(), FillValue::from(0u64)), attributes);
        }
        if values.iter().all(|v| matches!(v, AxisValue::Number(_))) {
            let data: Vec<f64> =
                values.iter().map(|v| if let AxisValue::Number(x) = v { *x } else { f64::NAN }).collect();
            return self.vector(name, name, data, (data_type::float64(), FillValue::from(f64::NAN)), attributes);
        }
        let data: Vec<String> =
            values.iter().map(|v| if let AxisValue::Text(t) = v { t.clone() } else { v.to_string() }).collect();
        self.vector(name, name, data, (data_type::string(), FillValue::from("")), attributes)
    }
}

/// The per-instance arrays of a store being written, group by group (`stream`).
pub struct StoreWriter {
    w: Writer,
    grid: Grid,
    chunks: Vec<layout::Chunk>,
    class: Array<Store>,
    periodicity: Array<Store>,
    counts: Array<Store>,
    distinct: Array<Store>,
    fields: Vec<(&'static F64Field, Array<Store>)>,
    poincare_beta: Array<Store>,
    poincare_maximum: Array<Store>,
    capacity: usize,
    /// Time spent writing groups (s).
    busy_s: f64,
}

impl StoreWriter {
    /// Makes the store at the new folder `dir`: its coordinates, and every per-instance
    /// array's metadata (their chunks come with the groups).
    pub fn create(plan: &SweepPlan, dir: &Path) -> Result<Self> {
        Self::new(plan, dir, true)
    }

    /// The writer of a store that `create` made (a sharded sweep's: its shards and its
    /// `finalize`): it writes only chunks, and `finish`.
    pub fn open(plan: &SweepPlan, dir: &Path) -> Result<Self> {
        open_store(dir)?;
        Self::new(plan, dir, false)
    }

    fn new(plan: &SweepPlan, dir: &Path, writes: bool) -> Result<Self> {
        let _hold = crate::output::hold_staging();
        let store = Arc::new(Store::new(dir).map_err(|e| store_error(dir, e))?);
        let coordinates =
            plan.axes.sampled().map(|keys| keys.iter().map(|k| k.key.as_str()).collect::<Vec<_>>().join(" "));
        if writes {
            // A bare root group until `finish` gives it its attributes: a sharded sweep's
            // shards read their chunks back before that.
            GroupBuilder::new()
                .build(store.clone(), "/")
                .and_then(|g| g.store_metadata().map_err(Into::into))
                .map_err(|e| store_error(dir, e))?;
        }
        let mut w = Writer { store, path: dir.to_path_buf(), written: Map::new(), coordinates, writes };
        let grid = Grid::of(plan);
        write_coordinates(&mut w, plan)?;
        let spec = |name, data_type, fill, attributes| Spec {
            name,
            dims: &grid.names,
            shape: &grid.shape,
            chunks: &grid.chunks,
            data_type,
            fill,
            attributes,
        };
        let class = w.array(spec("class", data_type::uint8(), FillValue::from(255u8), class_attributes()))?;
        let names = tables::periodicity_names();
        let attrs = json!({
            "long_name": "what an LCO's Poincare set repeats",
            "flag_values": (0..names.len() as u8).collect::<Vec<_>>(),
            "flag_meanings": names.join(" "),
        });
        let periodicity = w.array(spec("periodicity", data_type::uint8(), FillValue::from(0u8), attrs))?;
        let attrs = json!({"long_name": "Poincare points seen in the record window", "units": "1"});
        let counts = w.array(spec("poincare_count", data_type::uint64(), FillValue::from(0u64), attrs))?;
        let attrs = json!({"long_name": "distinct Poincare values (maxima and minima)", "units": "1"});
        let distinct = w.array(spec("poincare_distinct", data_type::uint64(), FillValue::from(0u64), attrs))?;
        let mut fields = Vec::new();
        for f in f64_fields(plan.reducer.lyapunov.is_some()) {
            let attrs = json!({"long_name": f.long_name, "units": f.units});
            fields.push((f, w.array(spec(f.name, data_type::float64(), FillValue::from(f64::NAN), attrs))?));
        }
        let capacity = plan.reducer.poincare_capacity;
        let (poincare_beta, poincare_maximum) = poincare_arrays(&mut w, &grid, capacity)?;
        let chunks = grid.chunk_list();
        Ok(StoreWriter {
            w,
            grid,
            chunks,
            class,
            periodicity,
            counts,
            distinct,
            fields,
            poincare_beta,
            poincare_maximum,
            capacity,
            busy_s: 0.0,
        })
    }

    /// Writes a group's chunks (whole chunks: `layout::groups`).
    pub fn write_group(&mut self, g: &Group) -> Result<()> {
        let started = std::time::Instant::now();
        let first = self.chunks.partition_point(|c| c.positions.start < g.positions.start);
        for chunk in self.chunks[first..].iter().take_while(|c| c.positions.end <= g.positions.end) {
            let local = chunk.positions.start - g.positions.start..chunk.positions.end - g.positions.start;
            self.write_chunk(chunk, &g.summaries[local.clone()], &g.durations_s[local])?;
        }
        self.busy_s += started.elapsed().as_secs_f64();
        Ok(())
    }

    /// Time spent writing groups so far (s): beside the engine's, when they overlap.
    pub fn busy_s(&self) -> f64 {
        self.busy_s
    }

    fn write_chunk(&self, chunk: &layout::Chunk, s: &[TrajectorySummary], durations_s: &[f64]) -> Result<()> {
        let _hold = crate::output::hold_staging();
        let index = chunk.index(&self.grid.chunks);
        let code = |c: Class| Class::ALL.iter().position(|&k| k == c).unwrap_or(0) as u8;
        self.put(&self.class, &index, s.iter().map(|r| code(r.class)).collect(), 255u8, 1)?;
        let periodicity = s.iter().map(|r| tables::periodicity_code(r.periodicity)).collect();
        self.put(&self.periodicity, &index, periodicity, 0u8, 1)?;
        let counts: Vec<u64> = s.iter().map(|r| r.poincare_count).collect();
        self.put(&self.counts, &index, counts, 0u64, 1)?;
        self.put(&self.distinct, &index, s.iter().map(|r| r.poincare_distinct as u64).collect(), 0u64, 1)?;
        for (f, array) in &self.fields {
            let data: Vec<f64> = s.iter().zip(durations_s).map(|(r, &d)| (f.get)(r, d).unwrap_or(f64::NAN)).collect();
            self.put(array, &index, data, f64::NAN, 1)?;
        }
        let k = self.capacity;
        let mut beta = vec![f64::NAN; s.len() * k];
        let mut maximum = vec![0u8; s.len() * k];
        for (pos, r) in s.iter().enumerate() {
            for (j, q) in r.poincare.iter().take(k).enumerate() {
                beta[pos * k + j] = q.beta_rad;
                maximum[pos * k + j] = u8::from(q.maximum);
            }
        }
        let mut index = index;
        index.push(0);
        self.put(&self.poincare_beta, &index, beta, f64::NAN, k as u64)?;
        self.put(&self.poincare_maximum, &index, maximum, 0u8, k as u64)
    }

    /// Stores one chunk of `per` elements an instance. An edge chunk's region is the first
    /// part of the chunk in C order (only its cut dimension is short): the rest is fill.
    fn put<T: zarrs::array::Element + Clone>(
        &self,
        array: &Array<Store>,
        index: &[u64],
        mut data: Vec<T>,
        fill: T,
        per: u64,
    ) -> Result<()> {
        let full: u64 = self.grid.chunks.iter().product();
        data.resize((full * per) as usize, fill);
        array.store_chunk_opt(index, data, &every_chunk()).map_err(|e| self.error(array, e))
    }

    fn error(&self, array: &Array<Store>, e: impl std::fmt::Display) -> Error {
        store_error(&self.w.path, format!("array {}: {e}", array.path()))
    }

    /// Completes the store after the run: the density, the per-point arrays, the root
    /// group with `attributes`, and the consolidated metadata.
    pub fn finish(mut self, run: &SweepRun, attributes: Map<String, Value>) -> Result<()> {
        let _hold = crate::output::hold_staging();
        self.w.writes = true;
        write_density(&mut self.w, run, &self.grid)?;
        write_points(&mut self.w, run, &self.grid)?;
        let mut root = attributes;
        root.insert("wingsweep_store_layout".into(), json!(LAYOUT_VERSION));
        let dir = self.w.path.clone();
        GroupBuilder::new()
            .attributes(root)
            .build(self.w.store.clone(), "/")
            .and_then(|g| g.store_metadata().map_err(Into::into))
            .map_err(|e| store_error(&dir, e))?;
        consolidate(&dir, self.w.written)
    }
}

/// The kept Poincare points' arrays, over the grid and a trailing `poincare` dimension of
/// `capacity`, and that dimension's coordinate.
fn poincare_arrays(w: &mut Writer, grid: &Grid, capacity: usize) -> Result<(Array<Store>, Array<Store>)> {
    let slots: Vec<AxisValue> = (0..capacity as u64).map(AxisValue::Index).collect();
    w.coordinate("poincare", &slots, "kept Poincare point of the record window, oldest first")?;
    let (dims, shape, chunks) = grid.with_trailing("poincare", capacity as u64);
    let spec = |name, data_type, fill, attributes| Spec {
        name,
        dims: &dims,
        shape: &shape,
        chunks: &chunks,
        data_type,
        fill,
        attributes,
    };
    let attrs = json!({"long_name": "beta at the kept Poincare points (beta_dot = 0), oldest first, NaN-padded", "units": "rad"});
    let beta = w.array(spec("poincare_beta_rad", data_type::float64(), FillValue::from(f64::NAN), attrs))?;
    let attrs = json!({"long_name": "the Poincare point is a maximum of beta (1) or a minimum (0)", "flag_values": [0, 1], "flag_meanings": "minimum maximum"});
    let maximum = w.array(spec("poincare_maximum", data_type::uint8(), FillValue::from(0u8), attrs))?;
    Ok((beta, maximum))
}

/// Adds the arrays' metadata to the root's `zarr.json`, inline, as zarr-python consolidates,
/// and the manifest of every array's chunks (`integrity`): the store's last write, so a
/// store without a manifest is visibly incomplete.
fn consolidate(dir: &Path, arrays: Map<String, Value>) -> Result<()> {
    let path = dir.join("zarr.json");
    let text = std::fs::read(&path).map_err(|e| store_error(&path, e))?;
    let mut root: Value = serde_json::from_slice(&text).map_err(|e| store_error(&path, e))?;
    root["consolidated_metadata"] = json!({"kind": "inline", "must_understand": false, "metadata": arrays});
    root["attributes"][integrity::MANIFEST_KEY] = integrity::manifest(dir)?;
    let bytes = serde_json::to_vec_pretty(&root).map_err(|e| store_error(&path, e))?;
    std::fs::write(&path, bytes).map_err(|e| store_error(&path, e))
}

fn write_coordinates(w: &mut Writer, p: &SweepPlan) -> Result<()> {
    let num = |v: &[f64]| v.iter().map(|&x| AxisValue::Number(x)).collect::<Vec<_>>();
    w.coordinate("speed_m_s", &num(&p.speeds_m_s), "airspeed")?;
    w.coordinate("beta0_rad", &num(&p.beta0_rad), "initial control deflection beta0")?;
    for a in &p.axes.axes {
        let long_name =
            if a.key == SAMPLE_DIM { "sample of the design".to_string() } else { format!("the model key {}", a.key) };
        w.coordinate(&a.key, &a.values, &long_name)?;
    }
    for k in p.axes.sampled().unwrap_or_default() {
        let attributes =
            json!({"units": super::axes::unit_of(&k.key), "long_name": format!("the sampled model key {}", k.key)});
        let nan = (data_type::float64(), FillValue::from(f64::NAN));
        w.vector(&k.key, SAMPLE_DIM, k.values.clone(), nan, attributes)?;
    }
    Ok(())
}

/// Per point of the further axes: the flutter speed and the lowest LCO onset, and the
/// onset per beta0 (only with further axes).
fn write_points(w: &mut Writer, run: &SweepRun, g: &Grid) -> Result<()> {
    let p = &run.plan;
    if p.axes.axes.is_empty() {
        return Ok(());
    }
    let (dims, shape) = g.axes();
    let chunks = chunk_shape(shape, INSTANCES_PER_CHUNK);
    let nan = |v: &[Option<f64>]| v.iter().map(|x| x.unwrap_or(f64::NAN)).collect::<Vec<_>>();
    let spec = |name, long_name: &str| Spec {
        name,
        dims,
        shape,
        chunks: &chunks,
        data_type: data_type::float64(),
        fill: FillValue::from(f64::NAN),
        attributes: json!({"long_name": long_name, "units": "m/s"}),
    };
    w.put(spec("flutter_speed_m_s", "linear flutter speed (NaN: none in 400-4000 m/s)"), nan(&p.flutter_speeds_m_s))?;
    w.put(
        spec("lco_onset_min_m_s", "lowest airspeed of the grid with an LCO at any beta0"),
        nan(&run.lco_onset_min_m_s()),
    )?;
    let mut dims_b = vec!["beta0_rad".to_string()];
    dims_b.extend(dims.iter().cloned());
    let mut shape_b = vec![p.beta0_rad.len() as u64];
    shape_b.extend(shape);
    let chunks_b = chunk_shape(&shape_b, INSTANCES_PER_CHUNK);
    let (nb, np) = (p.beta0_rad.len(), p.axes.point_count());
    let ranges = run.lco_ranges();
    let onset: Vec<f64> = (0..nb * np).map(|k| ranges[(k % np) * nb + k / np].onset_m_s.unwrap_or(f64::NAN)).collect();
    let spec = Spec {
        name: "lco_onset_m_s",
        dims: &dims_b,
        shape: &shape_b,
        chunks: &chunks_b,
        data_type: data_type::float64(),
        fill: FillValue::from(f64::NAN),
        attributes: json!({"long_name": "lowest airspeed of the grid with an LCO at this beta0", "units": "m/s"}),
    };
    w.put(spec, onset)
}

fn class_attributes() -> Value {
    let names: Vec<&str> = Class::ALL.iter().map(|c| c.as_str()).collect();
    json!({
        "long_name": "response class",
        "flag_values": (0..names.len() as u8).collect::<Vec<_>>(),
        "flag_meanings": names.join(" "),
    })
}

/// The f64 fields the store at `dir` holds (layout 1 lacks `beta_late_amplitude_rad`).
fn stored_fields(dir: &Path) -> Vec<&'static F64Field> {
    f64_fields(exists(dir, "lyapunov_per_s")).into_iter().filter(|f| exists(dir, f.name)).collect()
}

/// The f64 fields a store has: the Lyapunov pair only when it was measured.
fn f64_fields(lyapunov: bool) -> Vec<&'static F64Field> {
    let mut out: Vec<&F64Field> = F64_FIELDS.iter().collect();
    if lyapunov {
        out.extend(LYAPUNOV_FIELDS.iter());
    }
    out.push(&DIVERGED_FIELD);
    out
}

fn write_density(w: &mut Writer, run: &SweepRun, g: &Grid) -> Result<()> {
    let p = &run.plan;
    let (Some(d), Some(counts)) = (p.density, &run.density) else { return Ok(()) };
    let bins = d.beta_bins as usize;
    let centres: Vec<AxisValue> = (0..bins).map(|b| AxisValue::Number(d.centre_rad(b))).collect();
    w.coordinate("density_beta_rad", &centres, "centre of a density bin of beta")?;
    let (axis_dims, axis_shape) = g.axes();
    let dims: Vec<String> = [&g.names[..1], axis_dims, &["density_beta_rad".to_string()]].concat();
    let shape: Vec<u64> = [&g.shape[..1], axis_shape, &[bins as u64]].concat();
    let (ns, np) = (p.speeds_m_s.len(), p.axes.point_count());
    let mut data = Vec::with_capacity(counts.len());
    for s in 0..ns {
        for pt in 0..np {
            let row = pt * ns + s;
            data.extend_from_slice(&counts[row * bins..(row + 1) * bins]);
        }
    }
    let chunks = chunk_shape(&shape, INSTANCES_PER_CHUNK * 16);
    let attrs = json!({
        "long_name": "Poincare points of all beta0 per beta bin",
        "units": "1",
        "beta_lo_rad": d.beta_lo_rad,
        "beta_hi_rad": d.beta_hi_rad,
    });
    let spec = Spec {
        name: "density",
        dims: &dims,
        shape: &shape,
        chunks: &chunks,
        data_type: data_type::uint32(),
        fill: FillValue::from(0u32),
        attributes: attrs,
    };
    w.put(spec, data)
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

/// Deletes the temporary files of writers killed mid-write (`atomic_store`); none may run.
pub fn remove_temporaries(dir: &Path) -> Result<usize> {
    super::atomic_store::remove_temporaries(dir).map_err(|cause| Error::Io {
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
pub fn classes_and_cells(dir: &Path, plan: &SweepPlan) -> Result<(Vec<Class>, super::figures::Cells)> {
    let store = open_store(dir)?;
    let grid = Grid::of(plan);
    let chunks = grid.chunk_list();
    let mut classes = vec![Class::Unsettled; plan.instance_count()];
    classes_of_chunks(dir, plan, &chunks, |i, c| classes[i] = c)?;
    let mut cells = super::figures::Cells::new(plan);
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
            cells.put_with(plan, i, || super::figures::Cell {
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
pub type PointRows = (Vec<AxisValue>, super::study::PointRow);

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
    axes: super::axes::Axes,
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
            axes: super::axes::Axes::from_store(axes, sampled),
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
fn read_points(store: &Arc<Store>, dir: &Path, axes: &super::axes::Axes) -> Result<Option<Vec<PointRows>>> {
    if axes.axes.is_empty() || !exists(dir, "flutter_speed_m_s") {
        return Ok(None);
    }
    let flutter: Vec<f64> = read(store, dir, "flutter_speed_m_s")?;
    let onset: Vec<f64> = read(store, dir, "lco_onset_min_m_s")?;
    let rows = (0..axes.point_count())
        .map(|pt| {
            let row =
                super::study::PointRow { flutter_speed_m_s: finite(flutter[pt]), lco_onset_min_m_s: finite(onset[pt]) };
            (axes.cells(pt), row)
        })
        .collect();
    Ok(Some(rows))
}

fn read_density(
    store: &Arc<Store>,
    dir: &Path,
    speeds: &[f64],
    axes: &super::axes::Axes,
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
