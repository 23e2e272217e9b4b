//! SVG line charts (loss curves), on the vocabulary's SVG writer.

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
    let mut svg = Svg::new(w, h, 11);
    svg.text(left, 18.0, "font-size=\"13\"", title)
        .line(
            (left, h - bottom),
            (w - right, h - bottom),
            "stroke=\"black\"",
        )
        .line((left, top), (left, h - bottom), "stroke=\"black\"")
        .text(
            (left + w - right) / 2.0,
            h - 8.0,
            "text-anchor=\"middle\"",
            x_label,
        )
        .text(
            14.0,
            h / 2.0,
            &format!(
                "transform=\"rotate(-90 14 {})\" text-anchor=\"middle\"",
                h / 2.0
            ),
            y_label,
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
