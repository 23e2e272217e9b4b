//! Context windows over a session and their targets.
//!
//! A window is `T_ctx` seconds of the session clock; windows start every `stride`
//! seconds from the session's start, and one more is added, ending at the session's end,
//! when the stride leaves a tail uncovered (a model never sees time no window holds).
//! Shorter sessions get one window, as long as the session (the encoder's padding masks
//! cover the rest).
//!
//! Targets are the expert intervals clipped to the window, normalized to `[0, 1]` over
//! it. An interval that crosses an edge stays a target, clipped, with that edge marked
//! (`cut_start`, `cut_end`): its boundary there is the window's, not the activity's, which
//! the loss and the fragment fusion of inference need to know. A sliver with less than
//! `min_visible_s` inside the window is no target: no token holds evidence of it (tokens
//! are 2 s chunks), and asking a query to find it would teach guessing.

use narrated_eval::metrics::tiou::Span;

/// One expert interval of a session on the session clock, with an identity that is the
/// same in every window that holds part of it (what the identity loss pulls together).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Event {
    /// Identity within its session (e.g. its row in the intervals table).
    pub id: usize,
    /// Start, session seconds.
    pub start_s: f64,
    /// End, session seconds.
    pub end_s: f64,
    /// Its taxonomy class, as an index into the data's class list (the segmenter's
    /// auxiliary class head and the closed-set baselines read it).
    pub class: Option<usize>,
}

/// How windows are laid over a session.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WindowSpec {
    /// Context length `T_ctx`, seconds (paper: 20 s).
    pub context_s: f64,
    /// Start-to-start distance, seconds (default half a window: every instant is seen
    /// twice, once away from an edge).
    pub stride_s: f64,
    /// Least part of an interval inside a window for it to be a target there, seconds.
    pub min_visible_s: f64,
}

impl Default for WindowSpec {
    fn default() -> Self {
        Self {
            context_s: 20.0,
            stride_s: 10.0,
            min_visible_s: 0.5,
        }
    }
}

/// One expert interval as a window sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// The event's identity.
    pub event: usize,
    /// Start, in `[0, 1]` of the window.
    pub start: f64,
    /// End, in `[0, 1]` of the window.
    pub end: f64,
    /// Whether the window's start cut the interval (it began before).
    pub cut_start: bool,
    /// Whether the window's end cut the interval (it goes on after).
    pub cut_end: bool,
    /// The event's taxonomy class (index into the data's class list).
    pub class: Option<usize>,
}

impl Target {
    /// Its span in window-normalized time.
    #[must_use]
    pub const fn span(&self) -> Span {
        Span::new(self.start, self.end)
    }
}

impl WindowSpec {
    /// The window starts (session seconds) over `[from_s, to_s]`.
    #[must_use]
    pub fn starts(&self, from_s: f64, to_s: f64) -> Vec<f64> {
        let last = to_s - self.context_s;
        if last <= from_s {
            return vec![from_s];
        }
        let n = ((last - from_s) / self.stride_s).floor() as usize;
        let mut starts: Vec<f64> = (0..=n).map(|k| from_s + k as f64 * self.stride_s).collect();
        if starts.last().is_some_and(|s| last - s > 1e-9) {
            starts.push(last);
        }
        starts
    }

    /// The targets of the window starting at `start_s`, sorted by start.
    #[must_use]
    pub fn targets(&self, events: &[Event], start_s: f64) -> Vec<Target> {
        let end_s = start_s + self.context_s;
        let mut out: Vec<Target> = events
            .iter()
            .filter(|e| e.end_s.min(end_s) - e.start_s.max(start_s) >= self.min_visible_s)
            .map(|e| Target {
                event: e.id,
                start: (e.start_s.max(start_s) - start_s) / self.context_s,
                end: (e.end_s.min(end_s) - start_s) / self.context_s,
                cut_start: e.start_s < start_s,
                cut_end: e.end_s > end_s,
                class: e.class,
            })
            .collect();
        out.sort_by(|a, b| a.start.total_cmp(&b.start).then(a.end.total_cmp(&b.end)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_cover_the_session_and_its_tail() {
        let spec = WindowSpec::default();
        assert_eq!(spec.starts(0.0, 45.0), vec![0.0, 10.0, 20.0, 25.0]);
        assert_eq!(spec.starts(0.0, 40.0), vec![0.0, 10.0, 20.0]);
        // Shorter than a window: one, at the start.
        assert_eq!(spec.starts(3.0, 12.0), vec![3.0]);
        // Every instant lies in some window.
        let starts = spec.starts(-1.5, 237.3);
        for k in 0..2388 {
            let t = -1.5 + f64::from(k) * 0.1;
            assert!(starts.iter().any(|s| (*s..=s + 20.0).contains(&t)), "{t}");
        }
    }

    #[test]
    fn intervals_crossing_an_edge_are_clipped_and_marked() {
        let spec = WindowSpec::default();
        let events = [
            Event {
                id: 0,
                start_s: 2.0,
                end_s: 11.0,
                class: None,
            },
            Event {
                id: 1,
                start_s: 11.0,
                end_s: 14.0,
                class: None,
            },
            Event {
                id: 2,
                start_s: 14.0,
                end_s: 95.0,
                class: None,
            },
            // 0.3 s inside the window: a sliver, no target.
            Event {
                id: 3,
                start_s: 29.7,
                end_s: 40.0,
                class: None,
            },
        ];
        let t = spec.targets(&events, 10.0);
        assert_eq!(t.len(), 3, "{t:?}");
        assert_eq!((t[0].event, t[0].cut_start, t[0].cut_end), (0, true, false));
        assert!((t[0].start - 0.0).abs() < 1e-12 && (t[0].end - 0.05).abs() < 1e-12);
        assert_eq!(
            (t[1].event, t[1].cut_start, t[1].cut_end),
            (1, false, false)
        );
        assert!((t[1].start - 0.05).abs() < 1e-12 && (t[1].end - 0.2).abs() < 1e-12);
        // A 90 s activity: clipped at the window's end, its start its own.
        assert_eq!((t[2].event, t[2].cut_start, t[2].cut_end), (2, false, true));
        assert!((t[2].end - 1.0).abs() < 1e-12);
        // The same event keeps its identity in the next window, cut at both edges there.
        let next = spec.targets(&events, 20.0);
        assert!(
            next.iter()
                .any(|x| x.event == 2 && x.cut_start && x.cut_end)
        );
    }
}
