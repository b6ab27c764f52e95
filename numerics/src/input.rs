//! Reading a user's input file with a bound. A path may name a device or a pipe that never ends (a
//! mesh `part.obj` linked to /dev/zero read for ever); a regular file is refused when it is larger than
//! the memory budget, and anything else (a pipe from process substitution, a device) is read up to
//! [`STREAM_LIMIT_BYTES`].

use std::io::{self, Read};
use std::path::Path;

use crate::budget;

/// The dotted path of field `name` under `prefix` (`"sensors[0]"`, `"fs_hz"` → `"sensors[0].fs_hz"`; an
/// empty prefix gives `name`), as config errors name the bad field.
pub fn field_path(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

/// The most bytes read from an input that is not a regular file, 256 MiB.
pub const STREAM_LIMIT_BYTES: u64 = 256 << 20;

/// The whole file, or an error saying why it is not read.
pub fn read(path: &Path) -> io::Result<Vec<u8>> {
    let meta = std::fs::metadata(path)?;
    if meta.is_dir() {
        return Err(io::Error::new(io::ErrorKind::InvalidInput, "a folder, not a file"));
    }
    let budget = budget::limit_bytes();
    let limit = if meta.is_file() { budget } else { STREAM_LIMIT_BYTES.min(budget) };
    if meta.len() > limit {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "{} long, more than the memory budget {} (set ECHOSLAM_MAX_MEMORY to change it)",
                budget::format_bytes(meta.len() as f64),
                budget::format_bytes(limit as f64)
            ),
        ));
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path)?.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("more than {} without an end: not a regular file (a device or a pipe)", budget::format_bytes(limit as f64)),
        ));
    }
    Ok(bytes)
}

/// [`read`] as UTF-8 text.
pub fn read_to_string(path: &Path) -> io::Result<String> {
    String::from_utf8(read(path)?).map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "stream did not contain valid UTF-8"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_path_joins_prefix_and_name_with_a_dot() {
        assert_eq!(field_path("sensors[0].paths", "max_order"), "sensors[0].paths.max_order");
        assert_eq!(field_path("", "fs_hz"), "fs_hz");
    }

    #[test]
    fn a_device_that_never_ends_is_an_error_not_a_hang() {
        let zero = Path::new("/dev/zero");
        if !zero.exists() {
            eprintln!("SKIPPED: no /dev/zero on this machine");
            return;
        }
        let err = read(zero).unwrap_err().to_string();
        assert!(err.contains("not a regular file"), "{err}");
    }

    #[test]
    fn files_are_read_whole_and_folders_refused() {
        let dir = std::env::temp_dir().join(format!("echoslam-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("a.toml");
        std::fs::write(&file, "x = 1\n").unwrap();
        assert_eq!(read_to_string(&file).unwrap(), "x = 1\n");
        assert!(read(&dir).unwrap_err().to_string().contains("a folder"));
        std::fs::write(&file, [0xff, 0xfe]).unwrap();
        assert!(read_to_string(&file).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
