//! SVG line charts (loss curves) and grouped bar charts (the benchmark's per-fold
//! figures), on the vocabulary's SVG writer.

use crate::nn::run::EpochLine;
use narrated_dataset::svg::Svg;

/// One named series of (x, y) points.
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// CSS colour.
    pub colour: &'a str,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

/// A `w` × `h` document with the title, the two axes inside the margins (left, right,
/// top, bottom) and the y axis's label.
fn frame(
    (w, h): (f64, f64),
    (left, right, top, bottom): (f64, f64, f64, f64),
    title: &str,
    y_label: &str,
) -> Svg {
    let mut svg = Svg::new(w, h, 11);
    svg.text(left, 18.0, "font-size=\"13\"", title)
        .line(
            (left, h - bottom),
            (w - right, h - bottom),
            "stroke=\"black\"",
        )
        .line((left, top), (left, h - bottom), "stroke=\"black\"")
        .text(
            14.0,
            h / 2.0,
            &format!(
                "transform=\"rotate(-90 14 {})\" text-anchor=\"middle\"",
                h / 2.0
            ),
            y_label,
        );
    svg
}

/// One measure of a run's epoch log against the epoch, titled and labelled `title`: the
/// curve a trainer writes beside its `metrics.jsonl` (the segmenter's `map_curve.svg`,
/// the narrator's `bertscore_curve.svg`, ...).
#[must_use]
pub fn epoch_curve<T: EpochLine>(log: &[T], title: &str, measure: impl Fn(&T) -> f64) -> String {
    line_chart(
        title,
        "epoch",
        title,
        &[Series {
            label: title,
            colour: "#1f77b4",
            points: log.iter().map(|m| (m.epoch() as f64, measure(m))).collect(),
        }],
    )
}

/// An SVG document with the series on shared linear axes.
#[must_use]
pub fn line_chart(title: &str, x_label: &str, y_label: &str, series: &[Series<'_>]) -> String {
    let (w, h, left, right, top, bottom) = (640.0, 360.0, 60.0, 20.0, 30.0, 40.0);
    let all = series.iter().flat_map(|s| s.points.iter().copied());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in all.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-12 {
        y1 = y0 + 1.0;
    }
    let px = |x: f64| left + (x - x0) / (x1 - x0) * (w - left - right);
    let py = |y: f64| top + (1.0 - (y - y0) / (y1 - y0)) * (h - top - bottom);
    let mut svg = frame((w, h), (left, right, top, bottom), title, y_label);
    svg.text(
        (left + w - right) / 2.0,
        h - 8.0,
        "text-anchor=\"middle\"",
        x_label,
    );
    for v in [y0, f64::midpoint(y0, y1), y1] {
        svg.text(
            left - 4.0,
            py(v) + 4.0,
            "text-anchor=\"end\"",
            &format!("{v:.3}"),
        );
    }
    for v in [x0, x1] {
        svg.text(
            px(v),
            h - bottom + 14.0,
            "text-anchor=\"middle\"",
            &format!("{v:.0}"),
        );
    }
    for (k, s) in series.iter().enumerate() {
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| (px(x), py(y)))
            .collect();
        let colour = narrated_dataset::svg::escape(s.colour);
        svg.polyline(&pts, &format!("stroke=\"{colour}\" stroke-width=\"1.5\""))
            .text(
                w - right - 120.0,
                top + 14.0 * (k as f64 + 1.0),
                &format!("fill=\"{colour}\""),
                s.label,
            );
    }
    svg.finish()
}

/// One named series of a bar chart: a value (or none) per group.
pub struct Bars<'a> {
    /// Legend label.
    pub label: String,
    /// CSS colour.
    pub colour: &'a str,
    /// One value per group, in the groups' order; `None` leaves a gap.
    pub values: Vec<Option<f64>>,
}

/// A qualitative palette (matplotlib's tab10), for series without a colour of their own.
pub const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

/// An SVG document of grouped bars on a 0–`y_max` axis: one group per `groups` label,
/// one bar per series in each, the value as each bar's tooltip.
#[must_use]
pub fn bar_chart(
    title: &str,
    y_label: &str,
    y_max: f64,
    groups: &[&str],
    series: &[Bars<'_>],
) -> String {
    let (left, right, top, bottom) = (60.0, 180.0, 30.0, 40.0);
    let per_group = series.len().max(1) as f64;
    let w = (left + right + groups.len() as f64 * (per_group * 14.0 + 20.0)).max(480.0);
    let h = 320.0;
    let plot_w = w - left - right;
    let group_w = plot_w / groups.len().max(1) as f64;
    let bar_w = (group_w - 12.0) / per_group;
    let py = |y: f64| top + (1.0 - (y / y_max).clamp(0.0, 1.0)) * (h - top - bottom);
    let mut svg = frame((w, h), (left, right, top, bottom), title, y_label);
    for v in [0.0, y_max / 2.0, y_max] {
        svg.text(
            left - 4.0,
            py(v) + 4.0,
            "text-anchor=\"end\"",
            &format!("{v:.0}"),
        );
    }
    for (g, name) in groups.iter().enumerate() {
        let x0 = left + g as f64 * group_w + 6.0;
        svg.text(
            x0 + (group_w - 12.0) / 2.0,
            h - bottom + 14.0,
            "text-anchor=\"middle\"",
            name,
        );
        for (k, s) in series.iter().enumerate() {
            let Some(v) = s.values.get(g).copied().flatten().filter(|v| v.is_finite()) else {
                continue;
            };
            let colour = narrated_dataset::svg::escape(s.colour);
            svg.rect(
                (x0 + k as f64 * bar_w, py(v)),
                (bar_w * 0.9, h - bottom - py(v)),
                &format!("fill=\"{colour}\""),
                Some(&format!("{}, {name}: {v:.1}", s.label)),
            );
        }
    }
    for (k, s) in series.iter().enumerate() {
        let colour = narrated_dataset::svg::escape(s.colour);
        let y = top + 14.0 * k as f64;
        svg.rect(
            (w - right + 10.0, y),
            (10.0, 10.0),
            &format!("fill=\"{colour}\""),
            None,
        )
        .text(w - right + 24.0, y + 9.0, "", &s.label);
    }
    svg.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bars_stand_on_the_axis_with_their_value_as_tooltip_and_gaps_for_none() {
        let svg = bar_chart(
            "per fold",
            "Macro-F1 (%)",
            100.0,
            &["P01", "P02"],
            &[
                Bars {
                    label: "TinyHAR 2 s".into(),
                    colour: PALETTE[0],
                    values: vec![Some(50.0), None],
                },
                Bars {
                    label: "DeepConvLSTM 2 s".into(),
                    colour: PALETTE[1],
                    values: vec![Some(100.0), Some(25.0)],
                },
            ],
        );
        // The background, three bars and two legend swatches; none for the missing value.
        assert_eq!(svg.matches("<rect").count(), 1 + 3 + 2, "{svg}");
        assert!(
            svg.contains("<title>TinyHAR 2 s, P01: 50.0</title>"),
            "{svg}"
        );
        assert!(!svg.contains("TinyHAR 2 s, P02"), "{svg}");
        // Heights: the plot spans 250 px (320 − 30 − 40), so 50 % is 125 px, 25 % 62.5.
        assert!(svg.contains("height=\"125.0\""), "{svg}");
        assert!(svg.contains("height=\"62.5\""), "{svg}");
        assert!(svg.contains("height=\"250.0\""), "{svg}");
    }
}
