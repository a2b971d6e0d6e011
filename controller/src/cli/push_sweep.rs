//! `controller push-sweep`: the push-recovery table of the paper's Sec. V-B.

use footfall::experiments::push::{
    cell, dcm_offset, sweep_onset, Cell, Direction, OnsetResult, Situation, SweepConfig,
};
use footfall::settings::WpgSettings;
use indicatif::{ProgressBar, ProgressStyle};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `controller push-sweep`.
#[derive(clap::Args, Debug)]
pub struct PushSweepArgs {
    /// Walking pattern generator settings [default: $FOOTFALL_CONFIG, else the shipped
    /// config/hrp2.toml, built in]
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out/push_sweep")]
    pub out: PathBuf,
    /// Push onsets spread over one gait cycle (1.6 s) after the warm-up walk.
    #[arg(long, default_value_t = 16)]
    pub onsets: usize,
    /// Walking time before the first onset (s).
    #[arg(long, default_value_t = 4.0)]
    pub warmup: f64,
    /// Fallbacks (soft recoveries included) a surviving walk may have, in NMPC samples (times
    /// the re-plannings per sample).
    #[arg(long, default_value_t = 2)]
    pub max_fallbacks: usize,
    /// How far (m) the 5 ms CoP may leave its support region in a surviving walk.
    #[arg(long, default_value_t = 1e-6)]
    pub cop_tolerance: f64,
    /// Force resolution of the bisection (N).
    #[arg(long, default_value_t = 1.0)]
    pub resolution: f64,
    /// Worker threads.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn push_sweep(args: &PushSweepArgs) -> Result<(), String> {
    let (settings, _) = super::load_settings(args.config.as_deref(), None)?;
    let cfg = SweepConfig {
        onsets: args.onsets.max(1),
        warmup: args.warmup,
        max_fallbacks: args.max_fallbacks,
        resolution: args.resolution,
        cop_tolerance: args.cop_tolerance,
        ..Default::default()
    };
    let valid = cfg.warmup.is_finite()
        && cfg.warmup >= 1.0
        && cfg.resolution.is_finite()
        && cfg.resolution > 0.0
        && cfg.cop_tolerance.is_finite()
        && cfg.cop_tolerance >= 0.0;
    if !valid {
        return Err("--warmup must be >= 1 s, --resolution > 0 N and --cop-tolerance >= 0 m".into());
    }
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let jobs: Vec<(Situation, Direction, f64)> = Situation::ALL
        .iter()
        .flat_map(|s| Direction::ALL.iter().map(move |d| (*s, *d)))
        .flat_map(|(s, d)| cfg.onset_times().into_iter().map(move |t| (s, d, t)))
        .collect();
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(jobs.len() as u64) };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} onsets, {msg} trials [{elapsed_precise}<{eta_precise}]")
            .map_err(|e| e.to_string())?,
    );
    let trials = std::sync::atomic::AtomicU64::new(0);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<OnsetResult>> = vec![None; jobs.len()];
    let slots: Vec<std::sync::Mutex<&mut Option<OnsetResult>>> =
        results.iter_mut().map(std::sync::Mutex::new).collect();
    std::thread::scope(|scope| {
        for _ in 0..args.jobs.max(1) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&(s, d, t)) = jobs.get(k) else { break };
                let r = sweep_onset(&settings, s, d, t, &cfg, || {
                    let n = trials.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                    bar.set_message(n.to_string());
                });
                **slots[k].lock().expect("no panics while holding the slot") = Some(r);
                bar.inc(1);
            });
        }
    });
    drop(slots);
    bar.finish_and_clear();
    let results: Vec<OnsetResult> = results.into_iter().map(|r| r.expect("every job ran")).collect();
    let cells: Vec<Cell> = Situation::ALL
        .iter()
        .flat_map(|s| Direction::ALL.iter().map(move |d| (*s, *d)))
        .filter_map(|(s, d)| {
            cell(&results.iter().filter(|r| r.situation == s && r.direction == d).cloned().collect::<Vec<_>>())
        })
        .collect();
    let write = |name: &str, text: String| {
        std::fs::write(args.out.join(name), text).map_err(|e| format!("cannot write {name}: {e}"))
    };
    write("push_table.md", table_md(&cells, &cfg, &settings, trials.into_inner()))?;
    write("push_table.csv", table_csv(&cells))?;
    write("push_onsets.csv", onsets_csv(&results))?;
    plot(&args.out, &results).map_err(|e| format!("cannot plot: {e}"))?;
    print!("{}", table_md(&cells, &cfg, &settings, 0).split("\n\n").nth(1).unwrap_or_default());
    println!("\nwrote {}", args.out.display());
    Ok(())
}

fn paper(c: &Cell) -> String {
    match c.paper {
        Some(p) => format!("{:+.0}", c.direction.sign() * p),
        None => "not given".into(),
    }
}

fn kinds(v: &[(&str, usize)]) -> String {
    v.iter().map(|(k, n)| format!("{k} x{n}")).collect::<Vec<_>>().join(", ")
}

fn table_md(cells: &[Cell], cfg: &SweepConfig, settings: &WpgSettings, trials: u64) -> String {
    let mut s = String::from("# Push recovery (paper Sec. V-B)\n\n");
    s.push_str("| situation | push | paper (N) | Footfall guaranteed (N) | worst onset (s) | DCM offset of the guaranteed push (mm) | Footfall best (N) | best onset (s) | what ends the walk just above the limit (onsets) | the same with any number of fallbacks allowed |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    for c in cells {
        let sg = c.direction.sign();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:+.0} | {:.2} | {:.1} | {:+.0} | {:.2} | {} | {} |",
            c.situation.name(),
            c.direction.name(),
            paper(c),
            sg * c.guaranteed,
            c.worst_onset - cfg.warmup,
            dcm_offset(settings, c.guaranteed, cfg.duration) * 1e3,
            sg * c.best,
            c.best_onset - cfg.warmup,
            kinds(&c.limits),
            kinds(&c.unbounded_limits)
        );
    }
    let _ = write!(
        s,
        "\nForce on the CoM (world frame, robot facing +x) for {:.0} ms, added to the CoM acceleration of the model \
         as in the paper. Guaranteed: survived at every one of {} onsets spread over {:.1} s (one gait cycle) after {:.1} s of walking; \
         best: at the best onset (onset times relative to the first). \
         Survive: CoP in its support region at every 5 ms sample (to {:.0e} m), every landed step reachable and within theta_max, \
         no NaN, at most {} fallbacks (soft recoveries included), and the mean robot-frame velocity over the {:.1} s ending {:.1} s \
         after the onset within max({:.0} %, {:.2} m/s) of the command. Forces scanned in {:.0} N steps from 0 to the first failure \
         (at most {:.0} N), then bisected to {} N. Walking forward: command [0.2, 0, 0]; on the spot: [1e-6, 0, 0] (a zero command stops the walk). \
         Paper: lateral +90 / -45 N, \"roughly the same\" in both situations; on the spot sagittal +-115 N; walking forward -160 to +70 N. \
         Robot mass {} kg, CoP box +-{} x +-{} m.\n",
        cfg.duration * 1e3,
        cfg.onsets,
        cfg.cycle,
        cfg.warmup,
        cfg.cop_tolerance,
        cfg.max_fallbacks,
        cfg.recovery_window,
        cfg.recovery_delay,
        cfg.velocity_rel_tol * 100.0,
        cfg.velocity_abs_tol,
        cfg.coarse_step,
        cfg.force_max,
        cfg.resolution,
        settings.robot.mass,
        settings.support_polygon.half_length,
        settings.support_polygon.half_width,
    );
    let (m, dt) = (settings.robot.mass, settings.timing.replan_period.min(cfg.duration));
    let margin = settings.support_polygon.executed_margin;
    let hl = settings.support_polygon.half_length;
    let hw = settings.support_polygon.half_width;
    let outside: Vec<String> = cells
        .iter()
        .filter(|c| c.paper.is_some_and(|p| p < c.guaranteed || p > c.best))
        .map(|c| format!("{} {}", c.situation.name(), c.direction.name()))
        .collect();
    let outside =
        if outside.is_empty() { "in every cell".to_string() } else { format!("except for {}", outside.join(", ")) };
    let _ = write!(
        s,
        "\n## Reading the table\n\n\
         - Just above the limit, the QP of the first iteration that sees the pushed state is infeasible and the soft recovery \
         (docs/recovery.md) takes over; with more than {} fallbacks the walk counts as lost. Allowed any number of fallbacks (last \
         column), the walk mostly ends with the CoP out of its support polygon (`cop`): the recovery keeps every step in its \
         reachable polygon, and no reachable step captures that state (the hard QP was right).\n\
         - Worst onsets: column 5; `push_onsets.csv` has, for every onset, the support foot, the samples left on it, the \
         limit and what ended the walk just above it.\n\
         - Within one re-planning period (dt = {:.0} ms) the push moves the CoM, and with it the CoP, F dt^2 / (2 m) off the \
         plan while the planned CoM acceleration stays. The executed period's CoP keeps {:.2} mm from its box's edges \
         (`support_polygon.executed_margin`), so within the period the CoP can leave its box from {:.0} N where the plan \
         had it on that margin, and from 2 m half-size / dt^2 = {:.0} N (x) and {:.0} N (y) wherever it had it.\n\
         - The paper gives one value per cell and not its onset; it lies between Footfall's guaranteed and best values {}.\n",
        cfg.max_fallbacks,
        dt * 1e3,
        margin * 1e3,
        2.0 * m * margin / (dt * dt),
        2.0 * m * hl / (dt * dt),
        2.0 * m * hw / (dt * dt),
        outside,
    );
    if trials > 0 {
        let _ = writeln!(s, "\n{trials} trials.");
    }
    s
}

fn table_csv(cells: &[Cell]) -> String {
    let mut s = String::from(
        "situation,direction,paper_n,guaranteed_n,worst_onset_s,best_n,best_onset_s,limits,unbounded_limits\n",
    );
    for c in cells {
        let sg = c.direction.sign();
        let _ = writeln!(
            s,
            "{},{},{},{:.1},{:.2},{:.1},{:.2},{},{}",
            c.situation.key(),
            c.direction.name(),
            c.paper.map(|p| format!("{:.0}", sg * p)).unwrap_or_else(|| "not_given".into()),
            sg * c.guaranteed,
            c.worst_onset,
            sg * c.best,
            c.best_onset,
            c.limits.iter().map(|(k, n)| format!("{k}:{n}")).collect::<Vec<_>>().join(" "),
            c.unbounded_limits.iter().map(|(k, n)| format!("{k}:{n}")).collect::<Vec<_>>().join(" ")
        );
    }
    s
}

fn onsets_csv(results: &[OnsetResult]) -> String {
    let mut s = String::from("situation,direction,onset_s,support,remaining_samples,max_force_n,fallbacks_at_max,first_failing_n,failure,detail,unbounded_failure,unbounded_detail\n");
    for r in results {
        let (side, rem) = r.survived.phase.map(|(s, n)| (s.as_str(), n.to_string())).unwrap_or(("", String::new()));
        let (ff, kind, detail) = match &r.limit {
            Some((f, t)) => {
                let fail = t.failure.as_ref();
                (
                    format!("{f:.1}"),
                    fail.map(|x| x.kind()).unwrap_or(""),
                    fail.map(|x| x.describe(r.onset)).unwrap_or_default(),
                )
            }
            None => (String::new(), "none", String::new()),
        };
        let (ukind, udetail) = match r.unbounded.as_ref().map(|t| t.failure.as_ref()) {
            Some(Some(f)) => (f.kind(), f.describe(r.onset)),
            Some(None) => ("none", String::new()),
            None => ("", String::new()),
        };
        let _ = writeln!(
            s,
            "{},{},{:.2},{},{},{:.1},{},{},{},\"{}\",{},\"{}\"",
            r.situation.key(),
            r.direction.name(),
            r.onset,
            side,
            rem,
            r.max_force,
            r.survived.fallbacks,
            ff,
            kind,
            detail.replace('"', "'"),
            ukind,
            udetail.replace('"', "'")
        );
    }
    s
}

static FONT: &[u8] = include_bytes!("../../../config/fonts/DejaVuSans.ttf");

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, results: &[OnsetResult]) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let t0 = results.iter().map(|r| r.onset).fold(f64::INFINITY, f64::min);
    let t1 = results.iter().map(|r| r.onset).fold(f64::NEG_INFINITY, f64::max).max(t0 + 0.1);
    let fmax = results.iter().map(|r| r.max_force).fold(10.0, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .caption("Largest survivable 100 ms push against its onset", ("sans-serif", 22))
        .build_cartesian_2d((0.0)..(t1 - t0), 0.0..fmax)?;
    chart.configure_mesh().x_desc("onset within the gait cycle (s)").y_desc("force magnitude (N)").draw()?;
    let colors = [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];
    for (si, s) in Situation::ALL.iter().enumerate() {
        for (di, d) in Direction::ALL.iter().enumerate() {
            let pts: Vec<(f64, f64)> = results
                .iter()
                .filter(|r| r.situation == *s && r.direction == *d)
                .map(|r| (r.onset - t0, r.max_force))
                .collect();
            let color = colors[di];
            let style = if si == 0 { color.stroke_width(2) } else { color.mix(0.6).stroke_width(1) };
            let label = format!("{}, {}", s.name(), d.name());
            if si == 0 {
                chart
                    .draw_series(LineSeries::new(pts.clone(), style))?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
                chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, color.filled())))?;
            } else {
                chart.draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style))?.label(label).legend(
                    move |(x, y)| PathElement::new(vec![(x, y), (x + 8, y), (x + 12, y), (x + 20, y)], color.mix(0.6)),
                );
                chart.draw_series(pts.iter().map(|p| Cross::new(*p, 3, color.mix(0.6))))?;
            }
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn plot(dir: &Path, results: &[OnsetResult]) -> DrawResult {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
    let size = (1100, 700);
    let (png_path, svg_path) = (dir.join("push_vs_onset.png"), dir.join("push_vs_onset.svg"));
    {
        let png = BitMapBackend::new(&png_path, size).into_drawing_area();
        draw(png.clone(), results)?;
        png.present()?;
    }
    let svg = SVGBackend::new(&svg_path, size).into_drawing_area();
    draw(svg.clone(), results)?;
    svg.present()?;
    Ok(())
}
