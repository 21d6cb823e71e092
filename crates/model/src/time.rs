//! Time is integer nanoseconds. Seconds and rates (from scenario files)
//! become nanoseconds here, and only here, rounded to the nearest
//! nanosecond; components compare and step in integers.

/// A time or a duration, in integer nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Nanos(pub u64);

impl Nanos {
    /// Nanoseconds per second.
    pub const PER_S: u64 = 1_000_000_000;

    /// `s` seconds, rounded to the nearest nanosecond (negative: 0).
    #[inline]
    pub fn from_s(s: f64) -> Self {
        Self((s * 1e9).round() as u64)
    }

    /// The period of a rate of `hz`, rounded to the nearest nanosecond.
    #[inline]
    pub fn period_of_hz(hz: f64) -> Self {
        Self((1e9 / hz).round() as u64)
    }

    /// `ms` milliseconds, rounded to the nearest nanosecond.
    #[inline]
    pub fn from_ms(ms: f64) -> Self {
        Self((ms * 1e6).round() as u64)
    }

    /// In seconds.
    #[inline]
    pub fn as_s(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// The integer.
    #[inline]
    pub fn get(self) -> u64 {
        self.0
    }
}

/// In seconds, exactly, from the integer: as many decimals as the
/// nanoseconds need and no more (`512300000000` is `512.3`, `0` is `0.0`),
/// never the binary fraction's `512.3000000000001` of `ns × 1e-9`. Parsed
/// as a float it is the nearest double to the exact time, which
/// [`ns_to_s`] can miss by an ulp; the CSVs' time columns are written so.
impl std::fmt::Display for Nanos {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (s, ns) = (self.0 / Self::PER_S, self.0 % Self::PER_S);
        if ns == 0 {
            return write!(f, "{s}.0");
        }
        let frac = format!("{ns:09}");
        write!(f, "{s}.{}", frac.trim_end_matches('0'))
    }
}

/// Seconds to integer nanoseconds ([`Nanos::from_s`]).
#[inline]
pub fn s_to_ns(s: f64) -> u64 {
    Nanos::from_s(s).0
}

/// Integer nanoseconds to seconds.
#[inline]
pub fn ns_to_s(t_ns: u64) -> f64 {
    Nanos(t_ns).as_s()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_to_the_nearest_nanosecond() {
        assert_eq!(s_to_ns(0.1), 100_000_000);
        assert_eq!(s_to_ns(1.0 / 3.0), 333_333_333);
        assert_eq!(s_to_ns(2.0e-9 * 0.75), 2);
        assert_eq!(s_to_ns(-1.0), 0);
        assert_eq!(Nanos::period_of_hz(3.0).get(), 333_333_333);
        assert_eq!(Nanos::from_ms(1.5).get(), 1_500_000);
        assert_eq!(ns_to_s(1_500_000_000), 1.5);
    }

    #[test]
    fn a_time_prints_with_the_digits_its_nanoseconds_need() {
        for (ns, text) in [
            (0, "0.0"),
            (100_000_000, "0.1"),
            (300_000_000, "0.3"),
            (512_300_000_000, "512.3"),
            (6_180_000_000_000, "6180.0"),
            (1, "0.000000001"),
            (1_000_000_010, "1.00000001"),
            (u64::MAX, "18446744073.709551615"),
        ] {
            assert_eq!(Nanos(ns).to_string(), text);
        }
        // where ns × 1e-9 gives a binary fraction's digits, the text is
        // still the decimal time, and parses to the nearest double of it
        assert_eq!(ns_to_s(300_000_000).to_string(), "0.30000000000000004");
        for ns in (0..200_000u64).map(|k| k * 100_000_000 + k % 7) {
            let back: f64 = Nanos(ns).to_string().parse().unwrap();
            assert_eq!(s_to_ns(back), ns);
            let exact = ns as f64 / 1e9;
            assert_eq!(back, exact, "{ns}");
        }
    }
}
