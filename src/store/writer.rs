//! The store's writer: the arrays and coordinates made up front, each group's chunks as
//! the run streams them, and at the end the per-point arrays, the density, the root
//! attributes and the consolidated metadata, then the manifest (`integrity`).

use std::path::Path;
use std::sync::Arc;

use serde_json::{json, Map, Value};
use zarrs::array::{data_type, Array, ArrayBuilder, DataType, FillValue};
use zarrs::group::GroupBuilder;

use super::fields::*;
use super::integrity;
use super::reader::open_store;
use super::tables;
use crate::analysis::{Class, TrajectorySummary};
use crate::config::AxisValue;
use crate::error::{Error, Result};
use crate::sweep::axes::SAMPLE_DIM;
use crate::sweep::groups::Group;
use crate::sweep::layout::{self, chunk_shape, INSTANCES_PER_CHUNK};
use crate::sweep::{SweepPlan, SweepRun};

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
        let attributes = json!({"units": crate::sweep::axes::unit_of(name), "long_name": long_name});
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
        let attributes = json!({"units": crate::sweep::axes::unit_of(&k.key), "long_name": format!("the sampled model key {}", k.key)});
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
