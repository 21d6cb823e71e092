//! Periodic instants on the integer-nanosecond time line.

/// The instants `t = n·period` of a periodic component. `is_instant(t)` is
/// `t.is_multiple_of(period)`, answered without a division in the usual case of
/// times that arrive in order (a 64-bit division per step was a tenth of
/// the in-process loop).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Instants {
    period_ns: u64,
    /// The first instant not before the last time asked about.
    next_ns: u64,
}

impl Instants {
    /// Instants every `period_ns` (at least 1), starting at 0.
    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            next_ns: 0,
        }
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Whether `t_ns` is an instant (any order of calls, same answer).
    #[inline]
    pub fn is_instant(&mut self, t_ns: u64) -> bool {
        let p = self.period_ns;
        // the cached instant is the first one ≥ t_ns unless t_ns moved past
        // it or jumped back by a period or more
        if t_ns > self.next_ns || t_ns.saturating_add(p) <= self.next_ns {
            match t_ns.div_ceil(p).checked_mul(p) {
                Some(next) => self.next_ns = next,
                // no instant at or after t_ns fits in a u64
                None => return false,
            }
        }
        t_ns == self.next_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_the_remainder_for_any_order() {
        let mut s = Instants::new(1_000_000_000);
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut t = 0u64;
        for i in 0..200_000 {
            // mostly in order at 100 ms, with repeats, jumps and rewinds
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            t = match x % 50 {
                0 => t.saturating_sub((x >> 8) % 5_000_000_000),
                1 => t + (x >> 8) % 7_000_000_000,
                2 => t,
                3 => (x >> 8) % 3 + t,
                _ => t + 100_000_000,
            };
            assert_eq!(
                s.is_instant(t),
                t.is_multiple_of(1_000_000_000),
                "call {i}, t {t}"
            );
        }
        assert!(s.is_instant(u64::MAX - u64::MAX % 1_000_000_000));
        assert!(!s.is_instant(u64::MAX));
        let mut one = Instants::new(0);
        assert!(one.is_instant(17));
    }
}
