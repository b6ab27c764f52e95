//! Report outputs: PNG plots, NumPy/WAV files, spectrograms, and the Markdown report.

pub mod markdown;
pub mod npy;
pub mod plots;
pub mod spectrogram;

pub use markdown::write_run_report;
