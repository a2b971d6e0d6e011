//! `controller simulate --filter`: the dynamic filter of Sec. IV online over the run, its joint
//! trajectory, the multi-body ZMP before and after correction, and the paper's Fig. 6.

use footfall::experiments::FilteredRun;
use footfall::filter::online::OnlineFilter;
use footfall::filter::FilterSettings;
use footfall::multibody::Robot;
use footfall::settings::WpgSettings;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// The online filter with the multi-body model `[robot] name` names, in its nominal posture at
/// the configuration's CoM height and feet distance.
pub fn online_filter(settings: &WpgSettings) -> Result<OnlineFilter, String> {
    let robot = Robot::from_settings(&settings.robot).map_err(|e| e.to_string())?;
    let base = FilterSettings { legs: robot.legs, initial_posture: Some(robot.posture), ..FilterSettings::default() };
    OnlineFilter::new(robot.model, settings, base).map_err(|e| e.to_string())
}

/// The settings the online filter runs with: it filters whole NMPC samples of the plan (a few
/// ms per update: too much for every 5 ms), so with it the NMPC re-plans once per sample
/// whatever `timing.replan_period` says. `None` when `settings` already do.
pub fn once_per_sample(settings: &WpgSettings) -> Option<WpgSettings> {
    (settings.timing.replans_per_sample() != 1).then(|| {
        let mut s = settings.clone();
        s.timing.replan_period = s.timing.sample_period;
        s
    })
}

/// Writes `joints.csv` (q and qdot per 5 ms, named) and `filter_zmp.csv`.
pub fn write_files(dir: &Path, f: &FilteredRun) -> std::io::Result<()> {
    let mut s = String::from("t,base_x,base_y,base_z,base_qx,base_qy,base_qz,base_qw");
    for n in &f.joint_names {
        let _ = write!(s, ",{n}");
    }
    for c in ["base_vx", "base_vy", "base_vz", "base_wx", "base_wy", "base_wz"] {
        let _ = write!(s, ",{c}");
    }
    for n in &f.joint_names {
        let _ = write!(s, ",{n}_dot");
    }
    s.push('\n');
    for (k, t) in f.t.iter().enumerate() {
        let _ = write!(s, "{t:.3}");
        for v in f.q[k].iter().chain(f.qdot[k].iter()) {
            let _ = write!(s, ",{v:.9}");
        }
        s.push('\n');
    }
    std::fs::write(dir.join("joints.csv"), s)?;
    let mut z = String::from(
        "t,zmp_ref_x,zmp_ref_y,zmp_mb_x,zmp_mb_y,zmp_mb_filtered_x,zmp_mb_filtered_y,com_filtered_x,com_filtered_y\n",
    );
    for k in 0..f.t.len() {
        let (r, b, a, c) = (f.zmp_ref[k], f.zmp_before[k], f.zmp_after[k], f.corrected_com[k]);
        let _ = writeln!(
            z,
            "{:.3},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}",
            f.t[k], r[0], r[1], b[0], b[1], a[0], a[1], c[0], c[1]
        );
    }
    std::fs::write(dir.join("filter_zmp.csv"), z)
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, f: &FilteredRun) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let title = format!(
        "Dynamic filter (Fig. 6): ZMP error RMS {:.1} -> {:.1} mm, max {:.1} -> {:.1} mm",
        f.error_before.rms * 1e3,
        f.error_after.rms * 1e3,
        f.error_before.max * 1e3,
        f.error_after.max * 1e3
    );
    let root = root.titled(&title, ("sans-serif", 20))?;
    let areas = root.split_evenly((2, 1));
    // A few steps, as in the paper's figure; the CSV has the whole run.
    let (t0, t1) = (2.0f64.min(f.t.first().copied().unwrap_or(0.0) + 2.0), 6.0);
    let idx: Vec<usize> = (0..f.t.len()).filter(|&k| f.t[k] >= t0 && f.t[k] <= t1).collect();
    for (area, axis) in areas.iter().zip([0usize, 1]) {
        let all = idx.iter().flat_map(|&k| [f.zmp_ref[k][axis], f.zmp_before[k][axis], f.zmp_after[k][axis]]);
        let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(t0..t1, (lo - 0.01)..(hi + 0.01))?;
        chart.configure_mesh().x_desc("t (s)").y_desc(if axis == 0 { "ZMP x (m)" } else { "ZMP y (m)" }).draw()?;
        let series: [(&[[f64; 2]], RGBColor, &str); 3] = [
            (&f.zmp_ref, BLUE, "reference (pattern generator)"),
            (&f.zmp_before, RED, "multi-body"),
            (&f.zmp_after, RGBColor(0, 150, 0), "multi-body after filtering"),
        ];
        for (data, color, label) in series {
            chart
                .draw_series(LineSeries::new(idx.iter().map(|&k| (f.t[k], data[k][axis])), color.stroke_width(2)))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    }
    Ok(())
}

/// Writes `filter.png` and `filter.svg`.
pub fn write_plot(dir: &Path, f: &FilteredRun) -> DrawResult {
    super::plot::register_font();
    let (png, svg) = (dir.join("filter.png"), dir.join("filter.svg"));
    {
        let root = BitMapBackend::new(&png, (1400, 900)).into_drawing_area();
        draw(root.clone(), f)?;
        root.present()?;
    }
    let root = SVGBackend::new(&svg, (1400, 900)).into_drawing_area();
    draw(root.clone(), f)?;
    root.present()?;
    Ok(())
}
