//! The linear flutter speed over a blend of two temperature fields,
//! `(1 - weight) from + weight to` at evenly spaced weights: the one scan that
//! `thermal-scan` and the paper's Fig 8 both run.

use super::{scan, Crossing, ScanRange};
use crate::config::{BlendConfig, FieldName, WingConfig, WingSpec};
use crate::error::Result;
use crate::model::Model;

/// One blend weight and the first flutter crossing of its heated model, if any.
#[derive(Debug, Clone)]
pub struct BlendPoint {
    pub weight: f64,
    pub flutter: Option<Crossing>,
}

/// `steps` weights from 0 to 1 (at least two) of the blend `from -> to` of `base`'s
/// model, heated from `cold` (the cold model of `base`), each checked as a config and
/// scanned over `range`.
pub fn blend_scan(
    base: &WingConfig,
    cold: &Model,
    (from, to): (FieldName, FieldName),
    steps: usize,
    range: ScanRange,
) -> Result<Vec<BlendPoint>> {
    let mut points = Vec::with_capacity(steps);
    for k in 0..steps {
        let weight = k as f64 / (steps - 1).max(1) as f64;
        let mut config = base.clone();
        config.thermal.field = FieldName::Blend;
        config.thermal.blend = Some(BlendConfig { from, to, weight });
        config.thermal.table_csv = None;
        let spec = WingSpec::new(config)?;
        let hot = Model::heated(&spec, cold, &spec.heating_with(FieldName::Blend)?);
        points.push(BlendPoint { weight, flutter: scan(&hot, range)?.first_flutter().cloned() });
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linear::DEFAULT_SCAN;

    #[test]
    fn the_blend_s_ends_are_its_two_fields() {
        let base = WingConfig::default();
        let cold = Model::cold(&base.spec().unwrap());
        let points = blend_scan(&base, &cold, (FieldName::Hot2, FieldName::Hot1), 3, DEFAULT_SCAN).unwrap();
        assert_eq!(points.iter().map(|p| p.weight).collect::<Vec<_>>(), [0.0, 0.5, 1.0]);
        for (field, point) in [(FieldName::Hot2, &points[0]), (FieldName::Hot1, &points[2])] {
            let spec = base.spec().unwrap();
            let alone = scan(&Model::heated(&spec, &cold, &spec.heating_with(field).unwrap()), DEFAULT_SCAN).unwrap();
            let u = alone.first_flutter().map(|c| c.speed_m_s);
            assert_eq!(point.flutter.as_ref().map(|c| c.speed_m_s), u, "{field:?}");
        }
        let speed = |p: &BlendPoint| p.flutter.as_ref().unwrap().speed_m_s;
        // More heat lowers the flutter speed, so the half blend lies between the ends.
        assert!(speed(&points[0]) >= speed(&points[1]) && speed(&points[1]) >= speed(&points[2]));
    }

    #[test]
    fn a_blend_of_an_unblendable_field_is_refused() {
        let base = WingConfig::default();
        let cold = Model::cold(&base.spec().unwrap());
        let err = blend_scan(&base, &cold, (FieldName::Blend, FieldName::Hot1), 2, DEFAULT_SCAN).unwrap_err();
        assert!(err.to_string().contains("blend"), "{err}");
    }
}
