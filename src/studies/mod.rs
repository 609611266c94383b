//! The studies the commands run over the engines and the model: the RK4 step's accuracy
//! against Dormand-Prince (`accuracy`), the engines' speed (`bench`, measuring and then
//! reporting), and the paper's results recomputed, one function per figure (`reproduce`).

pub mod accuracy;
pub mod bench;
pub mod reproduce;
