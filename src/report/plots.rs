//! PNG plots for reports, drawn with plotters and a bundled font (no system font lookup), written to a
//! temporary file and renamed so an interrupted run never leaves a broken image.

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

const FONT: &str = "sans-serif";
const WIDTH_PX: u32 = 1200;

/// Colours assigned to series in order.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

/// A named polyline or scatter series in metres (or any x/y unit).
pub struct Series<'a> {
    pub name: &'a str,
    pub points: &'a [[f64; 2]],
}

/// The floor plan drawn under map plots: filled footprints and the bounds [min_x, min_y, max_x, max_y].
pub struct Floor<'a> {
    pub footprints: &'a [Vec<[f64; 2]>],
    pub bounds: [f64; 4],
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        // The font is compiled in; failure would be a build defect, reported by the first text draw.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, bytes);
    });
}

/// Draws into a temporary PNG next to `path`, then renames it over `path`.
fn draw_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<()>,
) -> Result<()> {
    register_font();
    let tmp = path.with_extension("partial.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        draw(&root)?;
        root.present().map_err(|e| anyhow!("writing {}: {e}", tmp.display()))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

fn padded(bounds: [f64; 4], points: &[&[[f64; 2]]]) -> [f64; 4] {
    let mut b = bounds;
    for p in points.iter().flat_map(|s| s.iter()) {
        if p[0].is_finite() && p[1].is_finite() {
            b = [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])];
        }
    }
    if !(b[2] > b[0]) || !(b[3] > b[1]) {
        b = [b[0] - 1.0, b[1] - 1.0, b[0] + 1.0, b[1] + 1.0];
    }
    let m = 0.03 * (b[2] - b[0]).max(b[3] - b[1]);
    [b[0] - m, b[1] - m, b[2] + m, b[3] + m]
}

fn map_size(b: [f64; 4]) -> (u32, u32) {
    let aspect = ((b[3] - b[1]) / (b[2] - b[0])).clamp(0.2, 2.0);
    (WIDTH_PX, (WIDTH_PX as f64 * aspect) as u32 + 80)
}

/// Trajectories over the floor plan (RadarSLAM Fig. 5): one line per series, in metres.
pub fn trajectories(path: &Path, title: &str, floor: &Floor, series: &[Series]) -> Result<()> {
    let all: Vec<&[[f64; 2]]> = series.iter().map(|s| s.points).collect();
    let b = padded(floor.bounds, &all);
    draw_png(path, map_size(b), |root| {
        let mut chart = map_chart(root, title, b)?;
        draw_floor(&mut chart, floor)?;
        for (i, s) in series.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(s.points.iter().map(|p| (p[0], p[1])), color.stroke_width(2)))
                .map_err(|e| anyhow!("{e}"))?
                .label(s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        legend(&mut chart)
    })
}

/// The experience graph over the floor plan: edges as grey lines, nodes coloured by `node_values`
/// (e.g. how many experiences share the node's template, RadarSLAM Fig. 7A) on a blue→red scale.
pub fn graph(
    path: &Path,
    title: &str,
    floor: &Floor,
    nodes: &[[f64; 2]],
    edges: &[(usize, usize)],
    node_values: Option<&[f64]>,
) -> Result<()> {
    let b = padded(floor.bounds, &[nodes]);
    draw_png(path, map_size(b), |root| {
        let mut chart = map_chart(root, title, b)?;
        draw_floor(&mut chart, floor)?;
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(edges.iter().filter_map(|&(a, c)| {
                let (p, q) = (nodes.get(a)?, nodes.get(c)?);
                Some(PathElement::new(vec![(p[0], p[1]), (q[0], q[1])], grey.stroke_width(1)))
            }))
            .map_err(|e| anyhow!("{e}"))?;
        let max_value = node_values.map(|v| v.iter().cloned().fold(1.0, f64::max)).unwrap_or(1.0);
        chart
            .draw_series(nodes.iter().enumerate().map(|(i, p)| {
                let color = match node_values {
                    Some(v) => heat_color(((v.get(i).copied().unwrap_or(0.0) - 1.0) / (max_value - 1.0).max(1.0)).clamp(0.0, 1.0)),
                    None => PALETTE[2],
                };
                Circle::new((p[0], p[1]), 3, color.filled())
            }))
            .map_err(|e| anyhow!("{e}"))?;
        Ok(())
    })
}

/// A bar chart of labelled values (histograms and per-configuration comparisons).
pub fn bars(path: &Path, title: &str, x_label: &str, y_label: &str, labels: &[String], values: &[f64]) -> Result<()> {
    let top = values.iter().cloned().filter(|v| v.is_finite()).fold(0.0, f64::max).max(1e-9) * 1.1;
    let n = labels.len().max(1);
    draw_png(path, (WIDTH_PX, 600), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 26))
            .margin(15)
            .x_label_area_size(60)
            .y_label_area_size(70)
            .build_cartesian_2d((0..n).into_segmented(), 0.0..top)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_labels(n.min(40))
            .x_label_formatter(&|x| match x {
                SegmentValue::CenterOf(i) => labels.get(*i).cloned().unwrap_or_default(),
                _ => String::new(),
            })
            .label_style((FONT, 14))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .draw_series(values.iter().enumerate().map(|(i, &v)| {
                let v = if v.is_finite() { v } else { 0.0 };
                let mut bar = Rectangle::new(
                    [(SegmentValue::Exact(i), 0.0), (SegmentValue::Exact(i + 1), v)],
                    PALETTE[2].filled(),
                );
                bar.set_margin(0, 0, 6, 6);
                bar
            }))
            .map_err(|e| anyhow!("{e}"))?;
        Ok(())
    })
}

/// Lines of (x, y) points with markers, e.g. error against drift level or distance against displacement.
pub fn lines(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series], log_y: bool) -> Result<()> {
    let pts = series.iter().flat_map(|s| s.points.iter()).filter(|p| p[0].is_finite() && p[1].is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in pts {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if log_y {
        y0 = y0.max(1e-3) * 0.8;
        y1 = y1.max(y0 * 2.0) * 1.25;
    } else {
        y0 = y0.min(0.0);
        y1 = if y1 > y0 { y1 * 1.1 } else { y0 + 1.0 };
    }
    draw_png(path, (WIDTH_PX, 700), |root| {
        let builder = |root| {
            let mut b = ChartBuilder::on(root);
            b.caption(title, (FONT, 26)).margin(15).x_label_area_size(50).y_label_area_size(80);
            b
        };
        if log_y {
            let mut chart =
                builder(root).build_cartesian_2d(x0..x1, (y0..y1).log_scale()).map_err(|e| anyhow!("{e}"))?;
            chart.configure_mesh().x_desc(x_label).y_desc(y_label).label_style((FONT, 15)).draw().map_err(|e| anyhow!("{e}"))?;
            for (i, s) in series.iter().enumerate() {
                let color = PALETTE[i % PALETTE.len()];
                let data: Vec<(f64, f64)> = s.points.iter().map(|p| (p[0], p[1].max(y0))).collect();
                chart.draw_series(LineSeries::new(data.clone(), color.stroke_width(2))).map_err(|e| anyhow!("{e}"))?
                    .label(s.name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
                chart.draw_series(data.into_iter().map(|p| Circle::new(p, 4, color.filled()))).map_err(|e| anyhow!("{e}"))?;
            }
            legend(&mut chart)
        } else {
            let mut chart = builder(root).build_cartesian_2d(x0..x1, y0..y1).map_err(|e| anyhow!("{e}"))?;
            chart.configure_mesh().x_desc(x_label).y_desc(y_label).label_style((FONT, 15)).draw().map_err(|e| anyhow!("{e}"))?;
            for (i, s) in series.iter().enumerate() {
                let color = PALETTE[i % PALETTE.len()];
                let data: Vec<(f64, f64)> = s.points.iter().map(|p| (p[0], p[1])).collect();
                chart.draw_series(LineSeries::new(data.clone(), color.stroke_width(2))).map_err(|e| anyhow!("{e}"))?
                    .label(s.name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
                if data.len() <= 60 {
                    chart.draw_series(data.into_iter().map(|p| Circle::new(p, 4, color.filled()))).map_err(|e| anyhow!("{e}"))?;
                }
            }
            legend(&mut chart)
        }
    })
}

/// A named series of points with an interval: (x, central value, low, high), e.g. a mean over seeds with
/// its 10–90 % range.
pub struct BandSeries<'a> {
    pub name: &'a str,
    pub points: &'a [[f64; 4]],
}

/// Lines through the central values with vertical error bars from low to high, each series shifted a
/// little along x so that bars at the same x stay apart.
pub fn lines_with_error_bars(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[BandSeries]) -> Result<()> {
    let finite = |p: &&[f64; 4]| p.iter().all(|v| v.is_finite());
    let (mut x0, mut x1, mut y1) = (f64::MAX, f64::MIN, f64::MIN);
    for p in series.iter().flat_map(|s| s.points.iter()).filter(finite) {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[3]).max(p[1]);
    }
    if x0 > x1 {
        (x0, x1, y1) = (0.0, 1.0, 1.0);
    }
    let span = (x1 - x0).max(1e-9);
    let pad = 0.04 * span;
    let (x0, x1) = (x0 - pad, x1 + pad);
    let y1 = if y1 > 0.0 { y1 * 1.1 } else { 1.0 };
    let offset = |i: usize| (i as f64 - 0.5 * (series.len() as f64 - 1.0)) * 0.008 * span;
    draw_png(path, (WIDTH_PX, 700), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 26))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, 0.0..y1)
            .map_err(|e| anyhow!("{e}"))?;
        chart.configure_mesh().x_desc(x_label).y_desc(y_label).label_style((FONT, 15)).draw().map_err(|e| anyhow!("{e}"))?;
        for (i, s) in series.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let dx = offset(i);
            let points: Vec<[f64; 4]> = s.points.iter().filter(finite).copied().collect();
            chart
                .draw_series(LineSeries::new(points.iter().map(|p| (p[0] + dx, p[1])), color.stroke_width(2)))
                .map_err(|e| anyhow!("{e}"))?
                .label(s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            chart
                .draw_series(points.iter().map(|p| ErrorBar::new_vertical(p[0] + dx, p[2], p[1], p[3], color.filled(), 8)))
                .map_err(|e| anyhow!("{e}"))?;
        }
        legend(&mut chart)
    })
}

/// A row-major image (`rows × cols` values) as a heat map, row 0 at the top (templates, cochleograms).
pub fn heatmap(path: &Path, title: &str, rows: usize, cols: usize, values: &[f32]) -> Result<()> {
    if rows == 0 || cols == 0 || values.len() != rows * cols {
        return Err(anyhow!("heat map {title}: {} values for {rows} × {cols}", values.len()));
    }
    let (lo, hi) = values.iter().filter(|v| v.is_finite()).fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let span = if hi > lo { hi - lo } else { 1.0 };
    draw_png(path, (WIDTH_PX, 600), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 24))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0..cols, 0..rows)
            .map_err(|e| anyhow!("{e}"))?;
        chart.configure_mesh().disable_mesh().x_desc("column").y_desc("row").label_style((FONT, 14)).draw().map_err(|e| anyhow!("{e}"))?;
        chart
            .draw_series((0..rows).flat_map(|r| (0..cols).map(move |c| (r, c))).map(|(r, c)| {
                let v = values[r * cols + c];
                let t = if v.is_finite() { ((v - lo) / span) as f64 } else { 0.0 };
                Rectangle::new([(c, rows - 1 - r), (c + 1, rows - r)], heat_color(t).filled())
            }))
            .map_err(|e| anyhow!("{e}"))?;
        Ok(())
    })
}

type MapChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

fn map_chart<'a, 'b>(root: &'a DrawingArea<BitMapBackend<'b>, Shift>, title: &str, b: [f64; 4]) -> Result<MapChart<'a, 'b>> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 26))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(b[0]..b[2], b[1]..b[3])
        .map_err(|e| anyhow!("{e}"))?;
    chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").label_style((FONT, 15)).draw().map_err(|e| anyhow!("{e}"))?;
    Ok(chart)
}

fn draw_floor(chart: &mut MapChart, floor: &Floor) -> Result<()> {
    let fill = RGBColor(205, 205, 205);
    chart
        .draw_series(floor.footprints.iter().filter(|f| f.len() >= 3).map(|f| {
            Polygon::new(f.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(), fill.filled())
        }))
        .map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(chart: &mut ChartContext<'a, DB, CT>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| anyhow!("{e}"))
}

/// Blue (0) → yellow → red (1).
pub fn heat_color(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let (r, g, b) = if t < 0.5 {
        let u = t / 0.5;
        (30.0 + u * 225.0, 60.0 + u * 170.0, 200.0 - u * 170.0)
    } else {
        let u = (t - 0.5) / 0.5;
        (255.0, 230.0 - u * 200.0, 30.0)
    };
    RGBColor(r as u8, g as u8, b as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_png(path: &Path) -> bool {
        std::fs::read(path).map(|b| b.starts_with(b"\x89PNG\r\n\x1a\n")).unwrap_or(false)
    }

    #[test]
    fn every_plot_kind_writes_a_png_and_leaves_no_partial_file() {
        let dir = tempfile::tempdir().unwrap();
        let footprints = vec![vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]];
        let floor = Floor { footprints: &footprints, bounds: [0.0, 0.0, 10.0, 5.0] };
        let points = vec![[2.0, 2.0], [5.0, 3.0], [8.0, 2.5]];
        let series = [Series { name: "a", points: &points }];
        let p = |name: &str| dir.path().join(name);
        trajectories(&p("t.png"), "t", &floor, &series).unwrap();
        graph(&p("g.png"), "g", &floor, &points, &[(0, 1), (1, 2), (2, 9)], Some(&[1.0, 2.0, 3.0])).unwrap();
        bars(&p("b.png"), "b", "x", "y", &["a".into(), "b".into()], &[1.0, f64::NAN]).unwrap();
        lines(&p("l.png"), "l", "x", "y", &series, false).unwrap();
        lines(&p("ll.png"), "l", "x", "y", &series, true).unwrap();
        heatmap(&p("h.png"), "h", 2, 3, &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        for name in ["t.png", "g.png", "b.png", "l.png", "ll.png", "h.png"] {
            assert!(is_png(&p(name)), "{name}");
        }
        let leftovers = std::fs::read_dir(dir.path()).unwrap().filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().contains("partial")).count();
        assert_eq!(leftovers, 0);
        assert!(heatmap(&p("bad.png"), "bad", 2, 2, &[0.0; 3]).is_err(), "a shape mismatch is an error");
    }

    #[test]
    fn heat_colour_runs_from_blue_to_red() {
        assert!(heat_color(0.0).2 > heat_color(0.0).0);
        assert_eq!(heat_color(1.0).0, 255);
        assert!(heat_color(1.0).2 < 50);
    }
}
