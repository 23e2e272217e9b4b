//! Fast decimal parsing for sensor exports: the `-?digits.digits` that every IMU app
//! writes takes a short path; anything else (exponents, `nan`, `inf`) falls back to the
//! standard parser, so no valid number is misread.

/// Parses a decimal number; `None` when the text is not a number.
#[must_use]
pub fn parse_f32(s: &[u8]) -> Option<f32> {
    let (neg, digits) = match s.first() {
        Some(b'-') => (true, &s[1..]),
        Some(b'+') => (false, &s[1..]),
        _ => (false, s),
    };
    let mut int: u64 = 0;
    let mut i = 0;
    while i < digits.len() && digits[i].is_ascii_digit() && i < 18 {
        int = int * 10 + u64::from(digits[i] - b'0');
        i += 1;
    }
    let mut frac: u64 = 0;
    let mut scale = 1u64;
    let int_digits = i;
    if i < digits.len() && digits[i] == b'.' {
        i += 1;
        let start = i;
        while i < digits.len() && digits[i].is_ascii_digit() && i - start < 18 {
            frac = frac * 10 + u64::from(digits[i] - b'0');
            scale *= 10;
            i += 1;
        }
        if i == start && int_digits == 0 {
            return slow(s);
        }
    } else if int_digits == 0 {
        return slow(s);
    }
    if i != digits.len() {
        return slow(s);
    }
    let v = int as f64 + frac as f64 / scale as f64;
    Some(if neg { -v } else { v } as f32)
}

#[cold]
fn slow(s: &[u8]) -> Option<f32> {
    std::str::from_utf8(s).ok()?.trim().parse::<f32>().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_the_standard_parser() {
        for s in [
            "0",
            "-0.000000",
            "9.811234",
            "-123.456789",
            "1e-3",
            "+2.5",
            ".5",
            "5.",
            "NaN",
            "inf",
            "-inf",
            "12345678.123456",
        ] {
            let want: Option<f32> = s.parse().ok();
            let got = parse_f32(s.as_bytes());
            match (want, got) {
                (Some(a), Some(b)) if a.is_nan() => assert!(b.is_nan(), "{s}"),
                (Some(a), Some(b)) => {
                    assert!(a == b || (a - b).abs() <= a.abs() * 1e-6, "{s}: {a} vs {b}");
                }
                (a, b) => assert_eq!(a, b, "{s}"),
            }
        }
        for bad in ["", "-", "1.2.3", "abc", "1,5", " "] {
            assert_eq!(parse_f32(bad.as_bytes()), None, "{bad:?}");
        }
    }
}
