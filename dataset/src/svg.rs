//! The one SVG writer behind every figure the tools write (loss curves, sensor
//! availability, sync gestures, confusion matrices): a few elements, with all text
//! escaped in one place. Dependency-free, because the figures are few and simple and a
//! plotting crate would add minutes to a cold build.
//!
//! Coordinates are written with one decimal; `extra` arguments are attribute text
//! written as given (`text-anchor="end"`, `fill="#d33"`), so they must come from code,
//! never from data — data goes through the escaped `text` and `title` arguments.

use std::fmt::Write as _;

/// An SVG document being written.
#[derive(Debug)]
pub struct Svg {
    out: String,
}

impl Svg {
    /// A `width` × `height` document on a white background, sans-serif at `font_size` px.
    #[must_use]
    pub fn new(width: f64, height: f64, font_size: u32) -> Self {
        Self {
            out: format!(
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.1}\" height=\"{height:.1}\" \
                 font-family=\"sans-serif\" font-size=\"{font_size}\">\n\
                 <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
            ),
        }
    }

    /// Text at (`x`, `y`).
    pub fn text(&mut self, x: f64, y: f64, extra: &str, text: &str) -> &mut Self {
        let _ = writeln!(
            self.out,
            "<text x=\"{x:.1}\" y=\"{y:.1}\"{}>{}</text>",
            space(extra),
            escape(text)
        );
        self
    }

    /// A rectangle, with a tooltip when `title` is given.
    pub fn rect(
        &mut self,
        (x, y): (f64, f64),
        (w, h): (f64, f64),
        extra: &str,
        title: Option<&str>,
    ) -> &mut Self {
        let _ = write!(
            self.out,
            "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{w:.1}\" height=\"{h:.1}\"{}",
            space(extra)
        );
        let _ = match title {
            Some(t) => writeln!(self.out, "><title>{}</title></rect>", escape(t)),
            None => writeln!(self.out, "/>"),
        };
        self
    }

    /// A straight line.
    pub fn line(&mut self, from: (f64, f64), to: (f64, f64), extra: &str) -> &mut Self {
        let _ = writeln!(
            self.out,
            "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\"{}/>",
            from.0,
            from.1,
            to.0,
            to.1,
            space(extra)
        );
        self
    }

    /// An open polyline through `points` (nothing for fewer than two).
    pub fn polyline(&mut self, points: &[(f64, f64)], extra: &str) -> &mut Self {
        if points.len() < 2 {
            return self;
        }
        let pts: Vec<String> = points
            .iter()
            .map(|(x, y)| format!("{x:.1},{y:.1}"))
            .collect();
        let _ = writeln!(
            self.out,
            "<polyline fill=\"none\" points=\"{}\"{}/>",
            pts.join(" "),
            space(extra)
        );
        self
    }

    /// The finished document.
    #[must_use]
    pub fn finish(mut self) -> String {
        self.out.push_str("</svg>\n");
        self.out
    }
}

fn space(extra: &str) -> String {
    if extra.is_empty() {
        String::new()
    } else {
        format!(" {extra}")
    }
}

/// `s` with the XML special characters escaped (text and attribute values alike).
#[must_use]
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped_and_the_document_is_closed() {
        let mut svg = Svg::new(100.0, 50.0, 10);
        svg.text(1.0, 2.0, "text-anchor=\"end\"", "a < b & \"c\"")
            .rect((0.0, 0.0), (3.0, 4.0), "fill=\"red\"", Some("<gap>"))
            .polyline(&[(0.0, 0.0)], "stroke=\"black\"")
            .line((0.0, 1.0), (2.0, 3.0), "");
        let s = svg.finish();
        assert!(s.contains(">a &lt; b &amp; &quot;c&quot;</text>"), "{s}");
        assert!(s.contains("<title>&lt;gap&gt;</title></rect>"), "{s}");
        assert!(!s.contains("polyline"), "one point draws nothing");
        assert!(
            s.contains("<line x1=\"0.0\" y1=\"1.0\" x2=\"2.0\" y2=\"3.0\"/>"),
            "{s}"
        );
        assert!(s.starts_with("<svg ") && s.ends_with("</svg>\n"));
    }
}
