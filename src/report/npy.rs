//! NumPy `.npy` (format 1.0, little-endian float32) and 32-bit float WAV writers, atomic like every output.

use anyhow::{bail, Result};
use std::path::Path;

/// Writes a 1-D float32 array that `numpy.load` reads.
pub fn write_f32(path: &Path, values: &[f32]) -> Result<()> {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({},), }}", values.len());
    // Magic (6) + version (2) + header length (2) + header, padded with spaces to a multiple of 64, '\n' last.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + 4 * values.len());
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    crate::output::write_atomic(path, &bytes)
}

/// Writes a mono 32-bit IEEE-float WAV file at `fs_hz` (sample values as given, e.g. pascals).
pub fn write_wav_f32(path: &Path, values: &[f32], fs_hz: f64) -> Result<()> {
    if !(fs_hz.is_finite() && fs_hz >= 1.0 && fs_hz <= u32::MAX as f64) {
        bail!("{}: sample rate {fs_hz} Hz cannot be stored in a WAV file", path.display());
    }
    let fs = fs_hz.round() as u32;
    let data_len = 4 * values.len() as u32;
    let mut b = Vec::with_capacity(44 + data_len as usize);
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&(36 + data_len).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&3u16.to_le_bytes()); // IEEE float
    b.extend_from_slice(&1u16.to_le_bytes()); // mono
    b.extend_from_slice(&fs.to_le_bytes());
    b.extend_from_slice(&(fs * 4).to_le_bytes());
    b.extend_from_slice(&4u16.to_le_bytes());
    b.extend_from_slice(&32u16.to_le_bytes());
    b.extend_from_slice(b"data");
    b.extend_from_slice(&data_len.to_le_bytes());
    for v in values {
        b.extend_from_slice(&v.to_le_bytes());
    }
    crate::output::write_atomic(path, &b)
}

#[cfg(test)]
mod tests {
    #[test]
    fn npy_header_is_aligned_and_data_follows_little_endian() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.npy");
        super::write_f32(&path, &[1.0, -2.5, 3.25]).unwrap();
        let b = std::fs::read(&path).unwrap();
        assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
        let header_len = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0, "numpy requires 64-byte alignment");
        let header = std::str::from_utf8(&b[10..10 + header_len]).unwrap();
        assert!(header.contains("'descr': '<f4'") && header.contains("'shape': (3,)") && header.ends_with('\n'));
        let data: Vec<f32> = b[10 + header_len..].chunks(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        assert_eq!(data, vec![1.0, -2.5, 3.25]);
    }

    #[test]
    fn wav_header_describes_float_mono_at_the_sample_rate() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.wav");
        super::write_wav_f32(&path, &[0.5; 10], 500_000.0).unwrap();
        let b = std::fs::read(&path).unwrap();
        assert_eq!(&b[..4], b"RIFF");
        assert_eq!(u16::from_le_bytes([b[20], b[21]]), 3, "IEEE float");
        assert_eq!(u32::from_le_bytes([b[24], b[25], b[26], b[27]]), 500_000);
        assert_eq!(b.len(), 44 + 40);
        assert!(super::write_wav_f32(&path, &[0.0], f64::NAN).is_err());
    }
}
