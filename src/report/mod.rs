//! What a sweep shows: its figures (`figures`) and, for a sampled design, its study
//! statistics (`study`: rank correlations and Sobol indices of the onset and the flutter
//! speed).

pub mod figures;
pub mod study;
