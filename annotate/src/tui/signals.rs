//! Signal overviews that pan and zoom in constant time: per position and channel group
//! (acceleration, free acceleration, angular rate), the vector magnitude summarized as
//! min/max pyramids (level k aggregates 2^k samples), so drawing a column never touches
//! more than one summary bucket, whatever the session length.

use narrated_dataset::{ChannelGroup, ImuTable};

/// One position's pyramid of `(min, max)` buckets; `None` where every sample is masked.
#[derive(Clone, Debug)]
pub struct Track {
    /// Position name, for the row label.
    pub label: String,
    /// The channel group whose magnitude this is.
    pub group: ChannelGroup,
    levels: Vec<Vec<Option<(f32, f32)>>>,
}

/// Every position's track and the grid rate.
#[derive(Clone, Debug)]
pub struct Signals {
    /// Tracks in the table's position order.
    pub tracks: Vec<Track>,
    /// Grid rate, Hz.
    pub rate: f64,
    /// Samples on the grid.
    pub len: usize,
}

impl Signals {
    /// The vector groups drawn as magnitudes, in cycling order.
    pub const GROUPS: [ChannelGroup; 3] =
        [ChannelGroup::Acc, ChannelGroup::FreeAcc, ChannelGroup::Gyr];

    /// Summarizes the magnitude of every vector group of every position.
    #[must_use]
    pub fn from_imu(imu: &ImuTable) -> Self {
        let tracks = imu
            .positions
            .iter()
            .flat_map(|p| Self::GROUPS.map(|g| (p, g)))
            .filter_map(|(p, group)| {
                let axes: Vec<&[f32]> =
                    (0..3).map(|k| p.channel(group, k)).collect::<Option<_>>()?;
                let base: Vec<Option<(f32, f32)>> = (0..imu.t_ns.len())
                    .map(|i| {
                        let m = axes.iter().map(|a| a[i] * a[i]).sum::<f32>().sqrt();
                        (p.valid[i] && m.is_finite()).then_some((m, m))
                    })
                    .collect();
                Some(Track {
                    label: p.sensor.position.code().to_owned(),
                    group,
                    levels: pyramid(base),
                })
            })
            .collect();
        Self {
            tracks,
            rate: imu.sample_rate_hz,
            len: imu.t_ns.len(),
        }
    }
}

fn merge(a: Option<(f32, f32)>, b: Option<(f32, f32)>) -> Option<(f32, f32)> {
    match (a, b) {
        (Some(x), Some(y)) => Some((x.0.min(y.0), x.1.max(y.1))),
        (x, None) | (None, x) => x,
    }
}

fn pyramid(base: Vec<Option<(f32, f32)>>) -> Vec<Vec<Option<(f32, f32)>>> {
    let mut levels = vec![base];
    while levels.last().is_some_and(|l| l.len() > 1) {
        let prev = &levels[levels.len() - 1];
        let next = prev
            .chunks(2)
            .map(|c| merge(c[0], c.get(1).copied().flatten()))
            .collect();
        levels.push(next);
    }
    levels
}

impl Track {
    /// `(min, max)` over samples `[from, to)`, read from the coarsest level that still
    /// resolves the range into at least one whole bucket.
    #[must_use]
    pub fn range(&self, from: usize, to: usize) -> Option<(f32, f32)> {
        if to <= from {
            return None;
        }
        let span = to - from;
        let level = (usize::BITS - 1 - span.leading_zeros()) as usize;
        let level = level.min(self.levels.len() - 1);
        let l = &self.levels[level];
        let (a, b) = (from >> level, (to - 1) >> level);
        (a..=b.min(l.len().saturating_sub(1)))
            .map(|i| l[i])
            .fold(None, merge)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_cover_their_samples() {
        let base: Vec<_> = (0..100).map(|i| Some((i as f32, i as f32))).collect();
        let t = Track {
            label: "x".into(),
            group: ChannelGroup::Acc,
            levels: pyramid(base),
        };
        let r = t.range(10, 20).unwrap();
        assert!(r.0 <= 10.0 && r.1 >= 19.0, "{r:?}");
        assert!(r.1 <= 31.0, "bounded by a bucket or two: {r:?}");
        assert_eq!(t.range(5, 6), Some((5.0, 5.0)));
        assert_eq!(t.range(0, 100).unwrap(), (0.0, 99.0));
        assert_eq!(t.range(7, 7), None);
    }
}
