//! Wall-clock UTC timestamps for provenance (release dates, who-edited-when), without a
//! date-time dependency: civil-from-days by H. Hinnant's algorithm.

use std::time::{SystemTime, UNIX_EPOCH};

/// `(year, month, day, seconds into the day)` of a Unix time in seconds.
fn civil(secs: i64) -> (i64, i64, i64, i64) {
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day, secs.rem_euclid(86_400))
}

fn now_secs() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_secs()).unwrap_or(0))
}

/// Today in UTC, `YYYY-MM-DD`.
#[must_use]
pub fn today_utc() -> String {
    let (y, m, d, _) = civil(now_secs());
    format!("{y:04}-{m:02}-{d:02}")
}

/// A date that is not a calendar day written `YYYY-MM-DD`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("`{date}` {problem}")]
pub struct InvalidDate {
    /// The date as given.
    pub date: String,
    /// What is wrong with it.
    pub problem: String,
}

/// Checks that `date` is a real calendar day written `YYYY-MM-DD` (`2026-13-45` is not).
pub fn check_date(date: &str) -> Result<(), InvalidDate> {
    let bad = |problem: String| InvalidDate {
        date: date.to_owned(),
        problem,
    };
    let parts: Vec<&str> = date.split('-').collect();
    let shaped = date.len() == 10
        && parts.iter().map(|p| p.len()).eq([4, 2, 2])
        && parts.iter().all(|p| p.bytes().all(|b| b.is_ascii_digit()));
    if !shaped {
        return Err(bad("is not YYYY-MM-DD".into()));
    }
    let n = |i: usize| parts[i].parse::<u32>().unwrap_or(0);
    let (y, m, d) = (n(0), n(1), n(2));
    let leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
    let days = match m {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if leap => 29,
        2 => 28,
        _ => return Err(bad(format!("has no month {m}"))),
    };
    if d == 0 || d > days {
        return Err(bad(format!("has no day {d} in month {m}")));
    }
    Ok(())
}

/// A Unix time as RFC 3339 UTC, `YYYY-MM-DDTHH:MM:SSZ`.
#[must_use]
pub fn rfc3339(secs: i64) -> String {
    let (y, mo, d, s) = civil(secs);
    format!(
        "{y:04}-{mo:02}-{d:02}T{:02}:{:02}:{:02}Z",
        s / 3600,
        s / 60 % 60,
        s % 60
    )
}

/// Now as RFC 3339 UTC.
#[must_use]
pub fn now_rfc3339() -> String {
    rfc3339(now_secs())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_must_exist() {
        assert!(check_date("2026-12-16").is_ok());
        assert!(check_date("2024-02-29").is_ok());
        assert!(check_date("2000-02-29").is_ok());
        for bad in [
            "2026-13-45",
            "2026-02-29",
            "1900-02-29",
            "2026-04-31",
            "2026-00-10",
            "2026-1-01",
            "2026-+1-01",
        ] {
            assert!(check_date(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn known_instants() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        // Checked with Python's datetime.fromtimestamp(t, timezone.utc).
        assert_eq!(rfc3339(1_796_904_000), "2026-12-10T12:00:00Z");
        assert_eq!(rfc3339(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(rfc3339(-1), "1969-12-31T23:59:59Z");
    }
}
