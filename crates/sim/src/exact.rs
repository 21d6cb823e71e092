//! An exact sum of `f64`s, the same whatever order they are added in.
//!
//! A campaign's pooled sums (Σe², ΣNEES, …) are merged from shards run on
//! different machines, in any order. A float sum depends on its order in
//! the last bits, so the merged `campaign.json` would differ from the
//! unsharded one. [`ExactSum`] keeps the sum as an exact integer multiple
//! of 2⁻¹⁰⁷⁴ (the smallest subnormal), in base-2³² digits, and rounds it
//! once, to nearest with ties to even, when it is read: the result is the
//! correctly rounded exact sum, so any order, split and merge of the same
//! values gives the same bits. (A sum whose rounded value is subnormal may
//! be rounded twice, at most 1 ulp of 2⁻¹⁰⁷⁴ away; no campaign figure is.)
//!
//! Cost: one add touches three digits; a sum's storage grows with the
//! spread of the exponents it has seen (a few digits for one quantity),
//! never with the number of values.

use serde::{Deserialize, Serialize};

/// Digits of 32 bits held in `i64`s: an add changes a digit by less than
/// 2³², so 2³⁰ adds can pass before the carries must be propagated.
/// (Propagating them sooner changes no value, only the time taken: the
/// mutants of `RENORMALISE_EVERY`, of `pending` and of its test in `add`
/// are equivalent.)
const DIGIT: u32 = 32;
const RENORMALISE_EVERY: u32 = 1 << 30;

/// The exact sum of the finite values added, plus the IEEE sum of the
/// non-finite ones (±∞, NaN), which is order-independent too.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ExactSum {
    /// Index of `digits[0]`: digit `j` weighs 2^(32·(low + j) − 1074).
    low: u32,
    digits: Vec<i64>,
    /// Adds since the last carry propagation.
    pending: u32,
    /// Sum of the non-finite values added (0 if none).
    special: f64,
}

impl ExactSum {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add `x` exactly.
    pub fn add(&mut self, x: f64) {
        if !x.is_finite() {
            self.special += x;
            return;
        }
        if x == 0.0 {
            return;
        }
        let bits = x.to_bits();
        let exp = ((bits >> 52) & 0x7ff) as u32;
        let frac = bits & ((1u64 << 52) - 1);
        // x = ±m · 2^(p − 1074), p ≥ 0 (frac < 2⁵², so `|` and `^` with the
        // implicit bit are the same)
        let (m, p) = if exp == 0 {
            (frac, 0)
        } else {
            (frac | (1u64 << 52), exp - 1)
        };
        let neg = (bits >> 63) != 0;
        let at = p / DIGIT;
        let v = (m as u128) << (p % DIGIT);
        self.reserve(at, at + 2);
        let base = (at - self.low) as usize;
        for k in 0..3 {
            let d = ((v >> (DIGIT * k as u32)) & 0xffff_ffff) as i64;
            if neg {
                self.digits[base + k] -= d;
            } else {
                self.digits[base + k] += d;
            }
        }
        self.pending += 1;
        if self.pending >= RENORMALISE_EVERY {
            self.normalise();
        }
    }

    /// Add every value of `o` (exactly).
    pub fn merge(&mut self, o: &ExactSum) {
        self.special += o.special;
        let mut o = o.clone();
        o.normalise();
        // a sum that cancelled to exactly zero has no digits left
        if o.digits.is_empty() {
            return;
        }
        self.normalise();
        // (a digit more reserved is a zero digit, dropped by `normalise`)
        let hi = o.low + o.digits.len() as u32 - 1;
        self.reserve(o.low, hi);
        let base = (o.low - self.low) as usize;
        for (j, d) in o.digits.iter().enumerate() {
            self.digits[base + j] += d;
        }
        self.pending = 1;
        self.normalise();
    }

    /// The exact sum, rounded to the nearest `f64` (ties to even).
    pub fn value(&self) -> f64 {
        if self.special != 0.0 || self.special.is_nan() {
            return self.special;
        }
        let mut s = self.clone();
        s.normalise();
        // (the top digit is never 0 after `normalise`: `<=` is `<` here)
        let neg = s.digits.last().is_some_and(|&d| d < 0);
        if neg {
            for d in &mut s.digits {
                *d = -*d;
            }
            s.pending = 1;
            s.normalise();
        }
        // every digit now in [0, 2³²) but the top one, which is ≥ 0
        let Some(h) = s.digits.iter().rposition(|&d| d != 0) else {
            return 0.0;
        };
        let digit = |j: isize| -> u128 {
            if j < 0 {
                0
            } else {
                s.digits[j as usize] as u128
            }
        };
        let h = h as isize;
        let top = digit(h);
        // (the three parts have no bit in common: `|` is `^` and `+` here)
        let mut v = (top << 64) | (digit(h - 1) << 32) | digit(h - 2);
        // a sticky bit for everything below: it lies at least 11 bits
        // below the rounding position, so the rounding is exact
        if (0..(h - 2).max(0)).any(|j| s.digits[j as usize] != 0) {
            v |= 1;
        }
        let scale = DIGIT as i32 * (s.low as i32 + h as i32 - 2) - 1074;
        let m = ldexp(v as f64, scale);
        if neg { -m } else { m }
    }

    /// Make room for digits `lo..=hi`. (Room for more, or nothing added
    /// when the bounds are equal, changes no value: the boundary and size
    /// mutants here are equivalent.)
    fn reserve(&mut self, lo: u32, hi: u32) {
        if self.digits.is_empty() {
            self.low = lo;
            self.digits = vec![0; (hi - lo + 1) as usize];
            return;
        }
        if lo < self.low {
            let n = (self.low - lo) as usize;
            self.digits.splice(0..0, std::iter::repeat_n(0, n));
            self.low = lo;
        }
        let top = self.low + self.digits.len() as u32 - 1;
        if hi > top {
            self.digits
                .resize(self.digits.len() + (hi - top) as usize, 0);
        }
    }

    /// Propagate the carries: every digit but the top one in [0, 2³²);
    /// the top one holds the sign. Trailing and leading zero digits go.
    fn normalise(&mut self) {
        if self.pending == 0 {
            return;
        }
        self.pending = 0;
        let mut carry = 0i64;
        let n = self.digits.len();
        for (j, d) in self.digits.iter_mut().enumerate() {
            let x = *d + carry;
            if j + 1 == n {
                *d = x;
                carry = 0;
            } else {
                carry = x >> DIGIT;
                *d = x - (carry << DIGIT);
            }
        }
        while let Some(&top) = self.digits.last() {
            if (-(1i64 << DIGIT)..(1i64 << DIGIT)).contains(&top) {
                break;
            }
            let c = top >> DIGIT;
            let last = self.digits.len() - 1;
            self.digits[last] = top - (c << DIGIT);
            self.digits.push(c);
        }
        // a top digit of 0 or −1 over a full digit below carries no
        // information beyond the sign: fold it (folding −1 over a zero digit
        // too would leave a top digit of −2³², the same value: `below != 0`
        // is a choice of representation, not of value)
        while self.digits.len() >= 2 {
            let n = self.digits.len();
            let (below, top) = (self.digits[n - 2], self.digits[n - 1]);
            if top == 0 {
                self.digits.pop();
            } else if top == -1 && below != 0 {
                self.digits.pop();
                self.digits[n - 2] = below - (1i64 << DIGIT);
            } else {
                break;
            }
        }
        if self.digits.len() == 1 && self.digits[0] == 0 {
            self.digits.clear();
        }
        // leading zero digits go to save room; keeping them changes no value,
        // so the mutants of this condition are equivalent (all digits zero
        // cannot happen here: the loops above leave a non-zero top digit)
        let lead = self.digits.iter().take_while(|&&d| d == 0).count();
        if lead > 0 && lead < self.digits.len() {
            self.digits.drain(..lead);
            self.low += lead as u32;
        }
    }
}

/// x · 2^k, in steps that are exact until the last one (which rounds once
/// if the result is subnormal). (At k = ±1000 exactly a step more or less
/// gives the same product: those boundary mutants are equivalent. And a
/// finite sum never has k > 1000: its 96-bit integer times 2^k is below
/// 2¹⁰²⁴, so k < 1024 − 64; the first loop is a guard, and its mutants
/// are equivalent too.)
fn ldexp(mut x: f64, mut k: i32) -> f64 {
    while k > 1000 {
        x *= 2f64.powi(1000);
        k -= 1000;
    }
    while k < -1000 {
        x *= 2f64.powi(-1000);
        k += 1000;
    }
    x * 2f64.powi(k)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sum(v: &[f64]) -> f64 {
        let mut s = ExactSum::new();
        for &x in v {
            s.add(x);
        }
        s.value()
    }

    /// A small deterministic generator (the tests need no crate for it).
    fn lcg(seed: &mut u64) -> u64 {
        *seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        *seed >> 11
    }

    #[test]
    fn cancellation_is_exact() {
        assert_eq!(sum(&[1e100, 1.0, -1e100]), 1.0);
        assert_eq!(sum(&[1e-300, 1e300, -1e300]), 1e-300);
        assert_eq!(sum(&[0.1; 10]), 1.0);
        assert_eq!(sum(&[-0.5, -0.25]), -0.75);
        assert_eq!(sum(&[]), 0.0);
        assert_eq!(sum(&[3.0, -3.0]), 0.0);
        assert_eq!(sum(&[f64::MIN_POSITIVE / 4.0; 4]), f64::MIN_POSITIVE);
    }

    /// Against an exact integer sum: values k·2⁻⁴⁰ with |k| < 2⁵³ are
    /// exact in f64, and their sum is exact in i128.
    #[test]
    fn matches_an_exact_integer_sum() {
        let mut seed = 7u64;
        for _ in 0..200 {
            let n = (lcg(&mut seed) % 300) as usize + 1;
            let ks: Vec<i128> = (0..n)
                .map(|_| {
                    let k = (lcg(&mut seed) >> (lcg(&mut seed) % 50)) as i128;
                    if lcg(&mut seed).is_multiple_of(2) {
                        k
                    } else {
                        -k
                    }
                })
                .collect();
            let xs: Vec<f64> = ks.iter().map(|&k| k as f64 * 2f64.powi(-40)).collect();
            let exact: i128 = ks.iter().sum();
            assert_eq!(sum(&xs), exact as f64 * 2f64.powi(-40), "{ks:?}");
        }
    }

    /// Any order, any split into parts merged in any order: the same bits.
    #[test]
    fn order_and_split_do_not_matter() {
        let mut seed = 11u64;
        let xs: Vec<f64> = (0..5000)
            .map(|_| {
                let m = lcg(&mut seed) as f64 / (1u64 << 53) as f64 - 0.5;
                m * 10f64.powi((lcg(&mut seed) % 30) as i32 - 15)
            })
            .collect();
        let want = sum(&xs);
        let mut rev = xs.clone();
        rev.reverse();
        assert_eq!(sum(&rev).to_bits(), want.to_bits());
        for parts in [2usize, 3, 7, 64] {
            let mut sums: Vec<ExactSum> = xs
                .chunks(xs.len().div_ceil(parts))
                .map(|c| {
                    let mut s = ExactSum::new();
                    c.iter().for_each(|&x| s.add(x));
                    s
                })
                .collect();
            sums.reverse();
            let mut total = ExactSum::new();
            for s in &sums {
                total.merge(s);
            }
            assert_eq!(total.value().to_bits(), want.to_bits(), "{parts} parts");
        }
        // and it is the correctly rounded sum: closer than the naive one
        let naive: f64 = xs.iter().sum();
        assert!((naive - want).abs() <= 1e-12 * want.abs().max(1e-15));
    }

    /// Merging a sum that cancelled to zero, or one of tiny values (its
    /// lowest digit at the bottom of the range), changes nothing.
    #[test]
    fn merging_zero_and_tiny_sums() {
        let mut zero = ExactSum::new();
        zero.add(1.0);
        zero.add(-1.0);
        let mut a = ExactSum::new();
        a.merge(&zero);
        assert_eq!(a.value(), 0.0);
        a.add(2.5);
        a.merge(&zero);
        assert_eq!(a.value(), 2.5);
        let mut tiny = ExactSum::new();
        tiny.add(f64::from_bits(1));
        tiny.add(f64::from_bits(3));
        a.merge(&tiny);
        let mut b = tiny.clone();
        b.add(2.5);
        assert_eq!(a.value().to_bits(), b.value().to_bits());
        assert_eq!(tiny.value(), f64::from_bits(4));
    }

    /// The sum of two values is their IEEE sum, which is the correctly
    /// rounded exact sum: over the whole range of exponents, subnormal and
    /// near the largest finite value included, and of either sign.
    #[test]
    fn two_values_sum_as_their_ieee_addition() {
        let mut seed = 5u64;
        let value = |seed: &mut u64| {
            let bits = lcg(seed) << 11 | lcg(seed) & 0x7ff;
            let x = f64::from_bits(bits);
            if x.is_finite() { x } else { f64::MAX / 3.0 }
        };
        for i in 0..20_000 {
            let a = value(&mut seed);
            // the other one near it in exponent half of the time, so that
            // the sum rounds, cancels or carries
            let b = if i % 2 == 0 {
                value(&mut seed)
            } else {
                let k = (lcg(&mut seed) % 120) as i32 - 60;
                let s = if lcg(&mut seed).is_multiple_of(2) {
                    1.0
                } else {
                    -1.0
                };
                s * a * 2f64.powi(k) * (1.0 + (lcg(&mut seed) % 1000) as f64 * f64::EPSILON)
            };
            if !(a + b).is_finite() {
                continue;
            }
            assert_eq!(sum(&[a, b]).to_bits(), (a + b).to_bits(), "{a:e} + {b:e}");
        }
        // the largest values: the scale passes 2¹⁰⁰⁰
        assert_eq!(sum(&[f64::MAX, -f64::MAX / 2.0]), f64::MAX / 2.0);
        assert_eq!(sum(&[1e308, 5e307]), 1e308 + 5e307);
        // one value alone, its lowest digit not zero
        let x = 1.0 + f64::EPSILON;
        assert_eq!(sum(&[x]), x);
    }

    /// Rounding reads every digit: a tie rounds to even, and a tie with
    /// anything far below it (the sticky bit) rounds up.
    #[test]
    fn a_tie_rounds_to_even_unless_something_lies_below_it() {
        let half_ulp = f64::EPSILON / 2.0;
        assert_eq!(sum(&[1.0, half_ulp]), 1.0);
        assert_eq!(sum(&[1.0, half_ulp, 2f64.powi(-200)]), 1.0 + f64::EPSILON);
        assert_eq!(sum(&[1.0, half_ulp, -(2f64.powi(-200))]), 1.0);
        // the same with the value below in the digit just under the three
        // the rounding reads (no zero digit between)
        assert_eq!(sum(&[1.0, half_ulp, 2f64.powi(-100)]), 1.0 + f64::EPSILON);
        // an odd neighbour rounds up to even
        let odd = 1.0 + f64::EPSILON;
        assert_eq!(sum(&[odd, half_ulp]), 1.0 + 2.0 * f64::EPSILON);
    }

    /// The non-finite part of a sum merged into another is kept.
    #[test]
    fn merging_keeps_the_non_finite_part() {
        let mut inf = ExactSum::new();
        inf.add(f64::INFINITY);
        let mut a = ExactSum::new();
        a.add(1.0);
        a.merge(&inf);
        assert_eq!(a.value(), f64::INFINITY);
        let mut b = ExactSum::new();
        b.add(2.0);
        let mut ninf = ExactSum::new();
        ninf.add(f64::NEG_INFINITY);
        b.merge(&ninf);
        assert_eq!(b.value(), f64::NEG_INFINITY);
    }

    #[test]
    fn non_finite_values_are_kept() {
        assert_eq!(sum(&[1.0, f64::INFINITY]), f64::INFINITY);
        assert!(sum(&[f64::INFINITY, f64::NEG_INFINITY, 1.0]).is_nan());
        assert!(sum(&[f64::NAN, 1.0]).is_nan());
    }

    #[test]
    fn survives_serialisation() {
        let mut s = ExactSum::new();
        for x in [1e-3, 2.5e7, -1e-9] {
            s.add(x);
        }
        let j = serde_json::to_string(&s).unwrap();
        let t: ExactSum = serde_json::from_str(&j).unwrap();
        assert_eq!(t.value().to_bits(), s.value().to_bits());
    }
}
