//! Report outputs: PNG plots, NumPy/WAV files, spectrograms, and the Markdown report.

pub mod npy;
pub mod plots;
pub mod spectrogram;
