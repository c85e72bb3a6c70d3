//! `vader sim --trials N` and `vader sim --replay SEED` through the command line: the table,
//! the trials file, the figure and the JSON report; bad arguments refused clearly.

use vader_app::cli::exit;
use vader_tests::{scratch, vader};

#[test]
fn a_campaign_prints_the_table_and_writes_trials_figure_and_report() {
    let dir = scratch("campaign");
    let report = dir.join("report.json");
    let (out, report_arg) = (dir.to_str().unwrap(), report.to_str().unwrap());
    let run = vader(&[
        "sim", "--trials", "3", "--jobs", "2", "--seed", "5", "--out", out, "--report", report_arg,
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    for needle in [
        "3 trials (seed 5), perception noise",
        "| harvest success |",
        "95 % CI",
        "| mean cycle |",
        "perception + planning",
        "| failure | peppers | share |",
    ] {
        assert!(
            run.stdout.contains(needle),
            "missing `{needle}`:\n{}",
            run.stdout
        );
    }
    // One CSV row per pepper (one pepper per scene by default), the header first.
    let csv = std::fs::read_to_string(dir.join("trials.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 4, "{csv}");
    assert!(rows[0].starts_with("trial,seed,pepper,x,y,z,harvested,failure"));
    // The figure decodes at its size.
    let png = image::open(dir.join("success_by_position.png")).unwrap();
    assert_eq!((png.width(), png.height()), (960, 540));
    // The report holds the summary and every trial, each with the seed it replays from.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let summary = &json["summary"];
    assert_eq!(summary["trials"], 3);
    assert_eq!(summary["peppers"], 3);
    let rate = summary["success_rate"].as_f64().unwrap();
    let [lo, hi] = [0, 1].map(|i| summary["success_interval"][i].as_f64().unwrap());
    assert!(lo <= rate && rate <= hi, "{summary}");
    let successes = summary["successes"].as_u64().unwrap();
    let failed: u64 = summary["failures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["count"].as_u64().unwrap())
        .sum();
    assert_eq!(
        successes + failed,
        3,
        "every pepper is a success or a failure"
    );
    let trials = json["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 3);
    // The first trial replays from its seed to the same outcome.
    let seed = trials[0]["seed"].as_u64().unwrap().to_string();
    let replay = vader(&["sim", "--replay", &seed]);
    assert_eq!(replay.code, exit::OK, "{}", replay.stderr);
    assert!(
        replay.stdout.contains("start of a cycle"),
        "{}",
        replay.stdout
    );
    let harvested = trials[0]["peppers"][0]["harvested"].as_bool().unwrap();
    assert_eq!(
        replay
            .stdout
            .lines()
            .last()
            .unwrap()
            .ends_with(": harvested"),
        harvested,
        "{}",
        replay.stdout
    );
    // JSON trials on request.
    let again = vader(&["sim", "--trials", "1", "--out", out, "--format", "json"]);
    assert_eq!(again.code, exit::OK, "{}", again.stderr);
    let trials: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("trials.json")).unwrap()).unwrap();
    assert_eq!(trials.as_array().unwrap().len(), 1);
}

#[test]
fn a_recorded_campaign_reviews_trial_by_trial() {
    use vader_app::console::playback;
    use vader_app::console::review;
    use vader_core::harvest::Event;
    use vader_core::record::channels::{CYCLES, DEVICES, TRANSITIONS};
    use vader_core::record::messages::{DeviceStateMessage, TransitionMessage};
    use vader_record::Recording;
    use vader_ui::flow::Update;

    let dir = scratch("campaign-record");
    let (file, report) = (dir.join("campaign.mcap"), dir.join("report.json"));
    let out = dir.to_str().unwrap();
    let run = vader(&[
        "sim",
        "--trials",
        "3",
        "--jobs",
        "2",
        "--seed",
        "11",
        "--out",
        out,
        "--report",
        report.to_str().unwrap(),
        "--record",
        file.to_str().unwrap(),
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    assert!(run.stdout.contains(", 0 dropped"), "{}", run.stdout);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let trials = json["trials"].as_array().unwrap();
    let cycles: u64 = trials.iter().map(|t| t["cycles"].as_u64().unwrap()).sum();

    // Every channel the harvester feeds is there, on one clock that only goes forward.
    let recording = Recording::open(&file).unwrap();
    assert!(recording.warnings.is_empty(), "{:?}", recording.warnings);
    assert_eq!(recording.count(&CYCLES) as u64, cycles);
    assert!(recording.count(&DEVICES) > 3 * 10);
    let (transitions, _) = recording.decode::<TransitionMessage>(&TRANSITIONS);
    assert!(transitions.windows(2).all(|w| w[0].0 <= w[1].0));

    // Review: the trials in order, end to end, each with the seed it replays from.
    let replay = review::load(&file).unwrap();
    let starts: Vec<(f64, usize, u64, f64)> = replay
        .updates
        .iter()
        .filter_map(|(t, u)| match u {
            Update::Trial(trial) => Some((*t, trial.index, trial.seed, trial.start)),
            _ => None,
        })
        .collect();
    assert_eq!(starts.len(), 3);
    for (i, (at, index, seed, start)) in starts.iter().enumerate() {
        assert_eq!(*index, i);
        assert_eq!(*seed, trials[i]["seed"].as_u64().unwrap());
        assert!(
            (at - start).abs() < 1e-6,
            "trial {i} at {at} starts {start}"
        );
        if i > 0 {
            let sim_time = trials[i - 1]["sim_time"].as_f64().unwrap();
            assert!((start - starts[i - 1].3 - sim_time - 1.0).abs() < 1e-6);
        }
    }
    // The arms move smoothly in review: between two device samples of a trial no joint moves
    // further than it can in one sampling period (and a step).
    let rig = vader_testkit::rig();
    let bound = rig.config.motion.max_joint_velocity * (0.05 + 0.01);
    let (devices, _) = recording.decode::<DeviceStateMessage>(&DEVICES);
    let trial_of = |t: f64| starts.iter().rposition(|s| s.3 <= t + 1e-9);
    let mut moving = 0;
    for pair in devices.windows(2) {
        let [(t0, a), (t1, b)] = pair else {
            unreachable!()
        };
        let (t0, t1) = (*t0 as f64 * 1e-9, *t1 as f64 * 1e-9);
        if trial_of(t0) != trial_of(t1) {
            continue;
        }
        let jump = a
            .arms
            .iter()
            .zip(&b.arms)
            .flat_map(|(p, q)| p.positions.iter().zip(&q.positions))
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(jump <= bound, "{jump} rad from {t0} s to {t1} s");
        moving += usize::from(jump > 1e-6);
    }
    assert!(moving > 3 * 50, "{moving} samples of arms on the move");

    // Each cycle lies within its trial.
    let cycle_times: Vec<f64> = replay
        .updates
        .iter()
        .filter_map(|(t, u)| matches!(u, Update::Harvest(Event::Cycle(_))).then_some(*t))
        .collect();
    assert_eq!(cycle_times.len() as u64, cycles);
    let playback = playback::of(replay);
    assert_eq!(playback.harvests().len() as u64, cycles);
    for h in playback.harvests() {
        let trial = starts.iter().rposition(|s| s.3 <= h.span.0).unwrap();
        assert!(starts.get(trial + 1).is_none_or(|next| h.span.1 < next.3));
    }
    let marks: Vec<&str> = playback.marks().iter().map(|m| m.what.as_str()).collect();
    let second = format!("trial 1 (seed {}) begins", starts[1].2);
    assert!(marks.contains(&second.as_str()), "{marks:?}");

    // Its harvest metrics export like a console session's.
    let metrics = dir.join("metrics.csv");
    let export = vader(&[
        "export",
        file.to_str().unwrap(),
        "--metrics",
        metrics.to_str().unwrap(),
    ]);
    assert_eq!(export.code, exit::OK, "{}", export.stderr);
    let csv = std::fs::read_to_string(&metrics).unwrap();
    assert_eq!(csv.lines().count() as u64, cycles + 1, "{csv}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_campaign_arguments_are_refused_with_the_reason() {
    let dir = scratch("campaign-bad");
    let out = dir.to_str().unwrap();
    for (args, reason) in [
        (
            vec!["sim", "--trials", "0", "--out", out],
            "--trials must be at least 1",
        ),
        (
            vec!["sim", "--trials", "2", "--peppers", "0", "--out", out],
            "--peppers must be at least 1",
        ),
        (
            vec!["sim", "--trials", "2", "--jobs", "0", "--out", out],
            "--jobs must be at least 1",
        ),
        (vec!["sim"], "give --trials N"),
        (
            vec!["sim", "--trials", "1", "--hil", "--out", out],
            "--hil needs --perception full",
        ),
        (
            vec!["sim", "--trials", "1", "--truth", "plant", "--out", out],
            "--truth needs --perception full",
        ),
        (
            vec!["sim", "--ladder", "--out", out],
            "--ladder needs --trials N",
        ),
        (
            vec![
                "sim",
                "--trials",
                "1",
                "--ladder",
                "--no-perceived-plant",
                "--out",
                out,
            ],
            "the ladder's plant rung measures the map",
        ),
        (
            vec![
                "sim",
                "--trials",
                "1",
                "--perception",
                "full",
                "--model",
                "/nonexistent.onnx",
                "--out",
                out,
            ],
            "model /nonexistent.onnx not found",
        ),
    ] {
        let run = vader(&args);
        assert_eq!(run.code, exit::FAILURE, "{args:?}: {}", run.stdout);
        assert!(run.stderr.contains(reason), "{args:?}: {}", run.stderr);
    }
    // Mixing a campaign with a subcommand is a usage error, and so is asking for a crop-stage
    // model without the crop stage.
    let run = vader(&["sim", "--trials", "2", "scene", "--out", out]);
    assert_eq!(run.code, exit::USAGE, "{}", run.stderr);
    let run = vader(&["sim", "--trials", "1", "--truth", "masks", "--out", out]);
    assert_eq!(run.code, exit::USAGE, "an unknown stage: {}", run.stderr);
    assert!(run.stderr.contains("fruit-masks"), "{}", run.stderr);
    let run = vader(&[
        "sim",
        "--trials",
        "1",
        "--perception",
        "full",
        "--single-stage",
        "--peduncle-model",
        "m.onnx",
        "--out",
        out,
    ]);
    assert_eq!(run.code, exit::USAGE, "{}", run.stderr);
    assert!(run.stderr.contains("--single-stage"), "{}", run.stderr);
}

#[test]
fn a_full_perception_trial_runs_the_real_pipeline_on_rendered_frames() {
    let dir = scratch("campaign-full");
    let report = dir.join("report.json");
    let (out, report_arg) = (dir.to_str().unwrap(), report.to_str().unwrap());
    let run = vader(&[
        "sim",
        "--trials",
        "1",
        "--jobs",
        "1",
        "--perception",
        "full",
        "--out",
        out,
        "--report",
        report_arg,
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    assert!(run.stdout.contains("perception full"), "{}", run.stdout);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(json["perception"], "full");
    assert_eq!(json["summary"]["peppers"], 1);
    // The harvester ran: it spent compute on segmentation and pose, and simulated time moving.
    let trial = &json["trials"][0];
    assert!(trial["sim_time"].as_f64().unwrap() > 1.0, "{trial}");
}

#[test]
fn a_trial_through_the_hil_rig_ends_as_the_in_process_trial_on_its_seed() {
    let dir = scratch("campaign-hil");
    let run_on = |devices: &str| {
        let report = dir.join(format!("{devices}.json"));
        let out = dir.join(devices);
        let run = vader(&[
            "sim",
            "--trials",
            "2",
            "--peppers",
            "1",
            "--perception",
            "full",
            devices,
            "--out",
            out.to_str().unwrap(),
            "--report",
            report.to_str().unwrap(),
        ]);
        assert_eq!(run.code, exit::OK, "{devices}: {}", run.stderr);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        json
    };
    let hil = run_on("--hil");
    let in_process = run_on("--no-platform");
    assert!(
        hil["perception"]
            .as_str()
            .unwrap()
            .contains("through the HIL rig"),
        "{}",
        hil["perception"]
    );
    assert_eq!(hil["jobs"], 1, "HIL rigs run one at a time");
    for (h, p) in hil["trials"]
        .as_array()
        .unwrap()
        .iter()
        .zip(in_process["trials"].as_array().unwrap())
    {
        assert_eq!(h["seed"], p["seed"]);
        let (hp, pp) = (&h["peppers"][0], &p["peppers"][0]);
        assert_eq!(
            (&hp["harvested"], &hp["failure"]),
            (&pp["harvested"], &pp["failure"]),
            "trial {}: through the rig {}, in process {}",
            h["trial"],
            hp["detail"],
            pp["detail"]
        );
        // Through the rig the world moved in real time, as the wall's clock ran.
        let (sim, wall) = (
            h["sim_time"].as_f64().unwrap(),
            h["wall_time"].as_f64().unwrap(),
        );
        assert!(
            sim > 0.5 * wall && sim <= wall,
            "simulated {sim} s in {wall} s"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_truth_ladder_runs_every_rung_on_the_same_trials_and_prints_one_table() {
    let dir = scratch("campaign-ladder");
    let report = dir.join("ladder.json");
    let run = vader(&[
        "sim",
        "--trials",
        "2",
        "--jobs",
        "2",
        "--seed",
        "9",
        "--ladder",
        "--truth",
        "plant,fine-pose",
        "--out",
        dir.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    let rows: Vec<&str> = run
        .stdout
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| rung"))
        .collect();
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r.split('|').nth(1).unwrap().trim())
        .collect();
    assert_eq!(
        names,
        [
            "product",
            "+ true plant",
            "+ true fine fruit pose",
            "noise mode"
        ],
        "{}",
        run.stdout
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let rungs = json["rungs"].as_array().unwrap();
    assert_eq!(rungs.len(), 4);
    assert_eq!(rungs[3]["truth"], serde_json::json!(["fine-pose", "plant"]));
    // Every rung ran the same trials: the same seeds in each rung's trials file.
    let seeds = |folder: &std::path::Path| -> Vec<String> {
        let csv = std::fs::read_to_string(folder.join("trials.csv")).unwrap();
        csv.lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap().to_string())
            .collect()
    };
    let mut folders: Vec<_> = std::fs::read_dir(dir.join("ladder"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    folders.sort();
    assert_eq!(folders.len(), 4, "{folders:?}");
    let first = seeds(&folders[0]);
    assert_eq!(first.len(), 2);
    for f in &folders[1..] {
        assert_eq!(seeds(f), first, "{}", f.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
