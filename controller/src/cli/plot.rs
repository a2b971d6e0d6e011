//! Plots of a run: a top view like the paper's Fig. 8 and the CoP against its support region.

use footfall::experiments::{support_region, RunRecord};
use footfall::geometry::Pose2;
use footfall::obstacles::Obstacle;
use footfall::settings::WpgSettings;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

static FONT: &[u8] = include_bytes!("../../../config/fonts/DejaVuSans.ttf");

pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn foot_outline(settings: &WpgSettings, p: Pose2) -> Vec<(f64, f64)> {
    let (hl, hw) = (settings.robot.foot_length / 2.0, settings.robot.foot_width / 2.0);
    [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw], [hl, hw]]
        .iter()
        .map(|v| {
            let w = p.to_world(*v);
            (w[0], w[1])
        })
        .collect()
}

fn circle(o: &Obstacle, r: f64) -> Vec<(f64, f64)> {
    (0..=72)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 72.0;
            (o.x + r * a.cos(), o.y + r * a.sin())
        })
        .collect()
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    settings: &WpgSettings,
    rec: &RunRecord,
    obstacles: &[Obstacle],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 22))?;
    let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 as f64 * 0.62);
    let margin = settings.obstacles.security_margin;
    // Bounds of the top view.
    let mut xs: Vec<f64> = rec.samples.iter().flat_map(|s| [s.com[0], s.left[0], s.right[0]]).collect();
    let mut ys: Vec<f64> = rec.samples.iter().flat_map(|s| [s.com[1], s.left[1], s.right[1]]).collect();
    for o in obstacles {
        xs.extend([o.x - o.radius - margin, o.x + o.radius + margin]);
        ys.extend([o.y - o.radius - margin, o.y + o.radius + margin]);
    }
    let lo = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min) - 0.3;
    let hi = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max) + 0.3;
    let (x0, x1, y0, y1) = (lo(&xs), hi(&xs), lo(&ys), hi(&ys));
    // Equal scale on both axes.
    let (w, h) = top.dim_in_pixel();
    let span = ((x1 - x0) / w as f64).max((y1 - y0) / h as f64);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (hx, hy) = (span * w as f64 / 2.0, span * h as f64 / 2.0);
    let mut chart = ChartBuilder::on(&top)
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .caption("top view", ("sans-serif", 16))
        .build_cartesian_2d((cx - hx)..(cx + hx), (cy - hy)..(cy + hy))?;
    chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").draw()?;
    for o in obstacles {
        chart.draw_series(std::iter::once(Polygon::new(circle(o, o.radius), RED.mix(0.5).filled())))?;
        chart.draw_series(LineSeries::new(circle(o, o.radius + margin), GREEN.stroke_width(2)))?;
    }
    if let Some((l, r)) = rec.initial {
        for p in [l, r] {
            chart.draw_series(std::iter::once(PathElement::new(foot_outline(settings, p), BLACK.mix(0.5))))?;
        }
    }
    for st in &rec.steps {
        let color = if st.side == footfall::geometry::Side::Left { BLUE } else { MAGENTA };
        chart.draw_series(std::iter::once(PathElement::new(foot_outline(settings, st.pose), color.stroke_width(1))))?;
    }
    chart
        .draw_series(LineSeries::new(rec.samples.iter().map(|s| (s.com[0], s.com[1])), BLACK.stroke_width(2)))?
        .label("CoM")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            rec.samples.iter().map(|s| (s.cop[0], s.cop[1])),
            RGBColor(230, 120, 0).stroke_width(1),
        ))?
        .label("CoP")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(230, 120, 0)));
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    // CoP against the support region over time.
    let (left, right) = bottom.split_horizontally(bottom.dim_in_pixel().0 / 2);
    let t_end = rec.samples.last().map(|s| s.t).unwrap_or(1.0);
    for (area, axis, name) in [(left, 0usize, "x"), (right, 1usize, "y")] {
        let bounds: Vec<(f64, f64, f64)> = rec
            .samples
            .iter()
            .map(|s| {
                let poly = support_region(settings, s);
                let v: Vec<f64> = poly.vertices().iter().map(|p| p[axis]).collect();
                (
                    s.t,
                    v.iter().copied().fold(f64::INFINITY, f64::min),
                    v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                )
            })
            .collect();
        let lo = bounds.iter().map(|b| b.1).fold(f64::INFINITY, f64::min) - 0.05;
        let hi = bounds.iter().map(|b| b.2).fold(f64::NEG_INFINITY, f64::max) + 0.05;
        let mut chart = ChartBuilder::on(&area)
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .caption(format!("CoP {name} and its support region"), ("sans-serif", 16))
            .build_cartesian_2d(0.0..t_end, lo..hi)?;
        chart.configure_mesh().x_desc("t (s)").y_desc(format!("{name} (m)")).draw()?;
        chart
            .draw_series(LineSeries::new(bounds.iter().map(|b| (b.0, b.1)), GREEN.stroke_width(1)))?
            .label("support bounds")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
        chart.draw_series(LineSeries::new(bounds.iter().map(|b| (b.0, b.2)), GREEN.stroke_width(1)))?;
        chart
            .draw_series(LineSeries::new(
                rec.samples.iter().map(|s| (s.t, s.cop[axis])),
                RGBColor(230, 120, 0).stroke_width(1),
            ))?
            .label("CoP")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(230, 120, 0)));
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    }
    Ok(())
}

/// Writes `plot.png` and `plot.svg` into `dir`.
pub fn write_plots(
    dir: &Path,
    title: &str,
    settings: &WpgSettings,
    rec: &RunRecord,
    obstacles: &[Obstacle],
) -> DrawResult {
    register_font();
    let size = (1200, 1100);
    let (png_path, svg_path) = (dir.join("plot.png"), dir.join("plot.svg"));
    {
        let png = BitMapBackend::new(&png_path, size).into_drawing_area();
        draw(png.clone(), title, settings, rec, obstacles)?;
        png.present()?;
    }
    let svg = SVGBackend::new(&svg_path, size).into_drawing_area();
    draw(svg.clone(), title, settings, rec, obstacles)?;
    svg.present()?;
    Ok(())
}
