//! `vader sim --trials N --ladder`: the truth ladder. The same trials (the same seeds, so the same
//! scenes and noise) run once per rung: noise mode (the true geometry with the paper's noise),
//! the product (full perception, no truth), then the product with one more stage of the
//! pipeline made true at each rung ([`vader_drivers::sim::campaign::truth`]). One table shows
//! what each rung harvests and how far it moved from the one before, so a change to perception
//! or planning can say which stage costs the points; each rung's trials are written under
//! `DIR/ladder/`, and `--report` writes every rung's summary as JSON.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use serde::Serialize;
use vader_core::harvest::Failure;
use vader_core::robot::Rig;
use vader_drivers::sim::campaign::{
    CampaignSummary, FailureCount, NoiseModel, Oracle, Oracles, PerceptionMode, TrialRecord,
    TrialSetup, run_campaign, summarise, unwatched,
};

use super::campaign::{
    CampaignArgs, PerceptionArg, machine, progress_bar, setup, write_csv, write_json,
};
use super::exit;

/// One rung's perception.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stand {
    /// The true geometry with the paper's noise: the ladder's reference.
    Noise,
    /// Full perception with these stages made true.
    Full(Oracles),
}

/// One rung as run.
#[derive(Serialize)]
struct Rung {
    /// Its name in the table.
    label: String,
    /// The stages the truth stood in for (empty for the product and noise mode).
    truth: Vec<Oracle>,
    /// Whether it is noise mode.
    noise: bool,
    /// Trials it finished.
    trials: usize,
    /// Its wall-clock time, s.
    wall_time: f64,
    /// Collisions over all attempts (each attempt that ended in one).
    collision_attempts: usize,
    summary: CampaignSummary,
}

/// The JSON report of a ladder.
#[derive(Serialize)]
struct Report<'a> {
    seed: u64,
    trials: usize,
    peppers_per_scene: usize,
    jobs: usize,
    machine: String,
    rungs: &'a [Rung],
}

/// The rungs of `order` (each oracle once, the first mention kept): noise mode, the product,
/// then each oracle added to those before it.
fn rungs(order: &[Oracle]) -> Vec<(String, Stand)> {
    let mut seen: Vec<Oracle> = Vec::new();
    for o in order {
        if !seen.contains(o) {
            seen.push(*o);
        }
    }
    let mut rungs = vec![
        ("noise mode".to_string(), Stand::Noise),
        ("product".to_string(), Stand::Full(Oracles::NONE)),
    ];
    for k in 1..=seen.len() {
        rungs.push((
            format!("+ {}", seen[k - 1].describe()),
            Stand::Full(Oracles::of(&seen[..k])),
        ));
    }
    rungs
}

/// `base` with `stand`'s perception.
fn rung_setup(base: &TrialSetup, stand: Stand) -> TrialSetup {
    let mut setup = base.clone();
    setup.perception = match (stand, &base.perception) {
        (Stand::Noise, _) => PerceptionMode::Noise(NoiseModel::default()),
        (
            Stand::Full(oracles),
            PerceptionMode::Full {
                model,
                peduncle_model,
                ..
            },
        ) => PerceptionMode::Full {
            model: model.clone(),
            peduncle_model: peduncle_model.clone(),
            oracles,
        },
        (Stand::Full(_), PerceptionMode::Noise(_)) => unreachable!("the base is full perception"),
    };
    setup
}

/// Attempts over all peppers that ended in a collision.
fn collision_attempts(records: &[TrialRecord]) -> usize {
    records
        .iter()
        .flat_map(|r| &r.peppers)
        .flat_map(|p| &p.attempt_failures)
        .filter(|f| **f == Some(Failure::Collision))
        .count()
}

/// The `n` most frequent of `failures`, as `label count` words.
fn top(failures: &[FailureCount], n: usize) -> String {
    let words: Vec<String> = failures
        .iter()
        .take(n)
        .map(|f| format!("{} {}", f.label, f.count))
        .collect();
    match words.is_empty() {
        true => "none".into(),
        false => words.join(", "),
    }
}

/// Runs the ladder of `args` (its trials, seed, scenes, jobs and models) and prints its table.
pub fn execute(rig: &Rig, args: &CampaignArgs, model: PathBuf, out: &mut dyn Write) -> Result<i32> {
    let Some(trials) = args.trials.filter(|t| *t > 0) else {
        bail!("--ladder needs --trials N (at least 1)");
    };
    if args.jobs == Some(0) {
        bail!("--jobs must be at least 1");
    }
    if args.no_perceived_plant {
        bail!("--ladder and --no-perceived-plant: the ladder's plant rung measures the map");
    }
    let mut full = args.clone();
    full.perception = PerceptionArg::Full;
    full.truth.clear();
    let base = setup(rig, &full, model)?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let order = match args.truth.is_empty() {
        true => Oracle::LADDER.to_vec(),
        false => args.truth.clone(),
    };
    let dir = args.out.join("ladder");
    let stop = crate::stop::install()?;
    let mut done: Vec<Rung> = Vec::new();
    for (k, (label, stand)) in rungs(&order).into_iter().enumerate() {
        if stop.signal().is_some() {
            break;
        }
        let setup = rung_setup(&base, stand);
        let bar = progress_bar(trials, &label);
        let began = Instant::now();
        let records = run_campaign(
            &setup,
            trials,
            args.seed,
            jobs,
            stop.flag(),
            &unwatched,
            &|_, n| bar.set_position(n as u64),
        )?;
        bar.finish_and_clear();
        if records.is_empty() {
            break;
        }
        let name = label
            .trim_start_matches("+ ")
            .replace(|c: char| !c.is_ascii_alphanumeric(), "-");
        let folder = dir.join(format!("{k}-{name}"));
        std::fs::create_dir_all(&folder)?;
        write_csv(&records, &folder.join("trials.csv"))?;
        done.push(Rung {
            label,
            truth: match stand {
                Stand::Noise => Vec::new(),
                Stand::Full(o) => o.list(),
            },
            noise: stand == Stand::Noise,
            trials: records.len(),
            wall_time: began.elapsed().as_secs_f64(),
            collision_attempts: collision_attempts(&records),
            summary: summarise(&records),
        });
    }
    let machine = machine();
    writeln!(
        out,
        "VADER truth ladder: {trials} trials a rung (seed {}), {} pepper(s) per scene, {jobs} jobs, on {machine}\n",
        args.seed, args.peppers
    )?;
    print_table(&done, trials, out)?;
    writeln!(out, "\nwrote each rung's trials under {}", dir.display())?;
    if let Some(path) = &args.report {
        let report = Report {
            seed: args.seed,
            trials,
            peppers_per_scene: args.peppers,
            jobs,
            machine,
            rungs: &done,
        };
        write_json(&report, path)?;
        writeln!(out, "wrote {}", path.display())?;
    }
    if let Some(signal) = stop.signal() {
        writeln!(
            out,
            "stopped by {signal} after {} rungs: the table covers the trials they finished",
            done.len()
        )?;
        return Ok(stop.exit_code());
    }
    Ok(exit::OK)
}

/// The ladder's table of `trials` a rung: a row a rung, with its change from the rung above (noise mode, the
/// reference, is last; the product is the honest figure).
fn print_table(rungs: &[Rung], trials: usize, out: &mut dyn Write) -> Result<()> {
    writeln!(
        out,
        "| rung | harvested | first attempt | vs the rung above | collisions (attempts / peppers) | free candidates ruled out | peppers lost to | first attempts failed by | wall time |"
    )?;
    writeln!(out, "|---|---|---|---|---|---|---|---|---|")?;
    // The product first, each rung after the one it builds on, the reference last.
    let ordered = rungs
        .iter()
        .filter(|r| !r.noise)
        .chain(rungs.iter().filter(|r| r.noise));
    let mut above: Option<f64> = None;
    for r in ordered {
        let s = &r.summary;
        let change = match (above, r.noise) {
            (Some(a), false) => format!("{:+.1} points", (s.success_rate - a) * 100.0),
            _ => String::new(),
        };
        above = Some(s.success_rate);
        let lost_to_collision = s
            .failures
            .iter()
            .find(|f| f.failure == Failure::Collision)
            .map_or(0, |f| f.count);
        let ruled_out = match s.candidates.checked {
            0 => "-".to_string(),
            _ => format!("{:.1} %", 100.0 * s.candidates.ruled_out_share()),
        };
        let first = s
            .by_attempt
            .first()
            .map_or("none".to_string(), |a| top(&a.failures, 3));
        let stopped = match r.trials < trials {
            true => format!(" ({} of {trials} trials)", r.trials),
            false => String::new(),
        };
        writeln!(
            out,
            "| {}{stopped} | {:.1} % ({} of {}) | {:.1} % | {change} | {} / {lost_to_collision} | {ruled_out} | {} | {first} | {:.0} s |",
            r.label,
            s.success_rate * 100.0,
            s.successes,
            s.peppers,
            s.first_attempt_rate * 100.0,
            r.collision_attempts,
            top(&s.failures, 3),
            r.wall_time
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_rung_adds_one_stage_to_the_one_before() {
        let order = [Oracle::Plant, Oracle::Depth, Oracle::Plant];
        let rungs = rungs(&order);
        let stands: Vec<Stand> = rungs.iter().map(|(_, s)| *s).collect();
        assert_eq!(
            stands,
            vec![
                Stand::Noise,
                Stand::Full(Oracles::NONE),
                Stand::Full(Oracles::of(&[Oracle::Plant])),
                Stand::Full(Oracles::of(&[Oracle::Plant, Oracle::Depth])),
            ],
            "a stage named twice gets one rung"
        );
        assert_eq!(rungs[2].0, "+ true plant");
    }
}
