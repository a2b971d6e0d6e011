//! `controller run`: the Zenoh controller node, a thin shell around [`footfall::wpg::Wpg`].
//!
//! - [`inputs`]: callbacks decode, check and store the newest message of each topic;
//! - [`control`]: one NMPC iteration (command source, obstacle set, step);
//! - [`pursuit`]: goal and waypoint pursuit law;
//! - [`clock`]: real-time or lockstep pacing;
//! - [`publish`]: message mapping and the publisher thread.
//!
//! Threads: Zenoh's (callbacks only store), the control loop (this function's thread), the
//! publisher (the only one calling `put`), and a signal watcher.

mod clock;
mod control;
mod inputs;
mod publish;
mod pursuit;

use footfall::wpg::{InitialState, Wpg};
use footfall_link::Topic;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::sample::Sample;
use zenoh::Wait;

use clock::Pacer;
use control::{ControlSettings, Controller};
use inputs::Inputs;
use publish::{NodeCounters, Outbox, SolveTimes};
use pursuit::Gains;

/// Arguments of `controller run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub zenoh: footfall_link::ZenohArgs,
    /// Walking pattern generator settings [default: $FOOTFALL_CONFIG, else the shipped
    /// config/hrp2.toml, built in]
    #[arg(long = "config", id = "wpg_config", value_name = "FILE")]
    pub wpg_config: Option<PathBuf>,
    /// Run one NMPC iteration per message on `clock` instead of in real time.
    #[arg(long)]
    pub lockstep: bool,
    /// Without velocity command, waypoints or goal for this long, command zero (stop).
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0)]
    pub command_timeout: f64,
    /// Without a measured state from the robot (`measured`) for this long, or before the first,
    /// command zero (stop) whatever the inputs say; walk on when it comes back. Meant for real
    /// time: in lockstep on the robot's own clock, a robot that stops also stops time.
    #[arg(long, value_name = "SECONDS")]
    pub robot_timeout: Option<f64>,
    /// Stop after this much simulated time.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Initial stance: feet side by side around (X, Y), facing YAW.
    #[arg(long, num_args = 3, value_names = ["X", "Y", "YAW"], allow_negative_numbers = true, default_values_t = [0.0, 0.0, 0.0])]
    pub start: Vec<f64>,
    /// Time budget of one NMPC iteration (inputs, solve, filter, outputs); longer is a deadline
    /// miss [default: 5, with --filter 50: it plans and filters a whole 0.1 s sample]
    #[arg(long, value_name = "MS")]
    pub budget_ms: Option<f64>,
    /// In real time, an iteration's 5 ms samples (`state`, `joints`) go out this long after it
    /// starts, paced by the publisher thread, so that they keep their pace however long it takes
    /// within this delay; commands take effect this much later [default: 0, with --filter the
    /// budget]
    #[arg(long, value_name = "MS")]
    pub output_delay_ms: Option<f64>,
    /// Obstacles whose edge is within this distance of the robot are given to the NMPC (m).
    #[arg(long, value_name = "METRES", default_value_t = 3.0)]
    pub obstacle_reach: f64,
    /// Goal reached within this distance (m).
    #[arg(long, value_name = "METRES", default_value_t = 0.1)]
    pub goal_tolerance: f64,
    /// Goal reached within this heading error (rad).
    #[arg(long, value_name = "RAD", default_value_t = 0.1)]
    pub yaw_tolerance: f64,
    /// Subscribe to `cmd/push`: horizontal forces on the pattern generator's own model (the
    /// LIPM), for push-recovery tests and demos; off on a robot.
    #[arg(long)]
    pub pushes: bool,
    /// Run the dynamic filter (Sec. IV) online on every NMPC iteration and publish its
    /// whole-body joint references on `joints`, one per 5 ms sample; the NMPC then re-plans once
    /// per sample (`timing.sample_period`).
    #[arg(long)]
    pub filter: bool,
}

fn positive(name: &str, v: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("--{name} must be a positive number, got {v}"))
    }
}

/// Raises `stop` on SIGINT or SIGTERM ([`footfall_link::signal::shutdown_signal`] on a thread of
/// its own; returns once the handlers are installed).
fn watch_signals(stop: Arc<AtomicBool>) -> Result<(), String> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot build the signal runtime: {e}"))?;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            rt.block_on(async move {
                match footfall_link::signal::shutdown_signal() {
                    Ok(signal) => {
                        let _ = ready_tx.send(Ok(()));
                        signal.await;
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.to_string()));
                        return;
                    }
                }
                stop.store(true, Ordering::Relaxed);
            })
        })
        .map_err(|e| format!("cannot start the signal thread: {e}"))?;
    ready_rx.recv().map_err(|e| e.to_string())?.map_err(|e| format!("cannot install signal handlers: {e}"))
}

pub fn run(args: RunArgs) -> Result<(), String> {
    let command_timeout = positive("command-timeout", args.command_timeout)?;
    let budget_ms = positive("budget-ms", args.budget_ms.unwrap_or(if args.filter { 50.0 } else { 5.0 }))?;
    let budget = Duration::from_secs_f64(budget_ms / 1e3);
    let delay_ms = args.output_delay_ms.unwrap_or(if args.filter { budget_ms } else { 0.0 });
    if !(0.0..=1000.0).contains(&delay_ms) {
        return Err(format!("--output-delay-ms must be within [0, 1000], got {delay_ms}"));
    }
    let output_delay = Duration::from_secs_f64(delay_ms / 1e3);
    let obstacle_reach = positive("obstacle-reach", args.obstacle_reach)?;
    let gains = Gains {
        position_tolerance: positive("goal-tolerance", args.goal_tolerance)?,
        yaw_tolerance: positive("yaw-tolerance", args.yaw_tolerance)?,
        ..Gains::default()
    };
    if let Some(d) = args.duration {
        positive("duration", d)?;
    }
    let robot_timeout = args.robot_timeout.map(|t| positive("robot-timeout", t)).transpose()?;
    let [x, y, yaw] = [args.start[0], args.start[1], args.start[2]];
    if ![x, y, yaw].iter().all(|v| v.is_finite()) {
        return Err("--start must be finite".into());
    }
    let (mut settings, source) = crate::cli::load_settings(args.wpg_config.as_deref(), None)?;
    eprintln!("controller: settings from {source}");
    if args.filter {
        if let Some(s) = crate::cli::filter::once_per_sample(&settings) {
            eprintln!("controller --filter: the NMPC re-plans once per sample ({} s)", s.timing.sample_period);
            settings = s;
        }
    }
    let stance = InitialState::standing(x, y, yaw, settings.robot.feet_distance);
    let period = Duration::from_secs_f64(settings.timing.replan_period);
    let dt = Duration::from_secs_f64(settings.timing.control_period);
    let mut filter = match args.filter {
        true => Some(crate::cli::filter::online_filter(&settings).map_err(|e| format!("--filter: {e}"))?),
        false => None,
    };
    let wpg = Wpg::new(settings, stance).map_err(|e| e.to_string())?;
    let mut ctl = Controller::new(wpg, ControlSettings { command_timeout, obstacle_reach, gains, robot_timeout });

    let stop = Arc::new(AtomicBool::new(false));
    watch_signals(stop.clone())?;
    let (tick_tx, tick_rx) = std::sync::mpsc::sync_channel(4096);
    let inputs = Arc::new(Inputs::new(ctl.limits(), args.lockstep.then_some(tick_tx)));
    let mut pacer = if args.lockstep { Pacer::lockstep(tick_rx) } else { Pacer::real_time(period) };

    let zenoh = &args.zenoh;
    let session = zenoh.open_blocking().map_err(|e| e.to_string())?;
    let mut subscribers = Vec::new();
    let mut topics = vec![Topic::VelocityCommand, Topic::Goal, Topic::Waypoints, Topic::ObstacleMap, Topic::Clock];
    if args.pushes {
        topics.push(Topic::Push);
    }
    let feedback = ctl.wpg.settings().feedback.enabled();
    if feedback || robot_timeout.is_some() {
        topics.push(Topic::Measured);
    }
    for topic in topics {
        let key = zenoh.key(topic);
        let inputs = inputs.clone();
        let sub = session
            .declare_subscriber(key.clone())
            .callback(move |s: Sample| inputs.on_sample(topic, s.key_expr().as_str(), &s.payload().to_bytes()))
            .wait()
            .map_err(|e| format!("cannot subscribe to {key}: {e}"))?;
        subscribers.push(sub);
    }
    let alive = footfall_link::controller_token(&zenoh.robot);
    let token =
        session.liveliness().declare_token(alive.clone()).wait().map_err(|e| format!("cannot declare {alive}: {e}"))?;
    let mut out = Outbox::start(&session, &zenoh.robot, args.lockstep)?;
    eprintln!(
        "controller: robot {} at ({x}, {y}, {yaw}), {} mode, budget {budget_ms} ms{}, command timeout {command_timeout} s, {}, liveliness {alive}",
        zenoh.robot,
        if args.lockstep { "lockstep" } else { "real-time" },
        if args.lockstep || delay_ms == 0.0 { String::new() } else { format!(", samples out {delay_ms} ms after each iteration starts") },
        robot_timeout.map_or("measured state not required".into(), |t| format!("robot timeout {t} s"))
    );

    let mut solve = SolveTimes::new();
    let mut node = NodeCounters::default();
    let mut worst = Duration::ZERO;
    let started = Instant::now();
    while let Some(due) = pacer.next_iteration(&stop, &inputs) {
        if args.duration.is_some_and(|d| ctl.wpg.time() >= d - 1e-9) {
            break;
        }
        let began = Instant::now();
        let report = ctl.iterate(&inputs);
        solve.push(report.solve_us);
        if ctl.take_restood() {
            if let Some(f) = filter.as_mut() {
                f.reset();
            }
        }
        // The filter's joint references of this period, or none (fallen, or the filter failed).
        let filtered = match filter.as_mut() {
            Some(f) if ctl.wpg.mode() != footfall::wpg::Mode::Fallen => match f.update(&mut ctl.wpg) {
                Ok(()) => Some(&*f),
                Err(e) => {
                    node.filter_failures += 1;
                    inputs.log.log(|| format!("dynamic filter failed, no joint references this period: {e}"));
                    None
                }
            },
            _ => None,
        };
        node.rejected_messages = inputs.rejected();
        let seq = out.next_seq(Topic::FootstepPlan);
        out.send(&publish::footsteps(&ctl.wpg, &report, seq));
        // Once fallen, no more references for the robot to track (state and diagnostics go on).
        if ctl.wpg.mode() != footfall::wpg::Mode::Fallen {
            let seq = out.next_seq(Topic::Trajectory);
            out.send(&publish::trajectory(&ctl.wpg, &report, seq));
        }
        let elapsed = began.elapsed();
        worst = worst.max(elapsed);
        if elapsed > budget {
            node.deadline_misses += 1;
        }
        let seq = out.next_seq(Topic::Diagnostics);
        out.send(&publish::diagnostics(&ctl.wpg, &report, solve.quantiles(), node, &ctl.last_fallback, seq));
        // The CoM reference the robot tracks this period: the filter's corrected CoM, or the
        // generator's own.
        if feedback {
            match filtered {
                Some(f) => {
                    let (fo, refs) = (f.output(), f.reference());
                    let k = f.kept().min(fo.corrected_com.len());
                    ctl.set_tracked((0..k).map(|i| {
                        let (c, v) = (fo.corrected_com[i], fo.corrected_com_vel[i]);
                        (refs[i].t, [c[0], c[1]], [v[0], v[1]])
                    }));
                }
                None => ctl.track_output(),
            }
        }
        let mode = ctl.wpg.reported_mode().as_str();
        let samples = ctl.wpg.output();
        // In real time each sample is due `output_delay` after the iteration's start plus its
        // offset in the period, and the publisher thread holds it until then; in lockstep all go now.
        for (i, s) in samples.iter().enumerate() {
            let at = (!args.lockstep).then(|| due + output_delay + dt * i as u32);
            let seq = out.next_seq(Topic::State);
            out.send_at(&publish::state(s, mode, seq), at);
            if let Some(f) = filtered.filter(|f| i < f.kept()) {
                let seq = out.next_seq(Topic::Joints);
                out.send_at(&publish::joints(f, i, seq), at);
            }
        }
    }

    for s in subscribers {
        let _ = s.undeclare().wait();
    }
    let _ = token.undeclare().wait();
    out.finish();
    let _ = session.close().wait();

    let c = ctl.wpg.counters().clone();
    let (median, p99) = solve.quantiles();
    let r = ctl.robot();
    println!(
        "controller stopped after {:.1} s simulated ({:.1} s wall): {} iterations, solve median {:.0} us p99 {:.0} us, worst iteration {:.1} ms",
        ctl.wpg.time(),
        started.elapsed().as_secs_f64(),
        c.iterations,
        median,
        p99,
        worst.as_secs_f64() * 1e3
    );
    println!(
        "  measured-state feedback: {} taken ({} re-initialisations, largest CoM error {:.1} mm), {} refused",
        ctl.feedback.applied,
        ctl.feedback.reinitialised,
        ctl.feedback.largest_error * 1e3,
        ctl.feedback.refused
    );
    println!(
        "  fallbacks {}, QP failures {}, deadline misses {} (budget {:.1} ms), schedule resyncs {}, dynamic filter failures {}",
        c.fallbacks,
        c.qp_failures,
        node.deadline_misses,
        budget_ms,
        pacer.resyncs(),
        node.filter_failures
    );
    println!(
        "  messages accepted {}, rejected {} (+{} obstacle sets refused), command timeouts {}, robot timeouts {}, new stances from the robot {}, publications dropped {} refused {} failed {}",
        inputs.received(),
        inputs.rejected(),
        ctl.refused_obstacle_sets,
        ctl.timeouts,
        ctl.robot_timeouts,
        ctl.restands,
        out.dropped.load(Ordering::Relaxed),
        out.refused,
        out.failed.load(Ordering::Relaxed)
    );
    let goal = ctl.goal().map(|g| format!(", goal ({:.3}, {:.3}, {:.3})", g.x, g.y, g.yaw)).unwrap_or_default();
    let fall = ctl.wpg.fall().map(|f| format!(" (fell at {:.3} s: {})", f.t, f.reason.describe())).unwrap_or_default();
    println!(
        "  final pose ({:.3}, {:.3}, {:.3}), mode {}{fall}, last command source {}{goal}, pushes {}",
        r.x,
        r.y,
        r.yaw,
        ctl.wpg.reported_mode().as_str(),
        ctl.source.as_str(),
        ctl.pushes
    );
    Ok(())
}
