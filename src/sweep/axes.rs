//! The further dimensions of a sweep, after airspeed and beta0: `[[sweep.axes]]` (and the
//! older `sweep.parameter`) resolved into typed axes, their grid points in C order (the
//! first axis the slowest), and each point's model config and initial state.
//!
//! An axis names a model key by its dotted path in the config (`hinge.delta_rad`,
//! `springs.flap.frequency_hz`, `thermal.field`) or an initial-state component
//! (`initial_state.theta_rad`). A model key's value is set in the config's own TOML tree
//! and read back through the same typed config and validation as a config file, so every
//! numeric or enum key the config has can be an axis, and a value it would refuse in a
//! file is refused here with the axis and the value named.

use serde::Deserialize;

use crate::config::{AxisConfig, AxisValue, Spacing, SweepConfig, WingConfig, WingSpec};
use crate::error::{Error, Result};

/// The config sections whose keys an axis may vary.
pub const MODEL_SECTIONS: [&str; 9] =
    ["geometry", "plate", "springs", "damping", "flow", "aero", "hinge", "thermal", "material"];

/// The initial-state components an axis may vary, with their index in the state
/// [gamma, theta, beta, gamma_dot, theta_dot, beta_dot]. beta is the second dimension.
pub const INITIAL_STATE_KEYS: [(&str, usize); 5] = [
    ("initial_state.gamma_rad", 0),
    ("initial_state.theta_rad", 1),
    ("initial_state.gamma_dot_rad_s", 3),
    ("initial_state.theta_dot_rad_s", 4),
    ("initial_state.beta_dot_rad_s", 5),
];

/// Most values one axis may have (the grid's size is checked against the budget besides).
pub const MAX_AXIS_VALUES: usize = 1 << 20;

/// What an axis changes.
#[derive(Debug, Clone, PartialEq)]
enum Target {
    Model,
    /// This component of the initial state.
    Initial(usize),
    /// The `sample` dimension of a sampled design: sample i sets each key to its i-th value.
    Sample(Vec<SampledKey>),
}

/// One key of a sampled design, with every sample's value.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledKey {
    pub key: String,
    /// The initial-state component it sets, or None for a model key.
    initial: Option<usize>,
    pub values: Vec<f64>,
}

/// The sampled dimension's name.
pub const SAMPLE_DIM: &str = "sample";

/// One further dimension of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The dotted key it varies; also its dimension's name in the results.
    pub key: String,
    pub values: Vec<AxisValue>,
    target: Target,
}

/// The further dimensions of a sweep (none: one point).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Axes {
    pub axes: Vec<Axis>,
}

fn axis_error(k: usize, reason: impl Into<String>) -> Error {
    Error::invalid(format!("sweep.axes[{k}]"), reason)
}

/// `count` values from `from` to `to`, evenly or evenly in the logarithm.
fn spaced(k: usize, from: f64, to: f64, count: usize, spacing: Spacing) -> Result<Vec<f64>> {
    if !(from.is_finite() && to.is_finite()) {
        return Err(axis_error(k, format!("from = {from} and to = {to} must be finite numbers")));
    }
    if count == 0 || count > MAX_AXIS_VALUES {
        return Err(axis_error(k, format!("count = {count} must lie in 1..={MAX_AXIS_VALUES}")));
    }
    if count > 1 && from == to {
        return Err(axis_error(k, format!("{count} values over an empty range (from = to = {from}); use count = 1")));
    }
    let t = |i: usize| if count == 1 { 0.0 } else { i as f64 / (count - 1) as f64 };
    // Rounded to 12 significant digits, so 5e-5 is 5e-5 and not 5.0000000000000004e-5.
    let round = |v: f64| format!("{v:.11e}").parse::<f64>().unwrap_or(v);
    match spacing {
        Spacing::Linear => Ok((0..count).map(|i| round(from + (to - from) * t(i))).collect()),
        Spacing::Log if from > 0.0 && to > 0.0 => {
            let (a, b) = (from.ln(), to.ln());
            Ok((0..count).map(|i| round((a + (b - a) * t(i)).exp())).collect())
        }
        Spacing::Log => Err(axis_error(k, format!("spacing = \"log\" needs from and to above 0, not {from} and {to}"))),
    }
}

impl Axis {
    /// One `[[sweep.axes]]` entry (the `k`-th), checked: a known key, one form of values.
    fn resolve(k: usize, a: &AxisConfig) -> Result<Axis> {
        let target = target_of(k, &a.key)?;
        let values = match (&a.values, a.from, a.to, a.count) {
            (Some(v), None, None, None) if a.spacing.is_none() => v.clone(),
            (None, Some(from), Some(to), Some(count)) => {
                spaced(k, from, to, count, a.spacing.unwrap_or_default())?.into_iter().map(AxisValue::Number).collect()
            }
            _ => {
                return Err(axis_error(
                    k,
                    format!("`{}`: give either values = [...] or from, to and count (with an optional spacing)", a.key),
                ))
            }
        };
        if values.is_empty() || values.len() > MAX_AXIS_VALUES {
            return Err(axis_error(
                k,
                format!("`{}` has {} values; it needs 1..={MAX_AXIS_VALUES}", a.key, values.len()),
            ));
        }
        for v in &values {
            match (v, &target) {
                (AxisValue::Number(x), _) if !x.is_finite() => {
                    return Err(axis_error(k, format!("`{}` = {x} is not a finite number", a.key)))
                }
                (AxisValue::Text(t), Target::Initial(_)) => {
                    return Err(axis_error(k, format!("`{}` = \"{t}\": an initial state is a number", a.key)))
                }
                _ => {}
            }
        }
        if let Some(i) = (1..values.len()).find(|&i| values[..i].contains(&values[i])) {
            return Err(axis_error(k, format!("`{}` lists {} twice", a.key, values[i])));
        }
        Ok(Axis { key: a.key.clone(), values, target })
    }
}

/// What a key names, or why it cannot be an axis.
fn target_of(k: usize, key: &str) -> Result<Target> {
    if let Some(&(_, i)) = INITIAL_STATE_KEYS.iter().find(|(name, _)| *name == key) {
        return Ok(Target::Initial(i));
    }
    if key == "initial_state.beta_rad" {
        return Err(axis_error(
            k,
            "beta is the second dimension already: set it with sweep.beta0_from_deg, _to_deg, _count",
        ));
    }
    let section = key.split('.').next().unwrap_or_default();
    if key.starts_with("sweep.") || key.starts_with("initial_state.") {
        let names: Vec<&str> = INITIAL_STATE_KEYS.iter().map(|(n, _)| *n).collect();
        return Err(axis_error(
            k,
            format!("`{key}` cannot be an axis: the [sweep] keys set the run, not the model; the initial state's axes are {}", names.join(", ")),
        ));
    }
    if !MODEL_SECTIONS.contains(&section) || key.split('.').count() < 2 || key.split('.').any(str::is_empty) {
        return Err(axis_error(
            k,
            format!(
                "`{key}` is not a model key: write a dotted key of the sections {}, or initial_state.*",
                MODEL_SECTIONS.join(", ")
            ),
        ));
    }
    Ok(Target::Model)
}

/// Sets one dotted key of the config's TOML tree and reads the config back.
fn set_key(config: &WingConfig, key: &str, value: &AxisValue) -> std::result::Result<WingConfig, String> {
    let mut root = toml::Value::try_from(config).map_err(|e| e.to_string())?;
    let parts: Vec<&str> = key.split('.').collect();
    let (last, path) = parts.split_last().ok_or("an empty key")?;
    let mut table = root.as_table_mut().ok_or("the config is not a table")?;
    for (depth, part) in path.iter().enumerate() {
        let here = parts[..=depth].join(".");
        table = match table.get_mut(*part) {
            Some(toml::Value::Table(t)) => t,
            Some(_) => return Err(format!("`{here}` is a value, not a table")),
            None => return Err(format!("`{here}` is not set in this config, so it has no keys to vary")),
        };
    }
    let existing = table.get(*last);
    if matches!(existing, Some(toml::Value::Table(_) | toml::Value::Array(_))) {
        return Err(format!("`{key}` is a table or a list; an axis varies one number or name"));
    }
    let new = match (value, existing) {
        (AxisValue::Number(v), Some(toml::Value::Integer(_))) if v.fract() == 0.0 && v.abs() < 9e15 => {
            toml::Value::Integer(*v as i64)
        }
        (AxisValue::Number(v), _) => toml::Value::Float(*v),
        (AxisValue::Text(t), _) => toml::Value::String(t.clone()),
        (AxisValue::Index(i), _) => toml::Value::Integer(i64::try_from(*i).map_err(|e| e.to_string())?),
    };
    table.insert(last.to_string(), new);
    let mut c = WingConfig::deserialize(root).map_err(|e| e.message().trim().to_string())?;
    c.base_dir = config.base_dir.clone();
    Ok(c)
}

/// A config made invalid by a value: the reason in the words of the config's check.
fn validated(c: WingConfig) -> std::result::Result<WingSpec, String> {
    WingSpec::new(c).map_err(|e| match e {
        Error::Invalid { key, reason } => format!("`{key}` {reason}"),
        e => e.to_string(),
    })
}

impl Axes {
    /// The axes of `[sweep]`: `axes`, or the older `parameter` as one axis; never both.
    pub fn resolve(s: &SweepConfig) -> Result<Axes> {
        let legacy = s.parameter.as_ref().map(|p| AxisConfig {
            key: p.name.as_str().to_string(),
            values: Some(p.values.iter().map(|&v| AxisValue::Number(v)).collect()),
            from: None,
            to: None,
            count: None,
            spacing: None,
        });
        if legacy.is_some() && !s.axes.is_empty() {
            return Err(Error::invalid(
                "sweep.parameter",
                "give the axes as [[sweep.axes]] only: move it to [[sweep.axes]] key = \"<name>\", values = [...]",
            ));
        }
        let configs: Vec<AxisConfig> = legacy.into_iter().chain(s.axes.iter().cloned()).collect();
        let mut axes = Vec::with_capacity(configs.len());
        for (k, a) in configs.iter().enumerate() {
            let axis = Axis::resolve(k, a)?;
            if let Some(j) = axes.iter().position(|b: &Axis| b.key == axis.key) {
                return Err(axis_error(k, format!("`{}` is already axis {j}", axis.key)));
            }
            axes.push(axis);
        }
        if let Some(c) = &s.sample {
            axes.push(sample_axis(c, &axes)?);
        }
        Ok(Axes { axes })
    }

    /// The sampled design's keys and values, when the sweep has one.
    pub fn sampled(&self) -> Option<&[SampledKey]> {
        self.axes.iter().find_map(|a| match &a.target {
            Target::Sample(keys) => Some(keys.as_slice()),
            _ => None,
        })
    }

    /// Point `point`'s sample of the design (its index along `sample`), when there is one.
    pub fn sample_index(&self, point: usize) -> Option<usize> {
        let k = self.axes.iter().position(|a| matches!(a.target, Target::Sample(_)))?;
        Some(self.coords(point)[k])
    }

    /// Sampled key `key`'s value at point `point`, when the sweep has a design.
    pub fn sampled_value(&self, key: &SampledKey, point: usize) -> f64 {
        self.sample_index(point).map_or(f64::NAN, |i| key.values[i])
    }

    /// The table columns of the axes: each axis's key, and after `sample` each sampled key.
    pub fn column_keys(&self) -> Vec<&str> {
        let mut out = Vec::new();
        for a in &self.axes {
            out.push(a.key.as_str());
            if let Target::Sample(keys) = &a.target {
                out.extend(keys.iter().map(|k| k.key.as_str()));
            }
        }
        out
    }

    /// Point `point`'s table cells, in `column_keys`' order.
    pub fn cells(&self, point: usize) -> Vec<AxisValue> {
        let mut out = Vec::new();
        for (a, i) in self.axes.iter().zip(self.coords(point)) {
            out.push(a.values[i].clone());
            if let Target::Sample(keys) = &a.target {
                out.extend(keys.iter().map(|k| AxisValue::Number(k.values[i])));
            }
        }
        out
    }

    /// Axes read back from a store, the sampled keys (if any) with the `sample` axis.
    pub fn from_store(axes: Vec<(String, Vec<AxisValue>)>, sampled: Vec<(String, Vec<f64>)>) -> Axes {
        let keys: Vec<SampledKey> =
            sampled.into_iter().map(|(key, values)| SampledKey { key, initial: None, values }).collect();
        let mut out = Axes::from_values(axes);
        if let Some(a) = out.axes.iter_mut().find(|a| a.key == SAMPLE_DIM) {
            a.target = Target::Sample(keys);
        }
        out
    }

    /// Axes read back from a store: each key with its values (what they change is not
    /// needed to index the grid).
    pub fn from_values(axes: Vec<(String, Vec<AxisValue>)>) -> Axes {
        Axes { axes: axes.into_iter().map(|(key, values)| Axis { key, values, target: Target::Model }).collect() }
    }

    /// Grid points over the axes (their counts' product; 1 without axes).
    pub fn point_count(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product()
    }

    /// The grid points as a float, for size checks before anything is allocated.
    pub fn point_count_f64(&self) -> f64 {
        self.axes.iter().map(|a| a.values.len() as f64).product()
    }

    /// Point `point`'s index along each axis (C order: the last axis the fastest).
    pub fn coords(&self, point: usize) -> Vec<usize> {
        let mut rest = point;
        let mut out = vec![0; self.axes.len()];
        for (slot, a) in out.iter_mut().zip(&self.axes).rev() {
            *slot = rest % a.values.len();
            rest /= a.values.len();
        }
        out
    }

    /// Point `point`'s value on each axis.
    pub fn values(&self, point: usize) -> Vec<&AxisValue> {
        self.coords(point).into_iter().zip(&self.axes).map(|(i, a)| &a.values[i]).collect()
    }

    /// "hinge.delta_rad = 0.0001, thermal.field = "hot"" (empty without axes).
    pub fn label(&self, point: usize) -> String {
        let values = self.values(point);
        self.axes.iter().zip(values).map(|(a, v)| format!("{} = {v}", a.key)).collect::<Vec<_>>().join(", ")
    }

    /// The keys, in axis order.
    pub fn keys(&self) -> Vec<&str> {
        self.axes.iter().map(|a| a.key.as_str()).collect()
    }

    /// Point `point`'s config (validated) and initial state (`base` with its axes' components).
    pub fn apply(&self, config: &WingConfig, base: [f64; 6], point: usize) -> Result<(WingSpec, [f64; 6])> {
        let mut c = config.clone();
        let mut x0 = base;
        let values = self.values(point);
        for (k, (a, v)) in self.axes.iter().zip(&values).enumerate() {
            match (&a.target, v) {
                (Target::Initial(i), AxisValue::Number(x)) => x0[*i] = *x,
                (Target::Initial(_), AxisValue::Text(_) | AxisValue::Index(_)) => {
                    unreachable!("refused by Axis::resolve, never read from a config")
                }
                (Target::Model, _) => {
                    c = set_key(&c, &a.key, v).map_err(|why| axis_error(k, format!("{} = {v}: {why}", a.key)))?
                }
                (Target::Sample(keys), _) => c = apply_sample(c, &mut x0, keys, self.coords(point)[k])?,
            }
        }
        let c = validated(c).map_err(|why| {
            let at = if self.axes.len() == 1 { String::new() } else { format!(" at {}", self.label(point)) };
            let k = self.blamed(&why).unwrap_or(0);
            if let Target::Sample(keys) = &self.axes[k].target {
                let i = self.coords(point)[k];
                let drawn: Vec<String> = keys.iter().map(|s| format!("{} = {}", s.key, s.values[i])).collect();
                return Error::invalid("sweep.sample", format!("sample {i} ({}){at} makes {why}", drawn.join(", ")));
            }
            axis_error(k, format!("{} = {}{at} makes {why}", self.axes[k].key, values[k]))
        })?;
        Ok((c, x0))
    }

    /// Each axis's values alone (the others at the config's own values): the error of a bad
    /// value names its axis, before any combination is tried.
    pub fn check_each(&self, config: &WingConfig) -> Result<()> {
        for (k, a) in self.axes.iter().enumerate() {
            if a.target != Target::Model {
                // A sample's values are checked with its point (`apply`).
                continue;
            }
            for v in &a.values {
                let why = set_key(config, &a.key, v).and_then(validated).err();
                if let Some(why) = why {
                    return Err(axis_error(k, format!("{} = {v}: {why}", a.key)));
                }
            }
        }
        Ok(())
    }

    /// The axis a validation message names by its key (or one of its sampled keys), if one does.
    fn blamed(&self, why: &str) -> Option<usize> {
        let named = |key: &str| why.contains(&format!("`{key}`"));
        self.axes.iter().position(|a| match &a.target {
            Target::Sample(keys) => keys.iter().any(|k| named(&k.key)),
            _ => named(&a.key),
        })
    }
}

/// The `sample` axis of a `[sweep.sample]` design, its keys checked as axes' keys are.
fn sample_axis(c: &crate::config::SampleConfig, axes: &[Axis]) -> Result<Axis> {
    let design = super::sample::design(c)?;
    let mut keys = Vec::with_capacity(design.keys.len());
    for (k, key) in design.keys.iter().enumerate() {
        let name = format!("sweep.sample.ranges.\"{key}\"");
        let target = target_of(k, key).map_err(|e| match e {
            Error::Invalid { reason, .. } => Error::invalid(&name, reason),
            e => e,
        })?;
        if axes.iter().any(|a| a.key == *key) {
            return Err(Error::invalid(&name, format!("`{key}` is an axis too; vary it one way")));
        }
        let initial = match target {
            Target::Initial(i) => Some(i),
            _ => None,
        };
        keys.push(SampledKey { key: key.clone(), initial, values: design.rows.iter().map(|r| r[k]).collect() });
    }
    let values = (0..design.rows.len() as u64).map(AxisValue::Index).collect();
    Ok(Axis { key: SAMPLE_DIM.to_string(), values, target: Target::Sample(keys) })
}

/// Sample `i`'s values set into the config and the initial state.
fn apply_sample(mut c: WingConfig, x0: &mut [f64; 6], keys: &[SampledKey], i: usize) -> Result<WingConfig> {
    for k in keys {
        let v = k.values[i];
        match k.initial {
            Some(component) => x0[component] = v,
            None => {
                c = set_key(&c, &k.key, &AxisValue::Number(v)).map_err(|why| {
                    Error::invalid(
                        format!("sweep.sample.ranges.\"{}\"", k.key),
                        format!("sample {i}, {} = {v}: {why}", k.key),
                    )
                })?
            }
        }
    }
    Ok(c)
}

/// The unit of a key, from its name's suffix (the config's convention), "1" for none.
pub fn unit_of(key: &str) -> &'static str {
    const SUFFIXES: [(&str, &str); 12] = [
        ("_n_m_rad3", "N m/rad^3"),
        ("_n_m_s_rad", "N m s/rad"),
        ("_n_m_rad", "N m/rad"),
        ("_rad_s", "rad/s"),
        ("_kg_m3", "kg/m^3"),
        ("_m_s", "m/s"),
        ("_gpa", "GPa"),
        ("_hz", "Hz"),
        ("_rad", "rad"),
        ("_k", "K"),
        ("_m", "m"),
        ("_s", "s"),
    ];
    SUFFIXES.iter().find(|(s, _)| key.ends_with(s)).map_or("1", |(_, u)| u)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(key: &str, values: Vec<AxisValue>) -> AxisConfig {
        AxisConfig { key: key.into(), values: Some(values), from: None, to: None, count: None, spacing: None }
    }

    fn num(v: &[f64]) -> Vec<AxisValue> {
        v.iter().map(|&x| AxisValue::Number(x)).collect()
    }

    #[test]
    fn points_run_in_c_order_and_spaced_axes_hit_their_ends() {
        let s = SweepConfig {
            axes: vec![
                axis("hinge.delta_rad", num(&[1e-4, 2e-4])),
                AxisConfig {
                    key: "springs.stiffness_scale".into(),
                    values: None,
                    from: Some(0.5),
                    to: Some(2.0),
                    count: Some(3),
                    spacing: Some(Spacing::Log),
                },
            ],
            ..Default::default()
        };
        let a = Axes::resolve(&s).unwrap();
        assert_eq!(a.point_count(), 6);
        assert_eq!(a.coords(4), vec![1, 1]);
        assert_eq!(a.values(5)[0], &AxisValue::Number(2e-4));
        // Log spacing, rounded to 12 digits: the ends exactly, the middle 1.
        assert_eq!(a.axes[1].values, num(&[0.5, 1.0, 2.0]));
        assert_eq!(Axes::default().point_count(), 1);
        assert_eq!(Axes::default().label(0), "");
    }

    #[test]
    fn a_model_key_and_an_enum_key_and_an_initial_state_reach_the_point_s_config() {
        let c = WingConfig::embedded_sweep_default();
        let mut s = c.sweep.clone();
        s.axes = vec![
            axis("thermal.field", vec![AxisValue::Text("none".into()), AxisValue::Text("hot1".into())]),
            axis("plate.spanwise_panels", num(&[10.0])),
            axis("initial_state.theta_rad", num(&[0.01])),
        ];
        let a = Axes::resolve(&s).unwrap();
        let (p, x0) = a.apply(&c, c.sweep.initial_state, 1).unwrap();
        assert_eq!(p.thermal.field, crate::config::FieldName::Hot1);
        assert_eq!(p.plate.spanwise_panels, 10);
        assert_eq!(x0[1], 0.01);
        assert_eq!(a.label(1), "thermal.field = \"hot1\", plate.spanwise_panels = 10, initial_state.theta_rad = 0.01");
    }

    #[test]
    fn bad_axes_are_refused_in_one_line_naming_the_axis_the_value_and_the_reason() {
        let c = WingConfig::embedded_sweep_default();
        let refused = |axes: Vec<AxisConfig>| {
            let mut s = c.sweep.clone();
            s.axes = axes;
            match Axes::resolve(&s) {
                Err(e) => e.to_string(),
                Ok(a) => a.check_each(&c).err().map(|e| e.to_string()).unwrap_or_default(),
            }
        };
        let e = refused(vec![axis("hinge.delta_rad", num(&[1e-4])), axis("hinge.delta_rad", num(&[-1.0]))]);
        assert!(e.contains("sweep.axes[1]") && e.contains("already axis 0"), "{e}");
        let e = refused(vec![axis("springs.stiffness_scale", num(&[1.0])), axis("hinge.delta_rad", num(&[-1.0]))]);
        assert!(e.contains("sweep.axes[1]") && e.contains("hinge.delta_rad = -1") && e.contains("positive"), "{e}");
        let e = refused(vec![axis("hinge.delta", num(&[1.0]))]);
        assert!(e.contains("hinge.delta = 1") && e.contains("unknown field"), "{e}");
        let e = refused(vec![axis("sweep.dt_s", num(&[1.0]))]);
        assert!(e.contains("cannot be an axis"), "{e}");
        let e = refused(vec![axis("thermal.field", vec![AxisValue::Text("warm".into())])]);
        assert!(e.contains("thermal.field = \"warm\"") && e.contains("unknown variant"), "{e}");
        let e = refused(vec![axis("initial_state.beta_rad", num(&[0.0]))]);
        assert!(e.contains("second dimension"), "{e}");
        let e = refused(vec![axis("thermal.blend.weight", num(&[0.5]))]);
        assert!(e.contains("not set in this config"), "{e}");
        let e = refused(vec![AxisConfig { count: Some(3), ..axis("hinge.delta_rad", num(&[1.0])) }]);
        assert!(e.contains("either values") && e.lines().count() == 1, "{e}");
    }

    #[test]
    fn units_come_from_the_key_s_suffix() {
        assert_eq!(unit_of("hinge.delta_rad"), "rad");
        assert_eq!(unit_of("springs.flap.frequency_hz"), "Hz");
        assert_eq!(unit_of("hinge.cubic_stiffness_n_m_rad3"), "N m/rad^3");
        assert_eq!(unit_of("initial_state.theta_dot_rad_s"), "rad/s");
        assert_eq!(unit_of("springs.stiffness_scale"), "1");
    }
}
