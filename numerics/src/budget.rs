//! The memory budget that allocations sized by configuration are checked against before they are made,
//! so that an absurd setting (a 10⁶ m range window, 10⁹ laps) is an error naming its field instead of an
//! out-of-memory abort.
//!
//! The budget is `ECHOSLAM_MAX_MEMORY` (bytes; suffixes k, M, G, T for powers of 1024) when set, else half
//! of the machine's memory (`MemTotal` of /proc/meminfo), else 8 GiB.

/// The budget, bytes.
pub fn limit_bytes() -> u64 {
    if let Some(limit) = std::env::var("ECHOSLAM_MAX_MEMORY").ok().and_then(|v| parse_bytes(&v)) {
        return limit;
    }
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|text| {
            let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
            let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kib * 1024 / 2)
        })
        .unwrap_or(8 << 30)
}

/// `123`, `4k`, `16M`, `2G`, `1T` (powers of 1024; an optional trailing `B` or `iB`).
pub fn parse_bytes(text: &str) -> Option<u64> {
    let t = text.trim().trim_end_matches("iB").trim_end_matches('B');
    let (number, shift) = match t.chars().last()? {
        'k' | 'K' => (&t[..t.len() - 1], 10),
        'M' => (&t[..t.len() - 1], 20),
        'G' => (&t[..t.len() - 1], 30),
        'T' => (&t[..t.len() - 1], 40),
        _ => (t, 0),
    };
    let value: f64 = number.trim().parse().ok()?;
    (value.is_finite() && value >= 0.0).then(|| (value * (1u64 << shift) as f64) as u64)
}

/// Human-readable bytes: `3.2 GiB`.
pub fn format_bytes(bytes: f64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut value = bytes;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < units.len() {
        value /= 1024.0;
        unit += 1;
    }
    format!("{value:.1} {}", units[unit])
}

/// `Err(message)` when `bytes` (what `what` would take) exceeds the budget; the caller adds the field.
pub fn check(what: &str, bytes: f64) -> Result<(), String> {
    let limit = limit_bytes();
    if bytes.is_finite() && bytes <= limit as f64 {
        Ok(())
    } else {
        Err(format!(
            "{what} would take {} (memory budget {}; set ECHOSLAM_MAX_MEMORY to change it)",
            format_bytes(bytes),
            format_bytes(limit as f64)
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_in_powers_of_1024() {
        assert_eq!(parse_bytes("123"), Some(123));
        assert_eq!(parse_bytes("4k"), Some(4096));
        assert_eq!(parse_bytes("16M"), Some(16 << 20));
        assert_eq!(parse_bytes("2GiB"), Some(2 << 30));
        assert_eq!(parse_bytes("1.5G"), Some(3 << 29));
        assert_eq!(parse_bytes("lots"), None);
        assert_eq!(parse_bytes("-1"), None);
        assert_eq!(format_bytes(3.5 * (1u64 << 30) as f64), "3.5 GiB");
    }

    #[test]
    fn the_budget_refuses_what_exceeds_it() {
        assert!(check("a small buffer", 1024.0).is_ok());
        let err = check("a range window", 1e30).expect_err("too large");
        assert!(err.starts_with("a range window would take") && err.contains("ECHOSLAM_MAX_MEMORY"), "{err}");
        assert!(check("NaN", f64::NAN).is_err());
    }
}
