//! `WingSpec`: a wing config that passed every check. `WingSpec::new` is the only caller of
//! the checks (`WingConfig::validate`), and the model is built only from a `WingSpec`, so a
//! config is checked once where it is made or changed, and never again downstream.

use std::ops::Deref;

use super::{FieldName, Heating, WingConfig, WingLaws};
use crate::error::Result;

/// A checked wing config. It reads as its config (`Deref`) but cannot be changed in
/// place: a changed config is a new `WingConfig`, checked again by `WingSpec::new`. It
/// carries the typed laws the checks produced, so nothing downstream derives them again.
#[derive(Debug, Clone, PartialEq)]
pub struct WingSpec {
    config: WingConfig,
    laws: WingLaws,
    heating: Option<Heating>,
}

impl WingSpec {
    /// Checks every value of `config`; the error names the first offending key.
    pub fn new(config: WingConfig) -> Result<Self> {
        let laws = config.validate()?;
        let field = config.thermal.field;
        let heating = if field == FieldName::None { None } else { Some(config.heating(field)?) };
        Ok(WingSpec { config, laws, heating })
    }

    /// The typed hinge, damping, springs and Mach rule.
    pub fn laws(&self) -> &WingLaws {
        &self.laws
    }

    /// Its own `thermal.field`, checked (`None` when the field is `none`).
    pub fn heating(&self) -> Option<&Heating> {
        self.heating.as_ref()
    }

    /// Another field on this wing (`flutter --field`, a paper figure's fields), checked:
    /// its keys present, its temperatures inside the modulus table and its expansion in
    /// `GROWTH_RANGE`.
    pub fn heating_with(&self, field: FieldName) -> Result<Heating> {
        match &self.heating {
            Some(h) if h.field == field => Ok(h.clone()),
            _ => self.config.heating(field),
        }
    }

    /// The config, to change it (and check it again).
    pub fn into_config(self) -> WingConfig {
        self.config
    }
}

impl Deref for WingSpec {
    type Target = WingConfig;

    fn deref(&self) -> &WingConfig {
        &self.config
    }
}

impl WingConfig {
    /// This config checked (a copy of it).
    pub fn spec(&self) -> Result<WingSpec> {
        WingSpec::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spec_is_only_made_from_a_config_that_passes_its_checks() {
        let mut c = WingConfig::default();
        assert_eq!(*c.spec().unwrap(), c);
        c.geometry.chord_m = -1.0;
        let e = WingSpec::new(c.clone()).unwrap_err().to_string();
        assert!(e.contains("geometry.chord_m"), "{e}");
        assert!(c.spec().is_err());
    }
}
