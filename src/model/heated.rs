//! The model of a config: the cold model (`Model::cold`), heated by its `thermal.field`
//! (`thermal::heat`) unless that is `none`.

use super::Model;
use crate::config::{Heating, WingSpec};

impl Model {
    /// Assembles the model of a checked config, heated by `thermal.field` unless that is
    /// `none`.
    pub fn from_config(config: &WingSpec) -> Self {
        let cold = Self::cold(config);
        match config.heating() {
            None => cold,
            Some(h) => Self::heated(config, &cold, h),
        }
    }

    /// The model heated by a checked field (`WingSpec::heating_with`): the cold model's
    /// springs scaled, its inertia recomputed from the expanded panels.
    pub fn heated(config: &WingSpec, cold: &Model, heating: &Heating) -> Self {
        let h = super::thermal::heat(config, cold, heating);
        let mut model = Self::assemble(config, h.expanded_grid, h.inertia, h.stiffness);
        model.thermal_field = heating.field;
        model
    }
}
