//! Line plots for reports, written as SVG (plain text, no fonts needed) and rendered to PNG
//! with resvg (pure Rust; text uses the system's fonts — where a machine has none, the PNG
//! shows the curves without labels and the SVG keeps them).

use anyhow::Context;
use std::fmt::Write;
use std::path::Path;

/// One curve.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// (x, y) points in order.
    pub points: Vec<(f64, f64)>,
    /// CSS colour.
    pub color: &'static str,
    /// Dashed line.
    pub dashed: bool,
    /// Draw markers at the points instead of a line.
    pub markers: bool,
}

/// A plot: curves, shaded x-intervals, titles.
#[derive(Debug, Clone, Default)]
pub struct Plot {
    /// Title.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
    /// Shaded x-intervals (e.g. outage windows).
    pub bands: Vec<(f64, f64)>,
    /// x-intervals shaded in a second colour (e.g. the stretch after each window, where the
    /// filter takes GNSS back).
    pub after_bands: Vec<(f64, f64)>,
    /// The same scale on both axes (a plan view in metres), the data centred.
    pub equal_aspect: bool,
}

const W: f64 = 900.0;
const H: f64 = 500.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 30.0;
const TOP: f64 = 50.0;
const BOTTOM: f64 = 60.0;

/// "Nice" tick spacing for a range (1, 2 or 5 × 10ⁿ, about six ticks).
fn tick_step(range: f64) -> f64 {
    let raw = range / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    mag * if f < 1.5 { 1.0 } else if f < 3.5 { 2.0 } else if f < 7.5 { 5.0 } else { 10.0 }
}

impl Plot {
    /// The SVG document.
    pub fn to_svg(&self) -> String {
        let pts = self.series.iter().flat_map(|s| s.points.iter()).filter(|(x, y)| x.is_finite() && y.is_finite());
        // The y axis spans the data and 0, with 5 % room at the ends away from 0.
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64, 0.0f64);
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !x0.is_finite() {
            (x0, x1) = (0.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        let (mut y0, mut y1) = if y1 > y0 { (1.05 * y0, 1.05 * y1) } else { (0.0, 1.0) };
        if self.equal_aspect {
            // Metres per pixel the same on both axes: widen the narrower range about its centre.
            let (w, h) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
            let scale = ((x1 - x0) / w).max((y1 - y0) / h);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            (x0, x1) = (cx - scale * w / 2.0, cx + scale * w / 2.0);
            (y0, y1) = (cy - scale * h / 2.0, cy + scale * h / 2.0);
        }
        let sx = |x: f64| LEFT + (x - x0) / (x1 - x0) * (W - LEFT - RIGHT);
        let sy = |y: f64| H - BOTTOM - (y - y0) / (y1 - y0) * (H - TOP - BOTTOM);
        let mut s = String::new();
        let _ = writeln!(s, r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="DejaVu Sans, Arial, sans-serif" font-size="13">"#);
        let _ = writeln!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        for (bands, fill) in [(&self.bands, "#ffd8a8"), (&self.after_bands, "#cfe3ff")] {
            for &(a, b) in bands {
                let (a, b) = (sx(a.max(x0)), sx(b.min(x1)));
                if b > a {
                    let _ = writeln!(s, r##"<rect x="{a:.1}" y="{TOP}" width="{:.1}" height="{:.1}" fill="{fill}" opacity="0.6"/>"##, b - a, H - TOP - BOTTOM);
                }
            }
        }
        // Axes and ticks.
        let _ = writeln!(s, r#"<rect x="{LEFT}" y="{TOP}" width="{:.1}" height="{:.1}" fill="none" stroke="black"/>"#, W - LEFT - RIGHT, H - TOP - BOTTOM);
        let step = tick_step(x1 - x0);
        let mut t = (x0 / step).ceil() * step;
        while t <= x1 + 1e-9 {
            let x = sx(t);
            let _ = writeln!(s, r##"<line x1="{x:.1}" y1="{TOP}" x2="{x:.1}" y2="{:.1}" stroke="#dddddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##, H - BOTTOM, H - BOTTOM + 18.0, crate::report::sig(t, 3));
            t += step;
        }
        let step = tick_step(y1 - y0);
        // Whole multiples of the step, so 0 is a tick and no tick reads "-0" or 1e-17.
        for k in (y0 / step).ceil() as i64..=(y1 / step).floor() as i64 {
            let t = k as f64 * step;
            let y = sy(t);
            let _ = writeln!(s, r##"<line x1="{LEFT}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#dddddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##, W - RIGHT, LEFT - 6.0, y + 4.0, crate::report::sig(t, 3));
        }
        let _ = writeln!(s, r#"<text x="{:.1}" y="28" text-anchor="middle" font-size="16">{}</text>"#, W / 2.0, esc(&self.title));
        let _ = writeln!(s, r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#, (LEFT + W - RIGHT) / 2.0, H - 18.0, esc(&self.x_label));
        let _ = writeln!(s, r#"<text x="20" y="{:.1}" text-anchor="middle" transform="rotate(-90 20 {:.1})">{}</text>"#, (TOP + H - BOTTOM) / 2.0, (TOP + H - BOTTOM) / 2.0, esc(&self.y_label));
        for (i, series) in self.series.iter().enumerate() {
            let dash = if series.dashed { r#" stroke-dasharray="6 4""# } else { "" };
            let finite: Vec<(f64, f64)> = series.points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
            if series.markers {
                for (x, y) in &finite {
                    let _ = writeln!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="2.5" fill="{}"/>"#, sx(*x), sy(y.clamp(y0, y1)), series.color);
                }
            } else {
                let path: Vec<String> = finite.iter().map(|(x, y)| format!("{:.1},{:.1}", sx(*x), sy(y.clamp(y0, y1)))).collect();
                let _ = writeln!(s, r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.5"{dash}/>"#, path.join(" "), series.color);
            }
            let ly = TOP + 18.0 + 18.0 * i as f64;
            let _ = writeln!(s, r#"<line x1="{:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{}" stroke-width="2"{dash}/><text x="{:.1}" y="{:.1}">{}</text>"#, LEFT + 12.0, LEFT + 36.0, series.color, LEFT + 42.0, ly + 4.0, esc(&series.name));
        }
        s.push_str("</svg>\n");
        s
    }

    /// Write `<stem>.svg` and `<stem>.png` into `dir`.
    pub fn write(&self, dir: &Path, stem: &str) -> anyhow::Result<()> {
        let svg = self.to_svg();
        let svg_path = dir.join(format!("{stem}.svg"));
        std::fs::write(&svg_path, &svg).with_context(|| format!("writing {}", svg_path.display()))?;
        let mut options = resvg::usvg::Options::default();
        options.fontdb_mut().load_system_fonts();
        let tree = resvg::usvg::Tree::from_str(&svg, &options).context("rendering the plot")?;
        let size = tree.size().to_int_size();
        let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).context("allocating the image")?;
        resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pixmap.as_mut());
        let png_path = dir.join(format!("{stem}.png"));
        pixmap.save_png(&png_path).with_context(|| format!("writing {}", png_path.display()))?;
        Ok(())
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice() {
        assert_eq!(tick_step(870.0), 100.0);
        assert_eq!(tick_step(1300.0), 200.0);
        assert_eq!(tick_step(6.0), 1.0);
        assert_eq!(tick_step(0.3), 0.05);
    }

    #[test]
    fn negative_values_are_drawn_inside_the_frame() {
        let p = Plot {
            series: vec![Series { name: "a".into(), points: vec![(0.0, -2.0), (1.0, 3.0)], color: "blue", dashed: false, markers: false }],
            ..Default::default()
        };
        let svg = p.to_svg();
        let line = svg.lines().find(|l| l.starts_with("<polyline")).unwrap();
        let points = line.split('"').nth(1).unwrap();
        for xy in points.split(' ') {
            let y: f64 = xy.split(',').nth(1).unwrap().parse().unwrap();
            assert!((TOP..=H - BOTTOM).contains(&y), "{y} outside the frame: {line}");
        }
        let (lo, hi): (Vec<_>, Vec<_>) = points.split(' ').map(|xy| xy.split(',').nth(1).unwrap().parse::<f64>().unwrap()).partition(|&y| y > H / 2.0);
        assert!(!lo.is_empty() && !hi.is_empty(), "-2 and 3 on either side of the middle: {points}");
        let tick = |v: f64| format!(">{}</text>", crate::report::sig(v, 3));
        assert!(svg.contains(&tick(-2.0)) && svg.contains(&tick(0.0)), "ticks at -2 and 0");
    }

    #[test]
    fn svg_and_png_are_written() {
        let dir = std::env::temp_dir().join(format!("gins-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = Plot {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![Series { name: "a".into(), points: vec![(0.0, 1.0), (1.0, 3.0)], color: "blue", dashed: false, markers: false }],
            bands: vec![(0.2, 0.4)],
            ..Default::default()
        };
        p.write(&dir, "p").unwrap();
        let svg = std::fs::read_to_string(dir.join("p.svg")).unwrap();
        assert!(svg.contains("<polyline") && svg.contains("#ffd8a8"));
        let png = std::fs::read(dir.join("p.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        std::fs::remove_dir_all(dir).ok();
    }
}
