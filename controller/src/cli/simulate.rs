//! `controller simulate`: runs a scenario offline and writes its data and plots.

use footfall::experiments::{run, run_filtered, RunRecord, Scenario, Summary};
use footfall::settings::WpgSettings;
use indicatif::{ProgressBar, ProgressStyle};
use std::fmt::Write as _;
use std::path::Path;

pub fn write_trajectory(rec: &RunRecord) -> String {
    let mut s = String::from("t,com_x,com_y,com_z,com_vx,com_vy,com_ax,com_ay,cop_x,cop_y,lf_x,lf_y,lf_z,lf_yaw,rf_x,rf_y,rf_z,rf_yaw,support\n");
    for o in &rec.samples {
        let _ = write!(s, "{:.3},", o.t);
        for v in o.com.iter().chain(&o.com_vel).chain(&o.com_acc).chain(&o.cop).chain(&o.left).chain(&o.right) {
            let _ = write!(s, "{v:.9},");
        }
        let _ = writeln!(s, "{}", o.support.map(|l| l.as_str()).unwrap_or("double"));
    }
    s
}

pub fn write_steps(rec: &RunRecord) -> String {
    let mut s = String::from("t,side,x,y,yaw,from_x,from_y,from_yaw\n");
    for st in &rec.steps {
        let _ = writeln!(
            s,
            "{:.3},{},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}",
            st.t,
            st.side.as_str(),
            st.pose.x,
            st.pose.y,
            st.pose.yaw,
            st.from.x,
            st.from.y,
            st.from.yaw
        );
    }
    s
}

/// `iterations.csv`; with `timing` false the wall-clock `solve_us` column is left empty.
pub fn write_iterations(rec: &RunRecord, timing: bool) -> String {
    let mut s = String::from(
        "t,mode,status,backend,qp_iterations,solve_us,fallback,safe_mode,remaining,cmd_vx,cmd_vy,cmd_wz\n",
    );
    for it in &rec.iterations {
        let r = &it.report;
        let _ = writeln!(
            s,
            "{:.3},{},{},{},{},{},{},{},{},{},{},{}",
            r.t,
            r.mode.as_str(),
            r.qp_status.as_str(),
            r.backend,
            r.qp_iterations,
            if timing { format!("{:.1}", r.solve_us) } else { String::new() },
            r.fallback.map(|f| f.describe()).unwrap_or_default(),
            r.safe_mode,
            r.remaining,
            it.command[0],
            it.command[1],
            it.command[2]
        );
    }
    s
}

/// What `simulate` shows and writes besides the run itself.
#[derive(Debug, Clone, Copy)]
pub struct SimulateOptions {
    /// A progress bar on the terminal.
    pub progress: bool,
    /// The dynamic filter online on every NMPC iteration (`joints.csv`, `filter_zmp.csv`, `filter.png`/`.svg`).
    pub filter: bool,
    /// Wall-clock solve times in `iterations.csv` and `summary.json`; without them two runs of a
    /// scenario write byte-identical files.
    pub timing: bool,
}

/// Runs `scenario` and writes `trajectory.csv`, `steps.csv`, `iterations.csv`, `summary.json`,
/// `plot.png` and `plot.svg` into `out`, and what `options` asks for.
pub fn simulate(
    settings: &WpgSettings,
    scenario: &Scenario,
    out: &Path,
    options: SimulateOptions,
) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    let SimulateOptions { progress, filter, timing } = options;
    let once_per_sample = if filter { super::filter::once_per_sample(settings) } else { None };
    let settings = match &once_per_sample {
        Some(s) => {
            if progress {
                eprintln!("simulate --filter: the NMPC re-plans once per sample ({} s)", s.timing.sample_period);
            }
            s
        }
        None => settings,
    };
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let total = (scenario.duration / settings.timing.replan_period).round() as u64;
    let bar = if progress { ProgressBar::new(total) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} NMPC iterations ({elapsed})")
            .map_err(|e| e.to_string())?
            .progress_chars("=> "),
    );
    bar.set_message(scenario.name.clone());
    let (rec, filtered) = if filter {
        let mut online = super::filter::online_filter(settings)?;
        let (rec, f) = run_filtered(settings, scenario, &mut online, |_, _| bar.inc(1))?;
        (rec, Some(f))
    } else {
        (run(settings, scenario, |_, _| bar.inc(1))?, None)
    };
    bar.finish();
    for r in &rec.rejected {
        eprintln!("t = {:.2} s: input rejected: {}", r.t, r.what);
    }
    let summary = Summary::of(settings, scenario, &rec);
    std::fs::write(out.join("trajectory.csv"), write_trajectory(&rec))?;
    std::fs::write(out.join("steps.csv"), write_steps(&rec))?;
    std::fs::write(out.join("iterations.csv"), write_iterations(&rec, timing))?;
    let mut summary = serde_json::to_value(&summary)?;
    if !timing {
        for key in ["solve_us_median", "solve_us_p99", "solve_us_max"] {
            summary[key] = serde_json::Value::Null;
        }
    }
    if let Some(f) = filtered {
        super::filter::write_files(out, &f)?;
        super::filter::write_plot(out, &f)?;
        summary["filter"] = serde_json::json!({
            "reinitialise_nmpc": settings.filter.reinitialise_nmpc,
            "zmp_error_before": f.error_before,
            "zmp_error_after": f.error_after,
            "rms_ratio": f.error_after.rms / f.error_before.rms,
            "ik_failures": f.ik_failures,
            "first_ik_failure": f.first_ik_failure,
        });
    }
    std::fs::write(out.join("summary.json"), serde_json::to_string_pretty(&summary)? + "\n")?;
    let obstacles = scenario.obstacles_at(f64::INFINITY);
    super::plot::write_plots(
        out,
        &format!("{}: {}", scenario.name, scenario.description.chars().take(90).collect::<String>()),
        settings,
        &rec,
        &obstacles,
    )?;
    Ok(summary)
}
