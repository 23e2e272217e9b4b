//! One clock per session: signed 64-bit nanoseconds since the session origin.
//!
//! Newtypes keep instants and spans apart and make units impossible to confuse; an
//! `i64` of nanoseconds covers ±292 years, so no realistic session overflows.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::ops::{Add, Sub};

const NS_PER_S: f64 = 1e9;

/// An instant on the session clock, in nanoseconds since the session origin.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Timestamp(i64);

/// A signed span of session time, in nanoseconds.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Duration(i64);

impl Timestamp {
    /// The session origin.
    pub const ZERO: Self = Self(0);

    /// An instant `ns` nanoseconds after the origin.
    #[must_use]
    pub const fn from_ns(ns: i64) -> Self {
        Self(ns)
    }

    /// Nanoseconds since the origin.
    #[must_use]
    pub const fn ns(self) -> i64 {
        self.0
    }

    /// An instant from (fractional) seconds, rounded to the nearest nanosecond.
    #[must_use]
    pub fn from_secs_f64(s: f64) -> Self {
        Self((s * NS_PER_S).round() as i64)
    }

    /// Seconds since the origin.
    #[must_use]
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / NS_PER_S
    }
}

impl Duration {
    /// No time at all.
    pub const ZERO: Self = Self(0);

    /// A span of `ns` nanoseconds.
    #[must_use]
    pub const fn from_ns(ns: i64) -> Self {
        Self(ns)
    }

    /// A span of whole milliseconds.
    #[must_use]
    pub const fn from_ms(ms: i64) -> Self {
        Self(ms * 1_000_000)
    }

    /// A span from (fractional) seconds, rounded to the nearest nanosecond.
    #[must_use]
    pub fn from_secs_f64(s: f64) -> Self {
        Self((s * NS_PER_S).round() as i64)
    }

    /// The span in nanoseconds.
    #[must_use]
    pub const fn ns(self) -> i64 {
        self.0
    }

    /// The span in seconds.
    #[must_use]
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / NS_PER_S
    }

    /// The span's magnitude.
    #[must_use]
    pub const fn abs(self) -> Self {
        Self(self.0.abs())
    }
}

impl Add<Duration> for Timestamp {
    type Output = Timestamp;
    fn add(self, rhs: Duration) -> Timestamp {
        Timestamp(self.0 + rhs.0)
    }
}

impl Sub<Duration> for Timestamp {
    type Output = Timestamp;
    fn sub(self, rhs: Duration) -> Timestamp {
        Timestamp(self.0 - rhs.0)
    }
}

impl Sub for Timestamp {
    type Output = Duration;
    fn sub(self, rhs: Timestamp) -> Duration {
        Duration(self.0 - rhs.0)
    }
}

impl Add for Duration {
    type Output = Duration;
    fn add(self, rhs: Duration) -> Duration {
        Duration(self.0 + rhs.0)
    }
}

impl Sub for Duration {
    type Output = Duration;
    fn sub(self, rhs: Duration) -> Duration {
        Duration(self.0 - rhs.0)
    }
}

impl fmt::Display for Timestamp {
    /// `h:mm:ss.mmm`, the way annotators read session time.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sign = if self.0 < 0 { "-" } else { "" };
        let total_ms = self.0.unsigned_abs() / 1_000_000;
        let (h, rem) = (total_ms / 3_600_000, total_ms % 3_600_000);
        let (m, rem) = (rem / 60_000, rem % 60_000);
        write!(f, "{sign}{h}:{m:02}:{:02}.{:03}", rem / 1000, rem % 1000)
    }
}

impl fmt::Display for Duration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.3} s", self.as_secs_f64())
    }
}

/// A half-open span `[start, end)` of session time.
///
/// Construction does not reject `end <= start`: imported annotation files contain such
/// intervals, and the validator must be able to report them rather than fail to load.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Interval {
    /// First instant inside the interval.
    pub start: Timestamp,
    /// First instant after the interval.
    pub end: Timestamp,
}

impl Interval {
    /// The interval `[start, end)`.
    #[must_use]
    pub const fn new(start: Timestamp, end: Timestamp) -> Self {
        Self { start, end }
    }

    /// The interval between two instants given in seconds.
    #[must_use]
    pub fn from_secs(start_s: f64, end_s: f64) -> Self {
        Self::new(
            Timestamp::from_secs_f64(start_s),
            Timestamp::from_secs_f64(end_s),
        )
    }

    /// `end - start` (negative for reversed intervals).
    #[must_use]
    pub fn duration(&self) -> Duration {
        self.end - self.start
    }

    /// Whether the interval has positive length.
    #[must_use]
    pub fn is_proper(&self) -> bool {
        self.end > self.start
    }

    /// Whether `t` lies in `[start, end)`.
    #[must_use]
    pub fn contains(&self, t: Timestamp) -> bool {
        self.start <= t && t < self.end
    }

    /// Length of the intersection with `other` (zero when disjoint).
    #[must_use]
    pub fn overlap(&self, other: &Interval) -> Duration {
        let start = self.start.max(other.start);
        let end = self.end.min(other.end);
        if end > start {
            end - start
        } else {
            Duration::ZERO
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_is_clock_time() {
        assert_eq!(
            Timestamp::from_secs_f64(3723.0456).to_string(),
            "1:02:03.045"
        );
        assert_eq!(
            Timestamp::from_ns(-1_500_000_000).to_string(),
            "-0:00:01.500"
        );
    }

    #[test]
    fn overlap_of_half_open_intervals() {
        let a = Interval::from_secs(0.0, 2.0);
        let b = Interval::from_secs(2.0, 3.0);
        assert_eq!(a.overlap(&b), Duration::ZERO);
        assert!(a.contains(Timestamp::ZERO));
        assert!(!a.contains(Timestamp::from_secs_f64(2.0)));
        let c = Interval::from_secs(1.5, 4.0);
        assert_eq!(a.overlap(&c), Duration::from_ms(500));
        assert!(!Interval::from_secs(1.0, 1.0).is_proper());
    }
}
