//! Times written as ISO-8601-like datetimes, as public datasets export them:
//! `[YYYY-MM-DD[T| ]]hh:mm:ss[.fraction][Z|±hh:mm]`.

/// Seconds since 1970-01-01 (or since midnight, without a date) of
/// `[YYYY-MM-DD[T| ]]hh:mm:ss[.fraction][Z|±hh:mm]`; `None` when it is not that.
pub(super) fn parse_datetime(text: &str) -> Option<f64> {
    let text = text.trim();
    let (date, rest) = match text.find(['T', ' ']) {
        Some(10) => (Some(&text[..10]), &text[11..]),
        _ => (None, text),
    };
    let days = match date {
        Some(d) => {
            let mut parts = d.split('-');
            let y: i64 = parts.next()?.parse().ok()?;
            let m: i64 = parts.next()?.parse().ok()?;
            let day: i64 = parts.next()?.parse().ok()?;
            if parts.next().is_some() || !(1..=12).contains(&m) || !(1..=31).contains(&day) {
                return None;
            }
            days_from_civil(y, m, day)
        }
        None => 0,
    };
    let (clock, offset_s) = match rest.find(['Z', '+', '-']) {
        Some(i) if &rest[i..] == "Z" => (&rest[..i], 0.0),
        Some(i) => {
            let sign = if rest.as_bytes()[i] == b'-' {
                -1.0
            } else {
                1.0
            };
            let (h, m) = rest[i + 1..].split_once(':')?;
            let h: f64 = h.parse().ok()?;
            let m: f64 = m.parse().ok()?;
            (&rest[..i], sign * (h * 3600.0 + m * 60.0))
        }
        None => (rest, 0.0),
    };
    let mut hms = clock.split(':');
    let h: u32 = hms.next()?.parse().ok()?;
    let m: u32 = hms.next()?.parse().ok()?;
    let s: f64 = hms.next()?.parse().ok()?;
    if hms.next().is_some() || h > 23 || m > 59 || !(0.0..61.0).contains(&s) {
        return None;
    }
    Some(days as f64 * 86_400.0 + f64::from(h * 3600 + m * 60) + s - offset_s)
}

/// Days from 1970-01-01 to a proleptic Gregorian date (Howard Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (m + if m > 2 { -3 } else { 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

#[cfg(test)]
mod tests {
    use super::parse_datetime;

    #[test]
    fn datetimes_with_or_without_a_date_and_zone() {
        let at = |s: &str| parse_datetime(s);
        assert_eq!(at("1970-01-01 00:04:40.015"), Some(280.015));
        assert_eq!(at("00:04:40.015"), Some(280.015));
        assert_eq!(at("1970-01-02T00:00:00Z"), Some(86_400.0));
        assert_eq!(at("2000-03-01T01:00:00+01:00"), Some(951_868_800.0));
        assert_eq!(at("2000-03-01 00:00:00"), Some(951_868_800.0));
        for bad in [
            "",
            "12:00",
            "25:00:00",
            "2000-13-01 00:00:00",
            "1.5",
            "2000-01-01",
        ] {
            assert_eq!(at(bad), None, "{bad}");
        }
    }
}
