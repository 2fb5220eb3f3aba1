//! Fast number formatting for `trajectory.csv` that writes exactly the bytes of Rust's
//! `{}` (`Display`) for `f64` and `u64`, the form the CSV has always had.
//!
//! `{}` prints the shortest decimal that reads back as the same `f64` (so the file holds
//! the run's numbers exactly), never in exponent form, and without a fraction when the
//! value is whole: `1`, `-0`, `0.0000001`, `100000000000000000000`, `NaN`, `inf`.
//! [`zmij`] (Schubfach, the formatter serde_json uses) computes the same shortest digits
//! several times faster, and faster again than [`ryu`], but both lay them out differently
//! (`1.0`, `-0.0`, `1e-7`, `1e20`, zmij `1e+20`); [`push_f64`] takes zmij's digits and
//! lays them out as `{}` does ([`push_f64_ryu`] ryu's, for `cohort bench record` to
//! compare). The tests compare all three on millions of random bit patterns and on the
//! edge cases.
//!
//! Where the two may choose different digits, `std::fmt` writes the number: when the
//! value lies exactly halfway between two shortest candidates, ryu rounds half to even
//! and `std::fmt` does not (`2086845729129147.25` is `...147.2` to ryu, `...147.3` to
//! `{}`), and the ends of the rounding interval may be taken in or left out differently.
//! Both need a value (or an end of its interval) whose exact decimal expansion has at most
//! 18 significant digits; [`ryu_agrees`] rules that out from the bits, so the fallback is
//! taken only for values above about 10^15 and a few short dyadic fractions.

/// Appends `x` as `format!("{x}")` would (zmij's digits).
#[inline]
pub fn push_f64(out: &mut Vec<u8>, x: f64) {
    if special(out, x) {
        return;
    }
    layout(out, x, zmij::Buffer::new().format_finite(x).as_bytes());
}

/// [`push_f64`] with ryu's digits instead of zmij's (`cohort bench record` compares them).
#[inline]
pub fn push_f64_ryu(out: &mut Vec<u8>, x: f64) {
    if special(out, x) {
        return;
    }
    layout(out, x, ryu::Buffer::new().format_finite(x).as_bytes());
}

/// Writes `x` if it is not finite or not certainly formatted alike by a shortest-digits
/// formatter and `{}` (see [`ryu_agrees`]); whether it did.
#[inline(always)]
fn special(out: &mut Vec<u8>, x: f64) -> bool {
    if !x.is_finite() {
        out.extend_from_slice(if x.is_nan() {
            b"NaN"
        } else if x > 0.0 {
            b"inf"
        } else {
            b"-inf"
        });
        return true;
    }
    if !ryu_agrees(x) {
        use std::io::Write as _;
        // Writing into a Vec cannot fail.
        let _ = write!(out, "{x}");
        return true;
    }
    false
}

/// Lays out a formatter's plain (`123.45`, `7.0`) or exponent form (`1.5e-7`, `1e20`,
/// `1.5e+22`) as `{}` does.
#[inline(always)]
fn layout(out: &mut Vec<u8>, x: f64, s: &[u8]) {
    // Both write the plain form when the first significant digit's decimal exponent is in
    // -5..=15 (zmij's FIXED_DEC_EXP; ryu's range is wider): certainly so inside
    // [2e-5, 1e15), where a run's numbers are, and that spares the scan for an `e`.
    let plain = (2e-5..1e15).contains(&x.abs());
    match if plain {
        None
    } else {
        s.iter().position(|&b| b == b'e')
    } {
        // The plain form ("123.45", "0.00012", "7.0"): `{}` drops a ".0".
        None => out.extend_from_slice(s.strip_suffix(b".0").unwrap_or(s)),
        Some(e) => exponent_form(out, &s[..e], &s[e + 1..]),
    }
}

/// Whether ryu's shortest digits for the finite `x` are certainly `std::fmt`'s: no tie
/// between two shortest candidates, no end of the rounding interval on a short decimal.
#[inline]
fn ryu_agrees(x: f64) -> bool {
    let bits = x.to_bits() & !(1u64 << 63);
    if bits == 0 {
        return true;
    }
    let biased = (bits >> 52) as i64;
    let fraction = bits & ((1u64 << 52) - 1);
    // x = m * 2^e exactly.
    let (m, e) = if biased == 0 {
        (fraction, -1074)
    } else {
        (fraction | (1u64 << 52), biased - 1075)
    };
    // The interval's ends are (2m +- 1) * 2^(e-1) (and (4m - 1) * 2^(e-2) below a power
    // of two): odd numerators of 16 digits or more, so with e <= -3 their expansions have
    // at least 16 + floor(4 log10 5) = 18 digits and equal no candidate of 17. Larger
    // values (above 2^50, about 1.1e15) take the fallback.
    if e > -3 {
        return false;
    }
    let zeros = i64::from(m.trailing_zeros());
    let odd = m >> zeros;
    let k = -(e + zeros);
    if k <= 0 {
        // An integer below 2^50: exact in 16 digits or fewer, no rounding at all.
        return true;
    }
    // x = odd / 2^k = odd * 5^k / 10^k: digits(odd * 5^k) lies in
    // [d + floor(k log10 5), d + floor(k log10 5) + 1].
    let d = i64::from(odd.ilog10()) + 1;
    // floor(k log10 5) in integers (ryu's log10Pow5, exact for 0 <= k <= 2620; here
    // k <= 1126): a float floor would be a libm call per number.
    let f = (k * 732_923) >> 20;
    // A tie needs an expansion of 17 or 18 digits (one more than a shortest candidate of
    // 16 or 17 digits, ending in 5); 15 digits or fewer, or 19 or more, cannot tie.
    d + f >= 19 || d + f < 16
}

/// Lays out `[-]D[.DDD]e[+-]N` (ryu writes no `+`, zmij does) without the exponent.
#[cold]
fn exponent_form(out: &mut Vec<u8>, mantissa: &[u8], exponent: &[u8]) {
    let (negative, mantissa) = match mantissa.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, mantissa),
    };
    let (exp_negative, exp_digits) = match exponent.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, exponent),
    };
    let magnitude = exp_digits
        .iter()
        .fold(0i64, |n, &d| n * 10 + i64::from(d - b'0'));
    let exp = if exp_negative { -magnitude } else { magnitude };
    if negative {
        out.push(b'-');
    }
    // The significant digits d1 d2 ... dn stand for 0.d1d2...dn * 10^(exp + 1).
    let mut digits = [0u8; 20];
    let mut n = 0;
    for &d in mantissa.iter().filter(|&&d| d != b'.') {
        digits[n] = d;
        n += 1;
    }
    let digits = &digits[..n];
    let point = exp + 1;
    if point <= 0 {
        out.extend_from_slice(b"0.");
        out.resize(out.len() + (-point) as usize, b'0');
        out.extend_from_slice(digits);
    } else if point as usize >= n {
        out.extend_from_slice(digits);
        out.resize(out.len() + (point as usize - n), b'0');
    } else {
        let (whole, fraction) = digits.split_at(point as usize);
        out.extend_from_slice(whole);
        out.push(b'.');
        out.extend_from_slice(fraction);
    }
}

/// Appends `n` as `format!("{n}")` would.
#[inline]
pub fn push_u64(out: &mut Vec<u8>, n: u64) {
    out.extend_from_slice(itoa::Buffer::new().format(n).as_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn fast(x: f64) -> String {
        let mut v = Vec::new();
        push_f64(&mut v, x);
        let mut r = Vec::new();
        push_f64_ryu(&mut r, x);
        assert_eq!(v, r, "zmij and ryu differ on {:#x}", x.to_bits());
        String::from_utf8(v).expect("ascii")
    }

    #[test]
    fn edge_cases_match_display() {
        let cases = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            1.444407e-2,
            1e-5,
            1e-7,
            1.5e-7,
            123456.789,
            1e15,
            1e16,
            1.2345e16,
            1e17,
            1e20,
            1e21,
            1e22,
            1e23,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            5e-324,
            -5e-324,
            // The largest subnormal.
            f64::from_bits(0x000f_ffff_ffff_ffff),
            9007199254740993.0,
            0.30000000000000004,
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            std::f64::consts::PI,
            -std::f64::consts::E * 1e-12,
        ];
        for x in cases {
            assert_eq!(fast(x), format!("{x}"), "{x:e}");
        }
    }

    #[test]
    fn random_bit_patterns_match_display() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2_000_000 {
            let x = f64::from_bits(rng.random::<u64>());
            assert_eq!(fast(x), format!("{x}"), "{:#x}", x.to_bits());
        }
    }

    #[test]
    fn ties_and_short_dyadic_fractions_match_display() {
        // Halfway between two shortest candidates: ryu alone would write ...147.2.
        let tie = f64::from_bits(0x431d_a7e6_898b_0aed); // 2086845729129147.25
        assert_eq!(fast(tie), "2086845729129147.3");
        assert!(!ryu_agrees(tie));
        // Values with short exact expansions, where ties and interval ends live.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..300_000 {
            let bits = rng.random_range(1..54);
            let odd = (rng.random::<u64>() >> (64 - bits)) | 1;
            let x = odd as f64 * 2f64.powi(rng.random_range(-90..70));
            assert_eq!(fast(x), format!("{x}"), "{:#x}", x.to_bits());
            assert_eq!(fast(-x), format!("{}", -x));
        }
    }

    #[test]
    fn random_values_of_a_run_match_display() {
        // The magnitudes trajectory.csv holds: states, errors near 0, times k * dt.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for k in 0..1_000_000u64 {
            let scale = 10f64.powi(rng.random_range(-12..6));
            let x = rng.random_range(-1.0..1.0) * scale;
            assert_eq!(fast(x), format!("{x}"));
            let t = k as f64 * 0.001;
            assert_eq!(fast(t), format!("{t}"));
        }
    }

    #[test]
    fn integers_match_display() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for n in [0, 1, 9, 10, 99, 100, u64::MAX]
            .into_iter()
            .chain((0..10_000).map(|_| rng.random::<u64>() >> rng.random_range(0..64)))
        {
            let mut v = Vec::new();
            push_u64(&mut v, n);
            assert_eq!(v, format!("{n}").into_bytes());
        }
    }
}
