//! A temperature field checked against its wing: `Heating`. The field's panel
//! temperatures are bounded in closed form (or read from its table), and the bounds are
//! checked where the config is: inside the modulus table, at or above 0 K, and with an
//! expansion `1 + alpha (T - T_ref)` in `GROWTH_RANGE`. So the heated model built from a
//! `Heating` cannot fail (`model::thermal::heat`).

use std::path::Path;

use super::{show, FieldName, ThermalConfig, WingConfig};
use crate::error::{Error, Result};

/// Young's modulus versus temperature, interpolated linearly, never extrapolated.
#[derive(Debug, Clone, PartialEq)]
pub struct ModulusTable {
    rows: Vec<[f64; 2]>,
}

impl ModulusTable {
    pub fn new(rows: &[[f64; 2]]) -> Self {
        ModulusTable { rows: rows.to_vec() }
    }

    /// E(T) in GPa; an error outside the table.
    pub fn modulus_gpa(&self, temperature_k: f64) -> Result<f64> {
        let (lo, hi) = (self.rows[0][0], self.rows[self.rows.len() - 1][0]);
        if !(temperature_k >= lo && temperature_k <= hi) {
            return Err(Error::invalid(
                "material.modulus_table_k_gpa",
                format!("{temperature_k:.2} K lies outside the modulus table [{lo}, {hi}] K (no extrapolation)"),
            ));
        }
        Ok(self.at(temperature_k))
    }

    /// E(T) in GPa of a temperature checked to lie in the table (a rounding beyond its
    /// ends reads the end row).
    pub fn at(&self, temperature_k: f64) -> f64 {
        let k = self.rows.partition_point(|r| r[0] <= temperature_k).clamp(1, self.rows.len() - 1);
        let ([t0, e0], [t1, e1]) = (self.rows[k - 1], self.rows[k]);
        let t = temperature_k.clamp(self.rows[0][0], self.rows[self.rows.len() - 1][0]);
        e0 + (e1 - e0) * (t - t0) / (t1 - t0)
    }

    /// The largest modulus in the table, GPa.
    fn max_gpa(&self) -> f64 {
        self.rows.iter().map(|r| r[1]).fold(0.0, f64::max)
    }
}

/// How a field sets each panel's temperature, with the values its name needs resolved.
#[derive(Debug, Clone, PartialEq)]
pub enum FieldLaw {
    /// `T_ref + rise_k` everywhere (none, hot1, hot2, uniform).
    Uniform { rise_k: f64 },
    /// `T_ref + scale (dT_b + dT_s <exp(-x / (decay c))>)` (spike1: 1, spike2: 0.5).
    Spike { scale: f64 },
    /// `(1 - weight) from + weight to`, panel by panel.
    Blend { from: Box<FieldLaw>, to: Box<FieldLaw>, weight: f64 },
    /// Panel temperatures read from `table_csv`, row-major like the panels.
    Table(Vec<f64>),
}

impl FieldLaw {
    /// The lowest and highest panel temperature the law can give, K.
    pub fn bounds_k(&self, t: &ThermalConfig) -> (f64, f64) {
        let t_ref = t.reference_temperature_k;
        match self {
            FieldLaw::Uniform { rise_k } => (t_ref + rise_k, t_ref + rise_k),
            FieldLaw::Spike { scale } => {
                let at = |mean: f64| t_ref + scale * (t.spike_base_rise_k + t.spike_peak_rise_k * mean);
                (at(0.0), at(1.0))
            }
            FieldLaw::Blend { from, to, weight } => {
                let ((a0, a1), (b0, b1)) = (from.bounds_k(t), to.bounds_k(t));
                ((1.0 - weight) * a0 + weight * b0, (1.0 - weight) * a1 + weight * b1)
            }
            FieldLaw::Table(values) => {
                values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)))
            }
        }
    }
}

/// A field checked against a wing (`WingSpec::heating_with`).
#[derive(Debug, Clone, PartialEq)]
pub struct Heating {
    pub field: FieldName,
    pub law: FieldLaw,
}

/// `1 + alpha (T - T_ref)` lies in this range: a panel at most halves or doubles.
pub const GROWTH_RANGE: (f64, f64) = (0.5, 2.0);
/// The table's largest modulus is at most this many times the modulus at `T_ref`.
pub const MODULUS_RATIO_MAX: f64 = 1e12;

impl WingConfig {
    /// `field` on this config, its temperatures checked against the material.
    pub(super) fn heating(&self, field: FieldName) -> Result<Heating> {
        let law = self.field_law(field)?;
        let (t, m) = (&self.thermal, &self.material);
        let (lo, hi) = law.bounds_k(t);
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0) {
            return Err(Error::invalid(
                "thermal",
                format!(
                    "field \"{}\" reaches {} K, not a finite temperature at or above 0 K",
                    field.as_str(),
                    show(lo)
                ),
            ));
        }
        let table = ModulusTable::new(&m.modulus_table_k_gpa);
        let e_ref =
            table.modulus_gpa(t.reference_temperature_k).map_err(|e| e.rekey("thermal.reference_temperature_k"))?;
        if e_ref <= 0.0 || table.max_gpa() > MODULUS_RATIO_MAX * e_ref {
            return Err(Error::invalid(
                "material.modulus_table_k_gpa",
                format!("the modulus at the reference temperature ({} GPa) must be positive and at least 1e-12 of the table's largest", show(e_ref)),
            ));
        }
        for temperature_k in [lo, hi] {
            table.modulus_gpa(temperature_k)?;
            let growth = 1.0 + m.expansion_per_k * (temperature_k - t.reference_temperature_k);
            let (g0, g1) = GROWTH_RANGE;
            if !(g0..=g1).contains(&growth) {
                return Err(Error::invalid(
                    "material.expansion_per_k",
                    format!(
                        "at {} K a panel grows by {} (1 + alpha (T - T_ref)), outside [{g0}, {g1}]",
                        show(temperature_k),
                        show(growth)
                    ),
                ));
            }
        }
        Ok(Heating { field, law })
    }

    /// The law of `field`, with the keys its name needs.
    fn field_law(&self, field: FieldName) -> Result<FieldLaw> {
        let t = &self.thermal;
        Ok(match field {
            FieldName::None => FieldLaw::Uniform { rise_k: 0.0 },
            FieldName::Hot1 => FieldLaw::Uniform { rise_k: t.hot_rise_k },
            FieldName::Hot2 => FieldLaw::Uniform { rise_k: 0.5 * t.hot_rise_k },
            FieldName::Spike1 => FieldLaw::Spike { scale: 1.0 },
            FieldName::Spike2 => FieldLaw::Spike { scale: 0.5 },
            FieldName::Uniform => FieldLaw::Uniform {
                rise_k: t
                    .uniform_rise_k
                    .ok_or_else(|| Error::invalid("thermal.uniform_rise_k", "required by field = \"uniform\""))?,
            },
            FieldName::Blend => {
                let b =
                    t.blend.as_ref().ok_or_else(|| Error::invalid("thermal.blend", "required by field = \"blend\""))?;
                for (key, f) in [("thermal.blend.from", b.from), ("thermal.blend.to", b.to)] {
                    if matches!(f, FieldName::Blend | FieldName::Table) {
                        return Err(Error::invalid(
                            key,
                            format!("a blend of \"{}\" is not supported; use a built-in field or uniform", f.as_str()),
                        ));
                    }
                }
                let (from, to) = (self.field_law(b.from)?, self.field_law(b.to)?);
                FieldLaw::Blend { from: Box::new(from), to: Box::new(to), weight: b.weight }
            }
            FieldName::Table => {
                let path = t
                    .table_csv
                    .as_ref()
                    .ok_or_else(|| Error::invalid("thermal.table_csv", "required by field = \"table\""))?;
                let path = match self.base_dir.as_deref() {
                    Some(d) if path.is_relative() => d.join(path),
                    _ => path.clone(),
                };
                FieldLaw::Table(read_table(&path, self.plate.spanwise_panels, self.plate.chordwise_panels)?)
            }
        })
    }
}

/// The most bytes a panel-temperature table may have: generous room per value plus 1 MiB of
/// comments. The read is bounded, so a device such as /dev/zero cannot be read forever.
pub fn table_byte_limit(n_span: usize, n_chord: usize) -> u64 {
    (n_span * n_chord) as u64 * 64 + (1 << 20)
}

/// The N_s x N_c panel temperatures of a `table_csv`, checked value by value.
fn read_table(path: &Path, n_span: usize, n_chord: usize) -> Result<Vec<f64>> {
    use std::io::Read;
    let key = "thermal.table_csv";
    let limit = table_byte_limit(n_span, n_chord);
    let file =
        std::fs::File::open(path).map_err(|e| Error::invalid(key, format!("cannot read {}: {e}", path.display())))?;
    let mut text = Vec::new();
    file.take(limit + 1)
        .read_to_end(&mut text)
        .map_err(|e| Error::invalid(key, format!("cannot read {}: {e}", path.display())))?;
    if text.len() as u64 > limit {
        return Err(Error::invalid(
            key,
            format!(
                "{} is longer than {limit} bytes, more than a table of {n_span} x {n_chord} temperatures takes",
                path.display()
            ),
        ));
    }
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_slice());
    let mut values = Vec::with_capacity(n_span * n_chord);
    let mut rows = 0;
    for (i, rec) in rdr.records().enumerate() {
        let rec = rec.map_err(|e| Error::invalid(key, format!("{}: {e}", path.display())))?;
        if rec.len() != n_chord {
            return Err(Error::invalid(
                key,
                format!("{}: row {} has {} values, expected N_c = {n_chord}", path.display(), i + 1, rec.len()),
            ));
        }
        for (j, f) in rec.iter().enumerate() {
            let v: f64 = f.parse().map_err(|_| {
                Error::invalid(
                    key,
                    format!("{}: row {}, column {}: {f:?} is not a number", path.display(), i + 1, j + 1),
                )
            })?;
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    key,
                    format!(
                        "{}: row {}, column {}: {v} K is not a temperature at or above 0 K",
                        path.display(),
                        i + 1,
                        j + 1
                    ),
                ));
            }
            values.push(v);
        }
        rows += 1;
    }
    if rows != n_span {
        return Err(Error::invalid(key, format!("{}: {rows} rows, expected N_s = {n_span}", path.display())));
    }
    Ok(values)
}
