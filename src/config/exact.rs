//! Fixed-length number arrays in the config, read as exactly N numbers. serde's own arrays
//! stop reading after N elements, so `initial_state = [0, 0, 0, 0, 0, 0, 7]` passed with its
//! seventh value dropped. Here any other length is an error that names the key and says
//! what the values mean.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer};

/// A list of numbers; an element of another type is an error that names the key.
fn numbers<'de, D: Deserializer<'de>>(d: D, key: &str) -> Result<Vec<f64>, D::Error> {
    Vec::<f64>::deserialize(d).map_err(|e| D::Error::custom(format!("`{key}`: {e}")))
}

fn exactly<E: serde::de::Error, const N: usize>(values: Vec<f64>, key: &str, meaning: &str) -> Result<[f64; N], E> {
    let len = values.len();
    values.try_into().map_err(|_| E::custom(format!("`{key}` has {len} values; it takes exactly {N}: {meaning}")))
}

/// `sweep.initial_state`.
pub fn initial_state<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 6], D::Error> {
    exactly(
        numbers(d, "sweep.initial_state")?,
        "sweep.initial_state",
        "[gamma, theta, beta, gamma_dot, theta_dot, beta_dot] in rad and rad/s",
    )
}

/// `damping.diagonal_n_m_s_rad`.
pub fn damping_diagonal<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[f64; 3]>, D::Error> {
    exactly(
        numbers(d, "damping.diagonal_n_m_s_rad")?,
        "damping.diagonal_n_m_s_rad",
        "flap, pitch and control, N m s/rad",
    )
    .map(Some)
}

/// `material.modulus_table_k_gpa`: rows of exactly two numbers.
pub fn modulus_rows<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 2]>, D::Error> {
    let key = "material.modulus_table_k_gpa";
    let rows = Vec::<Vec<f64>>::deserialize(d).map_err(|e| D::Error::custom(format!("`{key}`: {e}")))?;
    rows.into_iter()
        .enumerate()
        .map(|(k, row)| {
            let len = row.len();
            row.try_into().map_err(|_| {
                D::Error::custom(format!(
                    "`material.modulus_table_k_gpa` row {k} has {len} values; each row is [temperature K, modulus GPa]"
                ))
            })
        })
        .collect()
}
