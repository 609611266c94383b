//! The model of a config: the cold model (`Model::cold`), heated by its `thermal.field`
//! (`thermal::heat`) unless that is `none`.

use super::Model;
use crate::config::{FieldName, WingSpec};
use crate::error::Result;

impl Model {
    /// Assembles the model of a checked config, heated by `thermal.field` unless that is
    /// `none`.
    pub fn from_config(config: &WingSpec) -> Result<Self> {
        let cold = Self::cold(config);
        if config.thermal.field == FieldName::None {
            return Ok(cold);
        }
        Self::heated(config, &cold, config.thermal.field)
    }

    /// The model heated by `field` (the cold model's springs scaled, its inertia
    /// recomputed from the expanded panels).
    pub fn heated(config: &WingSpec, cold: &Model, field: FieldName) -> Result<Self> {
        let h = super::thermal::heat(config, cold, field)?;
        let mut model = Self::assemble(config, h.expanded_grid, h.inertia, h.stiffness);
        model.thermal_field = field;
        Ok(model)
    }
}
