//! The visible window of the timeline and the cursor in it, on the session clock.
//!
//! Held as [`Timestamp`]s and [`Duration`]s (integer nanoseconds) like every other time in
//! the store, so a boundary set at the cursor is exactly the instant the screen showed,
//! with no float drift after thousands of cursor steps.

use narrated_dataset::{Duration, Timestamp};

/// The narrowest view: one second across the timeline.
const MIN_SPAN: Duration = Duration::from_ms(1000);
/// The widest view a new session opens with.
const OPENING_SPAN: Duration = Duration::from_ms(60_000);

/// The timeline's view: its left edge, its span, the cursor and the session's length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct View {
    /// Left edge of the view.
    pub start: Timestamp,
    /// Visible span.
    pub span: Duration,
    /// The cursor.
    pub cursor: Timestamp,
    /// Timeline width in columns at the last draw (cursor steps are one column).
    pub columns: u16,
    /// Session length.
    pub duration: Duration,
}

impl View {
    /// The opening view of a session `duration` long: the first minute, cursor at 0.
    #[must_use]
    pub fn new(duration: Duration) -> Self {
        Self {
            start: Timestamp::ZERO,
            span: duration.clamp(MIN_SPAN, OPENING_SPAN),
            cursor: Timestamp::ZERO,
            columns: 80,
            duration,
        }
    }

    /// The right edge.
    #[must_use]
    pub fn end(&self) -> Timestamp {
        self.start + self.span
    }

    /// The session's end.
    #[must_use]
    pub fn session_end(&self) -> Timestamp {
        Timestamp::ZERO + self.duration
    }

    /// `n` columns' worth of time (negative: leftwards).
    #[must_use]
    pub fn columns_span(&self, n: i64) -> Duration {
        Duration::from_ns(self.span.ns() * n / i64::from(self.columns.max(1)))
    }

    /// Moves the cursor by `n` columns.
    pub fn step_cursor(&mut self, n: i64) {
        self.cursor = self.cursor + self.columns_span(n);
        self.keep_cursor_visible();
    }

    /// Moves view and cursor together by a tenth of the span, left or right.
    pub fn pan(&mut self, right: bool) {
        let d = Duration::from_ns(self.span.ns() / 10 * if right { 1 } else { -1 });
        self.start = self.start + d;
        self.cursor = self.cursor + d;
        self.keep_cursor_visible();
    }

    /// Halves (`zoom_in`) or doubles the span, centred on the cursor.
    pub fn zoom(&mut self, zoom_in: bool) {
        self.span = if zoom_in {
            Duration::from_ns(self.span.ns() / 2).max(MIN_SPAN)
        } else {
            Duration::from_ns(self.span.ns() * 2).min(self.duration.max(MIN_SPAN))
        };
        self.start = self.cursor - Duration::from_ns(self.span.ns() / 2);
        self.keep_cursor_visible();
    }

    /// Puts the cursor at `t` (within the session) and scrolls to it.
    pub fn go_to(&mut self, t: Timestamp) {
        self.cursor = t;
        self.keep_cursor_visible();
    }

    /// Clamps the cursor to the session and scrolls so it is on screen: a cursor past
    /// the right edge lands at 90 % of the new view, so what follows it is visible.
    pub fn keep_cursor_visible(&mut self) {
        self.cursor = self.cursor.clamp(Timestamp::ZERO, self.session_end());
        if self.cursor < self.start {
            self.start = self.cursor;
        }
        if self.cursor >= self.end() {
            self.start = self.cursor - Duration::from_ns(self.span.ns() / 10 * 9);
        }
        let last = Timestamp::ZERO + (self.duration - self.span).max(Duration::ZERO);
        self.start = self.start.clamp(Timestamp::ZERO, last);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(x: f64) -> Timestamp {
        Timestamp::from_secs_f64(x)
    }

    #[test]
    fn the_cursor_stays_in_the_session_and_on_screen() {
        let mut v = View::new(Duration::from_secs_f64(300.0));
        assert_eq!(v.span, OPENING_SPAN);
        v.step_cursor(-5);
        assert_eq!(v.cursor, Timestamp::ZERO, "not before the session");
        v.go_to(s(75.0));
        assert_eq!(v.start, s(75.0) - Duration::from_secs_f64(54.0), "at 90 %");
        v.go_to(s(400.0));
        assert_eq!(v.cursor, s(300.0), "not after it");
        assert_eq!(v.end(), s(300.0), "the view ends with the session");
        v.zoom(true);
        assert_eq!(v.span, Duration::from_secs_f64(30.0));
        assert_eq!(v.end(), s(300.0));
        for _ in 0..10 {
            v.zoom(true);
        }
        assert_eq!(v.span, MIN_SPAN);
        for _ in 0..20 {
            v.zoom(false);
        }
        assert_eq!(v.span, v.duration, "never wider than the session");
        assert_eq!(v.start, Timestamp::ZERO);
    }

    #[test]
    fn column_steps_are_exact_nanoseconds() {
        let mut v = View::new(Duration::from_secs_f64(60.0));
        v.columns = 81;
        for _ in 0..81 {
            v.step_cursor(1);
        }
        // 81 steps of 60/81 s: within 81 ns of 60 s, never drifting by float error.
        assert!((v.cursor - s(60.0)).abs() <= Duration::from_ns(81));
        v.pan(false);
        assert_eq!(v.cursor, v.cursor.clamp(v.start, v.end()));
    }
}
