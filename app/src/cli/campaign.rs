//! `vader sim --trials N`: a simulation campaign of the whole harvest loop, headless in
//! simulated time, with a progress bar; prints a table like the paper's and writes every trial
//! (CSV or JSON), a PNG of success by position along the row, optionally a JSON report and a
//! recording of every trial (`--record`, [`super::campaign_record`]).
//! `vader sim --replay SEED` runs one trial again from the seed in its record, printing what
//! the harvester did.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use vader_core::harvest::{Event, HarvestOptions, TargetRule};
use vader_core::plant::PlantMap;
use vader_core::robot::Rig;
use vader_drivers::sim::campaign::{
    CampaignSummary, FailureCount, NoiseModel, Oracle, Oracles, PerceptionMode, TrialDevices,
    TrialRecord, TrialSetup, Worker, paper_scene, run_campaign, run_trial, summarise, unwatched,
};
use vader_drivers::sim::{SharedWorld, SimConfig};

use super::campaign_record::CampaignRecording;
use super::exit;
use super::perception;
use super::plot;
use crate::live::LiveServer;

/// How far above the fitted fruit's top `--blind-cuts` cuts, m: the peduncle leaves the top
/// along the axis and is 3 cm long or more.
const BLIND_CUT_HEIGHT: f64 = 0.012;

/// Where estimates come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PerceptionArg {
    /// Ground truth plus the paper's Gaussian noise.
    Noise,
    /// The real pipeline (segmentation, pose estimation) on rendered frames.
    Full,
}

/// The target rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RuleArg {
    /// Closest to the workspace centre (the paper).
    Centre,
    /// Highest first (the VADER code).
    Highest,
}

impl RuleArg {
    /// The harvester's rule.
    pub fn rule(self) -> TargetRule {
        match self {
            RuleArg::Centre => TargetRule::Centre,
            RuleArg::Highest => TargetRule::Highest,
        }
    }
}

/// How every trial is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// One row per pepper.
    Csv,
    /// Every trial record.
    Json,
}

/// The campaign's options (`vader sim --trials N ...`).
#[derive(Debug, Clone, Args)]
pub struct CampaignArgs {
    /// Run this many randomised trials.
    #[arg(long, value_name = "N")]
    pub trials: Option<usize>,
    /// Run one trial again from the seed in its record.
    #[arg(long, value_name = "TRIAL_SEED", conflicts_with = "trials")]
    pub replay: Option<u64>,
    /// Campaign seed; trial i's seed derives from it.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where the pepper estimates come from.
    #[arg(long, value_enum, default_value_t = PerceptionArg::Noise)]
    pub perception: PerceptionArg,
    /// Worker threads (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Peppers per scene.
    #[arg(long, default_value_t = 1)]
    pub peppers: usize,
    /// Which reachable pepper goes first.
    #[arg(long, value_enum, default_value_t = RuleArg::Centre)]
    pub rule: RuleArg,
    /// Folder for the trials file and the figure.
    #[arg(long, value_name = "DIR", default_value = "campaign")]
    pub out: PathBuf,
    /// Format of the trials file (DIR/trials.csv or DIR/trials.json).
    #[arg(long, value_enum, default_value_t = FormatArg::Csv)]
    pub format: FormatArg,
    /// Also write the summary and every trial as JSON here.
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<PathBuf>,
    /// Segmentation model for full perception (default: assets/models/pepper_seg.onnx).
    #[arg(long, value_name = "M.onnx")]
    pub model: Option<PathBuf>,
    /// The peduncle model run on a crop around each fruit, the paper's two-stage set-up
    /// (default: assets/models/peduncle_seg.onnx with the shipped model, else the segmentation
    /// model, trained on such crops too).
    #[arg(long, value_name = "M.onnx")]
    pub peduncle_model: Option<PathBuf>,
    /// Find peduncles on the whole frame only, without the crop stage.
    #[arg(long, conflicts_with = "peduncle_model")]
    pub single_stage: bool,
    /// Measuring aids for full perception: the simulator's truth stands in for these stages
    /// (comma-separated: depth, fruit-masks, peduncle-masks, stem-masks, fine-pose,
    /// coarse-pose, plant), reported as such. With --ladder, the rungs to add, in this order.
    #[arg(long, value_name = "STAGES", value_delimiter = ',', value_parser = oracle_parser())]
    pub truth: Vec<Oracle>,
    /// Run the truth ladder on the same seeds: noise mode, the product, then the product with
    /// one more stage made true at each rung (--truth's, else all in pipeline order), and print
    /// one table of them (each rung's trials under DIR/ladder/).
    #[arg(long, conflicts_with_all = ["replay", "hil", "record", "foxglove_listen"])]
    pub ladder: bool,
    /// Plan without the perceived plant (to measure what it saves).
    #[arg(long)]
    pub no_perceived_plant: bool,
    /// Cut a pepper whose peduncle no look saw on its fitted axis, 12 mm above the fruit,
    /// instead of skipping it (the default leaves that cut to an operator, and a campaign has
    /// none).
    #[arg(long)]
    pub blind_cuts: bool,
    /// The perceived plant's cell size, m (default 0.01).
    #[arg(long, value_name = "M")]
    pub plant_cell: Option<f64>,
    /// The perceived plant's margin round each run of cells, m (default 0.004).
    #[arg(long, value_name = "M")]
    pub plant_margin: Option<f64>,
    /// How far behind a seen stem surface the perceived plant extends it, m (default 0)
    #[arg(long, value_name = "M")]
    pub plant_thickness: Option<f64>,
    /// Record every trial into this MCAP file, end to end, for `vader review` and `vader
    /// export`.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Run every trial through the hardware-in-the-loop rig: its world served behind the real
    /// devices' protocols, the harvester on the real drivers (the wall's clock, no platform,
    /// the cameras streamed) in real time. Needs full perception; one job unless --jobs.
    #[arg(long)]
    pub hil: bool,
    /// Give the harvester no platform, as on a rig without a platform driver (what --hil
    /// does), to compare with a HIL campaign on the same seeds.
    #[arg(long)]
    pub no_platform: bool,
    /// Serve the campaign live to Foxglove on this address (HOST:PORT, or a port on loopback):
    /// every channel a recording holds, each trial as it is written.
    #[arg(long, value_name = "ADDR", value_parser = crate::live::listen_addr)]
    pub foxglove_listen: Option<std::net::SocketAddr>,
}

/// The parser of `--truth`'s stages, by their labels.
fn oracle_parser() -> impl clap::builder::TypedValueParser<Value = Oracle> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(Oracle::LADDER.map(Oracle::label))
        .map(|label| Oracle::from_label(&label).expect("one of the possible values"))
}

/// The JSON report: the summary, how the campaign was run, and every trial.
#[derive(Serialize)]
struct Report<'a> {
    seed: u64,
    perception: &'a str,
    jobs: usize,
    peppers_per_scene: usize,
    machine: String,
    wall_time: f64,
    summary: &'a CampaignSummary,
    trials: &'a [TrialRecord],
}

/// The setup every trial of the campaign shares.
pub(super) fn setup(rig: &Rig, args: &CampaignArgs, model: PathBuf) -> Result<TrialSetup> {
    if args.peppers == 0 {
        bail!("--peppers must be at least 1");
    }
    let mut perception = perception_mode(
        args.perception,
        model,
        args.peduncle_model.clone(),
        args.single_stage,
    )?;
    match &mut perception {
        PerceptionMode::Full { oracles, .. } => *oracles = Oracles::of(&args.truth),
        PerceptionMode::Noise(_) if !args.truth.is_empty() => {
            bail!("--truth needs --perception full")
        }
        PerceptionMode::Noise(_) => {}
    }
    let mut harvest = HarvestOptions {
        rule: args.rule.rule(),
        perceived_plant: !args.no_perceived_plant,
        // Nobody watches a campaign: a target whose attempts are spent is skipped at once
        // (and counted as a help request).
        help_timeout: Some(0.0),
        blind_cut_height: args.blind_cuts.then_some(BLIND_CUT_HEIGHT),
        ..HarvestOptions::default()
    };
    let plant = &mut harvest.plant;
    for (value, field) in [
        (args.plant_cell, &mut plant.cell),
        (args.plant_margin, &mut plant.margin),
        (args.plant_thickness, &mut plant.thickness),
    ] {
        if let Some(v) = value {
            *field = v;
        }
    }
    // Refused here with the map's own message rather than in every trial.
    PlantMap::new(harvest.plant).context("the perceived plant's options")?;
    if args.hil && args.perception == PerceptionArg::Noise {
        bail!("--hil needs --perception full: noise perception reads the simulator's truth");
    }
    if args.hil && !args.truth.is_empty() {
        bail!("--hil and --truth: the rig's cameras stream no truth");
    }
    let mut setup = TrialSetup::new(
        rig.clone(),
        paper_scene(args.peppers),
        SimConfig::default(),
        harvest,
        perception,
    );
    setup.devices = match args.hil {
        true => TrialDevices::HilRig,
        false => TrialDevices::InProcess {
            platform: !args.no_platform,
        },
    };
    Ok(setup)
}

/// The perception of `arg`: for full perception, `model` on the frame and the peduncle model
/// ([`perception::crop_model`]) on crops unless `single_stage`; both must exist.
pub fn perception_mode(
    arg: PerceptionArg,
    model: PathBuf,
    peduncle_model: Option<PathBuf>,
    single_stage: bool,
) -> Result<PerceptionMode> {
    Ok(match arg {
        PerceptionArg::Noise => PerceptionMode::Noise(NoiseModel::default()),
        PerceptionArg::Full => {
            let peduncle_model =
                (!single_stage).then(|| perception::crop_model(&model, peduncle_model));
            for path in std::iter::once(&model).chain(&peduncle_model) {
                if !path.is_file() {
                    bail!("model {} not found", path.display());
                }
            }
            PerceptionMode::Full {
                model,
                peduncle_model,
                oracles: Oracles::NONE,
            }
        }
    })
}

/// A progress bar over `trials` trials, named `what`.
pub(super) fn progress_bar(trials: usize, what: &str) -> ProgressBar {
    ProgressBar::new(trials as u64).with_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} {what} [{{bar:40}}] {{pos}}/{{len}}, {{elapsed}} elapsed, ~{{eta}} left"
        ))
        .expect("a valid template")
        .progress_chars("=> "),
    )
}

/// The CPU the campaign ran on, from /proc/cpuinfo where there is one.
pub(super) fn machine() -> String {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    format!("{model}, {cores} cores")
}

/// Runs the campaign or the replay.
pub fn execute(rig: &Rig, args: CampaignArgs, model: PathBuf, out: &mut dyn Write) -> Result<i32> {
    if args.ladder {
        return super::ladder::execute(rig, &args, model, out);
    }
    let setup = setup(rig, &args, model)?;
    if let Some(seed) = args.replay {
        return replay(&setup, seed, out);
    }
    let Some(trials) = args.trials else {
        bail!("give --trials N (or --replay SEED, or a subcommand)");
    };
    if trials == 0 {
        bail!("--trials must be at least 1");
    }
    if args.jobs == Some(0) {
        bail!("--jobs must be at least 1");
    }
    // A HIL rig runs in real time: rigs side by side would slow each other's harvest.
    let jobs = args.jobs.unwrap_or_else(|| match args.hil {
        true => 1,
        false => std::thread::available_parallelism().map_or(1, |n| n.get()),
    });
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let bar = progress_bar(trials, "trials");
    let live = match args.foxglove_listen {
        Some(addr) => {
            let server = LiveServer::start(addr, rig)?;
            writeln!(out, "{}", server.announcement())?;
            Some(server)
        }
        None => None,
    };
    let recording = match (&args.record, &live) {
        (None, None) => None,
        (path, live) => Some(CampaignRecording::start(
            path.as_deref(),
            live.as_ref().map(LiveServer::mirror),
            rig,
        )?),
    };
    let watch = |trial: usize, seed: u64, world: &SharedWorld| match &recording {
        Some(r) => r.publisher(trial, seed, world),
        None => unwatched(trial, seed, world),
    };
    // A signal lets the running trials finish and starts no other: the report and the
    // recording (closed with its summary) cover the trials that ran.
    let stop = crate::stop::install()?;
    let began = Instant::now();
    let records = run_campaign(
        &setup,
        trials,
        args.seed,
        jobs,
        stop.flag(),
        &watch,
        &|record, done| {
            if let Some(r) = &recording {
                r.finished(record);
            }
            bar.set_position(done as u64)
        },
    );
    bar.finish_and_clear();
    let recorded = recording.and_then(|r| Some((r.path()?.to_path_buf(), r.close())));
    let records = records?;
    let wall_time = began.elapsed().as_secs_f64();
    let stopped = stop.signal().filter(|_| records.len() < trials);
    if let (Some(signal), true) = (stopped, records.is_empty()) {
        writeln!(
            out,
            "stopped by {signal} before any of {trials} trials finished; the recording is closed"
        )?;
        return Ok(stop.exit_code());
    }
    let summary = summarise(&records);
    let truth = Oracles::of(&args.truth);
    let perception = match (args.perception, truth.any()) {
        (PerceptionArg::Noise, _) => "noise".to_string(),
        (PerceptionArg::Full, false) => "full".to_string(),
        (PerceptionArg::Full, true) => format!("full ({})", truth.describe()),
    };
    let mut perception = if args.no_perceived_plant {
        format!("{perception}, no perceived plant")
    } else {
        perception
    };
    if args.blind_cuts {
        perception.push_str(", blind cuts");
    }
    if args.hil {
        perception.push_str(", through the HIL rig (real drivers, real time, no platform)");
    } else if args.no_platform {
        perception.push_str(", no platform");
    }
    let perception = perception.as_str();
    let plant = HarvestOptions::default().plant;
    let map = if args.no_perceived_plant || args.perception == PerceptionArg::Noise {
        String::new()
    } else {
        format!(
            " (plant cells {} mm, margin {} mm, thickness {} mm)",
            args.plant_cell.unwrap_or(plant.cell) * 1000.0,
            args.plant_margin.unwrap_or(plant.margin) * 1000.0,
            args.plant_thickness.unwrap_or(plant.thickness) * 1000.0
        )
    };
    let machine = machine();
    let ran = match stopped {
        Some(signal) => format!("{} of {trials} trials (stopped by {signal})", records.len()),
        None => format!("{trials} trials"),
    };
    writeln!(
        out,
        "VADER simulation campaign: {ran} (seed {}), perception {perception}{map}, {} pepper(s) per scene, {jobs} jobs, {wall_time:.1} s on {machine}\n",
        args.seed, args.peppers
    )?;
    print_table(&summary, rig.config.motion.velocity_scaling, out)?;
    let trials_path = match args.format {
        FormatArg::Csv => {
            let path = args.out.join("trials.csv");
            write_csv(&records, &path)?;
            path
        }
        FormatArg::Json => {
            let path = args.out.join("trials.json");
            write_json(&records, &path)?;
            path
        }
    };
    let plot_path = args.out.join("success_by_position.png");
    let ws = &rig.config.workspace;
    let title = format!(
        "Harvest success by position: {} of {} ({:.1} %; first attempt {:.1} %)",
        summary.successes,
        summary.peppers,
        summary.success_rate * 100.0,
        summary.first_attempt_rate * 100.0
    );
    plot::write(&records, [ws.min[1], ws.max[1]], &title, &plot_path)?;
    write!(
        out,
        "\nwrote {} and {}",
        trials_path.display(),
        plot_path.display()
    )?;
    if let Some(path) = &args.report {
        let report = Report {
            seed: args.seed,
            perception,
            jobs,
            peppers_per_scene: args.peppers,
            machine,
            wall_time,
            summary: &summary,
            trials: &records,
        };
        write_json(&report, path)?;
        write!(out, " and {}", path.display())?;
    }
    writeln!(out)?;
    if let Some((path, stats)) = recorded {
        writeln!(
            out,
            "recorded {}: {} messages, {} dropped{}",
            path.display(),
            stats.written,
            stats.dropped,
            stats
                .error
                .map_or(String::new(), |e| format!(", stopped: {e}"))
        )?;
    }
    if let Some(signal) = stopped {
        writeln!(
            out,
            "stopped by {signal} after {} of {trials} trials: the report covers those, and the recording is closed",
            records.len()
        )?;
        return Ok(stop.exit_code());
    }
    Ok(exit::OK)
}

/// A table of failure classes with their peppers and share of `peppers`, headed `heading`.
fn print_failures(
    heading: &str,
    failures: &[FailureCount],
    peppers: usize,
    out: &mut dyn Write,
) -> Result<()> {
    writeln!(out, "\n| {heading} | peppers | share |")?;
    writeln!(out, "|---|---|---|")?;
    if failures.is_empty() {
        writeln!(out, "| none | 0 | 0 % |")?;
    }
    for f in failures {
        writeln!(
            out,
            "| {} | {} | {:.1} % |",
            f.label,
            f.count,
            100.0 * f.count as f64 / peppers.max(1) as f64
        )?;
    }
    Ok(())
}

/// The paper-style table of a campaign.
fn print_table(s: &CampaignSummary, scaling: f64, out: &mut dyn Write) -> Result<()> {
    let t = &s.mean_times;
    let rows = [
        (
            "harvest success".to_string(),
            format!(
                "{:.1} % (95 % CI {:.1}-{:.1} %), {} of {}",
                s.success_rate * 100.0,
                s.success_interval[0] * 100.0,
                s.success_interval[1] * 100.0,
                s.successes,
                s.peppers
            ),
            "92.3 %",
        ),
        (
            "  by the first attempt".into(),
            format!(
                "{:.1} % (95 % CI {:.1}-{:.1} %), {} of {}",
                s.first_attempt_rate * 100.0,
                s.first_attempt_interval[0] * 100.0,
                s.first_attempt_interval[1] * 100.0,
                s.first_attempt_successes,
                s.peppers
            ),
            "",
        ),
        (
            "looks per attempted pepper".into(),
            format!("{:.2}", s.mean_looks),
            "1",
        ),
        (
            "retries, cut corrections".into(),
            format!("{}, {}", s.retries, s.corrections),
            "",
        ),
        (
            "help requests".into(),
            format!(
                "{} ({:.1} % of peppers)",
                s.help_requests,
                s.help_rate * 100.0
            ),
            "",
        ),
        (
            "mean cycle".into(),
            format!("{:.2} s", s.mean_cycle),
            "69.25 s",
        ),
        (
            "  perception + planning".into(),
            format!(
                "{:.3} s (longest {:.3} s)",
                t.perception_planning, s.max_compute
            ),
            "14.4 s",
        ),
        (
            "  scan (survey views)".into(),
            format!("{:.2} s", t.scan),
            "",
        ),
        (
            "  approach and grasp".into(),
            format!("{:.2} s", t.approach),
            "",
        ),
        ("  cut and retract".into(), format!("{:.2} s", t.cut), ""),
        (
            "  storage and home".into(),
            format!("{:.2} s", t.storage),
            "35.23 s (cut and storage)",
        ),
    ];
    writeln!(out, "| | this run | paper (simulation) |")?;
    writeln!(out, "|---|---|---|")?;
    for (name, value, paper) in rows {
        writeln!(out, "| {name} | {value} | {paper} |")?;
    }
    print_failures("failure", &s.failures, s.peppers, out)?;
    if s.paper_failures != s.failures {
        print_failures("in the paper's taxonomy", &s.paper_failures, s.peppers, out)?;
    }
    if s.by_attempt.len() > 1 {
        writeln!(out, "\n| attempt | made | harvested | failures |")?;
        writeln!(out, "|---|---|---|---|")?;
        for a in &s.by_attempt {
            let failures: Vec<String> = a
                .failures
                .iter()
                .map(|f| format!("{} {}", f.label, f.count))
                .collect();
            writeln!(
                out,
                "| {} | {} | {} | {} |",
                a.attempt,
                a.made,
                a.harvested,
                failures.join(", ")
            )?;
        }
    }
    let c = &s.candidates;
    if c.checked > 0 {
        writeln!(
            out,
            "\nCandidates checked against the true plant: {} settled, {} of them free in truth; \
             the perceived plant ruled out {} of those ({:.1} %) and let through {} the true plant blocks.",
            c.checked,
            c.truly_free,
            c.ruled_out,
            100.0 * c.ruled_out_share(),
            c.missed
        )?;
    }
    let m = &s.cells;
    if m.cells > 0 {
        writeln!(
            out,
            "Perceived plant cells over {} looks (mean {:.0} a look): {:.1} % on a stem or branch, \
             {:.1} % on a peduncle, {:.1} % on a fruit, {:.1} % on a leaf, {:.1} % on none of them.",
            m.maps,
            m.cells as f64 / m.maps.max(1) as f64,
            m.percent(m.stem),
            m.percent(m.peduncle),
            m.percent(m.fruit),
            m.percent(m.leaf),
            m.percent(m.elsewhere)
        )?;
    }
    let r = &s.rods;
    if r.assumed.rods + r.bridged.rods > 0 {
        writeln!(
            out,
            "Rods at peduncle tops against the true plant: {:.1} % of the bridged rods' length lies on a true stem or branch ({} of {} rods mostly off it), \
             {:.1} % of the assumed rods' ({} of {} mostly off it).",
            r.bridged.percent_on(),
            r.bridged.off,
            r.bridged.rods,
            r.assumed.percent_on(),
            r.assumed.off,
            r.assumed.rods
        )?;
    }
    if r.stems.rods > 0 {
        writeln!(
            out,
            "Stems fitted to the map: {:.1} a look, {:.1} % of their length on a true stem or branch ({} of {} mostly off it).",
            r.stems.rods as f64 / s.cells.maps.max(1) as f64,
            r.stems.percent_on(),
            r.stems.off,
            r.stems.rods
        )?;
    }
    writeln!(
        out,
        "\nCycle times are simulated seconds at the rig's speeds (straight tool moves at {scaling} of the joint speed limit, as the VADER team ran them) plus perception and planning in wall-clock seconds on this machine, averaged over the harvested peppers (all of a pepper's attempts together)."
    )?;
    Ok(())
}

/// One CSV row per pepper.
pub(super) fn write_csv(records: &[TrialRecord], path: &Path) -> Result<()> {
    let mut text = String::from(
        "trial,seed,pepper,x,y,z,harvested,failure,phase,detail,cycle_s,perception_planning_s,scan_s,approach_s,cut_s,storage_s,attempts,first_attempt,looks,corrections,help_requests\n",
    );
    for r in records {
        for p in &r.peppers {
            let t = p.times.unwrap_or_default();
            let timed = |v: f64| {
                if p.times.is_some() {
                    format!("{v:.3}")
                } else {
                    String::new()
                }
            };
            text.push_str(&format!(
                "{},{},{},{:.4},{:.4},{:.4},{},{},{},\"{}\",{},{},{},{},{},{},{},{},{},{},{}\n",
                r.trial,
                r.seed,
                p.index,
                p.centre[0],
                p.centre[1],
                p.centre[2],
                p.harvested,
                p.failure.map_or(String::new(), |f| f.label().to_string()),
                p.phase.map_or(String::new(), |ph| ph.label().to_string()),
                p.detail.replace('"', "'"),
                timed(t.total()),
                timed(t.perception_planning),
                timed(t.scan),
                timed(t.approach),
                timed(t.cut),
                timed(t.storage),
                p.attempts,
                p.first_attempt(),
                p.looks,
                p.corrections,
                p.help_requests,
            ));
        }
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

pub(super) fn write_json(value: &impl Serialize, path: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// One trial again from its seed, printing every transition and the outcome.
fn replay(setup: &TrialSetup, seed: u64, out: &mut dyn Write) -> Result<i32> {
    let (_commands, receiver) = std::sync::mpsc::channel();
    let (lines_in, lines_out) = std::sync::mpsc::channel::<String>();
    let publish = Box::new(move |event: &Event| {
        let line = match event {
            Event::Transition {
                at,
                from,
                to,
                reason,
                ..
            } => format!("{at:8.3} s  {from} -> {to}: {reason}"),
            Event::Skipped { at, skipped } => format!(
                "{at:8.3} s  skipped the pepper at ({:.3}, {:.3}, {:.3}): {}: {}",
                skipped.centre.x,
                skipped.centre.y,
                skipped.centre.z,
                skipped.failure,
                skipped.detail
            ),
            Event::Target {
                at,
                estimate,
                reason,
            } => format!(
                "{at:8.3} s  target at ({:.3}, {:.3}, {:.3}): {reason}",
                estimate.centre.x, estimate.centre.y, estimate.centre.z
            ),
            Event::CutCorrected {
                at, shift, turned, ..
            } => format!(
                "{at:8.3} s  the pre-cut look moved the cut {:.1} mm, turned {:.0}°",
                shift * 1e3,
                turned.to_degrees()
            ),
            _ => return,
        };
        let _ = lines_in.send(line);
    });
    let (record, _) = run_trial(setup, 0, seed, &mut Worker::default(), receiver, |_| {
        publish
    })?;
    writeln!(out, "trial seed {seed}:")?;
    for line in lines_out.try_iter() {
        writeln!(out, "{line}")?;
    }
    for p in &record.peppers {
        let c = p.centre;
        match p.failure {
            None => writeln!(
                out,
                "pepper {} at ({:.3}, {:.3}, {:.3}): harvested",
                p.index, c[0], c[1], c[2]
            )?,
            Some(f) => writeln!(
                out,
                "pepper {} at ({:.3}, {:.3}, {:.3}): {f}: {}",
                p.index, c[0], c[1], c[2], p.detail
            )?,
        }
    }
    Ok(exit::OK)
}
