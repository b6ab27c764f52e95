//! One module per subcommand.

pub mod bench;
pub mod bench_long;
pub mod config;
pub mod convert;
pub mod drift;
pub mod drift_sweep;
pub mod echo;
pub mod robots;
pub mod run;
pub mod simulate;
pub mod slam;
pub mod sweep;
pub mod validate;
pub mod worlds;
