//! Value parsers for every duration, rate and length on the command line:
//! a number that is not finite or out of range is refused by clap with an
//! error naming the flag, so no `Duration::from_secs_f64` ever sees it.

/// Longest accepted duration (s): about 115 days.
pub const MAX_SECONDS: f64 = 1e7;
/// Highest accepted rate (Hz).
pub const MAX_HZ: f64 = 1e4;
/// Longest accepted length (m).
pub const MAX_METRES: f64 = 1e4;

fn number(text: &str) -> Result<f64, String> {
    let v: f64 = text.trim().parse().map_err(|_| format!("`{text}` is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("`{text}` is not a finite number"))
    }
}

fn within(text: &str, lo: f64, hi: f64, unit: &str) -> Result<f64, String> {
    let v = number(text)?;
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} {unit} is outside {lo}..={hi} {unit}"))
    }
}

/// Most threads a flag may ask for.
pub const MAX_THREADS: usize = 256;

/// A thread count, 1..=[`MAX_THREADS`].
pub fn threads(text: &str) -> Result<usize, String> {
    let v: usize = text.trim().parse().map_err(|_| format!("`{text}` is not a whole number of threads"))?;
    if (1..=MAX_THREADS).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} threads is outside 1..={MAX_THREADS}"))
    }
}

/// A duration in seconds, 0 allowed (0 means "never" or "off" where the flag says so).
pub fn seconds(text: &str) -> Result<f64, String> {
    within(text, 0.0, MAX_SECONDS, "s")
}

/// A duration in seconds above 0.
pub fn positive_seconds(text: &str) -> Result<f64, String> {
    let v = seconds(text)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err("must be above 0 s".into())
    }
}

/// A rate in Hz above 0.
pub fn rate_hz(text: &str) -> Result<f64, String> {
    let v = within(text, 0.0, MAX_HZ, "Hz")?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err("must be above 0 Hz".into())
    }
}

/// A rate in Hz, 0 allowed (as fast as possible).
pub fn rate_or_zero_hz(text: &str) -> Result<f64, String> {
    within(text, 0.0, MAX_HZ, "Hz")
}

/// A length in metres, 0 allowed.
pub fn metres(text: &str) -> Result<f64, String> {
    within(text, 0.0, MAX_METRES, "m")
}

/// A floor area in m², from a room to a square kilometre and a bit.
pub fn area_m2(text: &str) -> Result<f64, String> {
    within(text, 32.0, 2e6, "m²")
}

/// A grid resolution in metres per cell.
pub fn resolution_m(text: &str) -> Result<f64, String> {
    let (lo, hi) = p2x_protocol::validate::RESOLUTION_RANGE_M;
    within(text, lo, hi, "m")
}

/// A non-negative weight.
pub fn weight(text: &str) -> Result<f64, String> {
    within(text, 0.0, 1e6, "")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_numbers_are_refused_with_the_reason() {
        for bad in ["nan", "inf", "-1", "1e300", "x", ""] {
            assert!(seconds(bad).is_err(), "{bad}");
        }
        assert_eq!(seconds("0"), Ok(0.0));
        assert!(positive_seconds("0").unwrap_err().contains("above 0"));
        assert!(rate_hz("0").is_err());
        assert_eq!(rate_or_zero_hz("0"), Ok(0.0));
        assert!(resolution_m("0").is_err() && resolution_m("0.2").is_ok());
    }
}
