//! The store's fields and grid: each f64 field's array, long name and units, the class
//! flags, and the grid's dimensions and chunks (shared by `writer` and `reader`).

use std::path::Path;

use serde_json::{json, Value};

use super::tables::InstanceRow;
use crate::analysis::{Class, TrajectorySummary};
use crate::error::Error;
use crate::sweep::layout;
use crate::sweep::SweepPlan;

/// The store's folder name inside a result folder.
pub const STORE_NAME: &str = "results.zarr";

/// gzip's level: 5 of 9 (level 9 took twice the time for a few per cent).
pub(crate) const GZIP_LEVEL: u32 = 5;

/// The store's version of its own layout, in the root attributes.
pub const LAYOUT_VERSION: u32 = 3;

/// Every write whole or absent (`atomic`).
pub type Store = super::atomic::AtomicStore;

/// The codec options of every write: each chunk is written, fill-valued ones too, so a
/// missing chunk is damage that readers refuse (`integrity`), never one that Zarr reads as
/// fill values.
pub(crate) fn every_chunk() -> zarrs::array::CodecOptions {
    zarrs::array::CodecOptions::default().with_store_empty_chunks(true)
}

pub(crate) fn store_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output { path: path.to_path_buf(), reason: e.to_string() }
}

/// One f64 field of `instances.csv`: its array's name, long name and units, how the run
/// gives it, and where a read-back row takes it. NaN stands for an empty cell.
pub(crate) struct F64Field {
    pub(crate) name: &'static str,
    pub(crate) long_name: &'static str,
    pub(crate) units: &'static str,
    pub(crate) get: fn(&TrajectorySummary, f64) -> Option<f64>,
    pub(crate) set: fn(&mut InstanceRow, Option<f64>),
}

pub(crate) fn finite(v: f64) -> Option<f64> {
    Some(v).filter(|v| v.is_finite())
}

pub(crate) const F64_FIELDS: [F64Field; 8] = [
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

pub(crate) const LYAPUNOV_FIELDS: [F64Field; 2] = [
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

pub(crate) const DIVERGED_FIELD: F64Field = F64Field {
    name: "diverged_at_s",
    long_name: "time the motion passed the divergence bound",
    units: "s",
    get: |s, _| s.diverged_at_s,
    set: |r, v| r.diverged_at_s = v,
};

/// The grid's dimensions: names, sizes and chunks.
pub(crate) struct Grid {
    pub(crate) names: Vec<String>,
    pub(crate) shape: Vec<u64>,
    pub(crate) chunks: Vec<u64>,
}

impl Grid {
    pub(crate) fn of(p: &SweepPlan) -> Self {
        let mut names = vec!["speed_m_s".to_string(), "beta0_rad".to_string()];
        names.extend(p.axes.axes.iter().map(|a| a.key.clone()));
        let shape = p.store_shape();
        let chunks = p.chunk_shape();
        Grid { names, shape, chunks }
    }

    /// Its chunks, in the store's order.
    pub(crate) fn chunk_list(&self) -> Vec<layout::Chunk> {
        layout::chunks(&self.shape, &self.chunks)
    }

    /// The further axes' dimensions: their names and sizes (after airspeed and beta0).
    pub(crate) fn axes(&self) -> (&[String], &[u64]) {
        (&self.names[2..], &self.shape[2..])
    }

    /// The grid with a trailing dimension `name` of `n`, chunked whole.
    pub(crate) fn with_trailing(&self, name: &str, n: u64) -> (Vec<String>, Vec<u64>, Vec<u64>) {
        let mut names = self.names.clone();
        names.push(name.to_string());
        let (mut shape, mut chunks) = (self.shape.clone(), self.chunks.clone());
        shape.push(n);
        chunks.push(n);
        (names, shape, chunks)
    }
}

pub(crate) fn class_attributes() -> Value {
    let names: Vec<&str> = Class::ALL.iter().map(|c| c.as_str()).collect();
    json!({
        "long_name": "response class",
        "flag_values": (0..names.len() as u8).collect::<Vec<_>>(),
        "flag_meanings": names.join(" "),
    })
}

/// The f64 fields a store has: the Lyapunov pair only when it was measured.
pub(crate) fn f64_fields(lyapunov: bool) -> Vec<&'static F64Field> {
    let mut out: Vec<&F64Field> = F64_FIELDS.iter().collect();
    if lyapunov {
        out.extend(LYAPUNOV_FIELDS.iter());
    }
    out.push(&DIVERGED_FIELD);
    out
}
