//! The web console's figures against its targets, on a live simulated session (noise
//! perception, simulated time 8x the wall clock) served on loopback:
//! - the download: what a browser fetches to open the console (the module gzipped);
//! - the first frame: from sending headless Chromium (WebGL2 on SwiftShader) to the console's
//!   address to its first frame drawn with the session's model, over fresh loads;
//! - command to acknowledgement: a WebSocket client holding control sets the arm speed while
//!   the harvester waits at a target's gate, timed from sending to the reply, which the server
//!   sends when the harvester's own `Event::Command` answers;
//! - the link's cost to the pipeline: rows harvested with no browser and with three attached,
//!   each reading everything; the harvester's perception and planning wall time per cycle, and
//!   the web server's worker thread's CPU time per cycle.
//!
//! - review: a recorded session (the same fast session with live frames at 2 Hz, two
//!   harvests) served by `vader review --web-listen`'s server: the bytes and time for a
//!   browser to have the whole recording against the file's size, the first frame of the
//!   review in Chromium, and seeks to spread-out times until the frames at the cursor have
//!   their pixels.
//!
//! `cargo bench -p vader-app --bench web` (Chromium from `./setup`; `-- review` for the
//! review's figures only).

#[allow(dead_code)]
#[path = "../tests/web_support/mod.rs"]
mod web_support;

use std::thread;
use std::time::Instant;

use vader_core::harvest::{Command, Gates, Setting};
use vader_ui::action::Action;
use vader_ui::flow::RunStatus;
use vader_ui::remote::ClientMessage;
use web_support::chromium::Chromium;
use web_support::{Browser, ReviewSession, WebSession, built_client, recorded_session};

/// Fresh loads of the page timed.
const LOADS: usize = 5;
/// Commands timed.
const COMMANDS: usize = 300;
/// Times the row is harvested in each condition of the cost measurement.
const ROWS: usize = 3;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// CPU time of this process's threads named `name`, s (Linux: /proc, clock ticks at 100 Hz).
fn thread_cpu(name: &str) -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    tasks
        .flatten()
        .filter(|t| std::fs::read_to_string(t.path().join("comm")).is_ok_and(|c| c.trim() == name))
        .filter_map(|t| std::fs::read_to_string(t.path().join("stat")).ok())
        .filter_map(|stat| {
            let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
            let ticks = |i: usize| fields.get(i)?.parse::<f64>().ok();
            Some((ticks(11)? + ticks(12)?) / 100.0)
        })
        .sum()
}

fn first_frames(session: &WebSession) -> Vec<f64> {
    let chromium = Chromium::launch();
    let mut page = chromium.page();
    let url = format!("http://{}/?token={}", session.addr(), session.tokens.view);
    (0..LOADS)
        .map(|_| {
            page.open("about:blank");
            let began = Instant::now();
            page.open(&url);
            page.wait("the first frame", 60.0, |s| s["frames"].as_u64() > Some(0));
            began.elapsed().as_secs_f64()
        })
        .collect()
}

fn acknowledgements(session: &mut WebSession) -> Vec<f64> {
    let mut browser = Browser::connect(session.addr(), &session.tokens.command);
    browser.wait("the welcome", |b| b.client.welcome().is_some());
    browser
        .ask(ClientMessage::TakeControl { id: 1 })
        .expect("control");
    browser.act(Action::Start).expect("started");
    browser.wait_long("a target at its gate", |b| {
        b.model().is_some_and(|m| m.awaiting.is_some())
    });
    let mut times: Vec<f64> = (0..COMMANDS)
        .map(|i| {
            let speed = 50 + (i % 50) as u8;
            let began = Instant::now();
            browser
                .act(Action::Command(Command::Set(Setting::SpeedPercent(speed))))
                .expect("the harvester takes a speed");
            began.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times
}

/// Per cycle of the same row: the harvester's perception and planning time, and the web
/// worker's CPU time, s.
fn row_cost(browsers: usize) -> (f64, f64) {
    let mut session = WebSession::start(Gates::None);
    let readers: Vec<_> = (0..browsers)
        .map(|_| {
            let mut b = Browser::connect(session.addr(), &session.tokens.view);
            thread::spawn(move || {
                b.wait_long("the row harvested", |b| {
                    b.model()
                        .is_some_and(|m| matches!(m.run, RunStatus::Finished(_)))
                });
            })
        })
        .collect();
    let cpu_before = thread_cpu("web console");
    // Started from a browser that then lets go of control and leaves (a commanding browser
    // that leaves holding control pauses the harvest).
    let mut starter = Browser::connect(session.addr(), &session.tokens.command);
    starter
        .ask(ClientMessage::TakeControl { id: 1 })
        .expect("control");
    starter.act(Action::Start).expect("started");
    starter
        .ask(ClientMessage::ReleaseControl { id: 2 })
        .expect("released");
    drop(starter);
    session.wait_long("the row harvested", |m| {
        matches!(m.run, RunStatus::Finished(_))
    });
    let cpu = thread_cpu("web console") - cpu_before;
    for r in readers {
        r.join().expect("a reader followed the whole row");
    }
    let cycles = &session.model().cycles;
    let n = cycles.len().max(1) as f64;
    let compute: f64 = cycles.iter().map(|c| c.times.perception_planning).sum();
    (compute / n, cpu / n)
}

/// Seeks timed in review.
const SEEKS: usize = 40;

fn review_figures() {
    let file = recorded_session("review-bench", 2);
    let file_bytes = std::fs::metadata(&file).map_or(0, |m| m.len());
    let review = ReviewSession::start(&file, built_client());
    let end = review.replay.updates.last().map_or(0.0, |(t, _)| *t);
    let began = Instant::now();
    let mut browser = Browser::connect(review.addr(), &review.tokens.view);
    browser.wait("the whole recording", |b| {
        b.client.playback().is_some_and(|p| p.arrived() >= 1.0)
    });
    let whole = began.elapsed().as_secs_f64();
    println!(
        "review: {:.1} s recorded ({} updates, file {:.2} MB): the whole recording in {:.2} MB \
         ({:.2} MB per recorded minute), {:.0} ms on loopback",
        end,
        review.replay.updates.len(),
        file_bytes as f64 / 1e6,
        browser.received as f64 / 1e6,
        browser.received as f64 / 1e6 * 60.0 / end.max(1e-3),
        whole * 1e3
    );
    // Each seek timed until the frames at the cursor have their pixels; a frame kept from an
    // earlier seek (the last 48 are) shows at once, so those are counted apart.
    let (mut cold, mut kept) = (Vec::new(), 0);
    for i in 0..SEEKS {
        let t = end * ((i * 7) % SEEKS) as f64 / SEEKS as f64 + 0.01;
        let sought = Instant::now();
        browser.client.playback_mut().expect("a playback").seek(t);
        let waited = browser.review_until("the frames at the cursor", |b| {
            b.client
                .playback()
                .is_some_and(|p| p.frames().in_flight() == 0)
                && b.model().is_some_and(|m| {
                    m.feeds
                        .iter()
                        .flatten()
                        .all(|f| !f.view.frame.colour.is_empty())
                })
        });
        if waited {
            cold.push(sought.elapsed().as_secs_f64());
        } else {
            kept += 1;
        }
    }
    cold.sort_by(f64::total_cmp);
    println!(
        "review seek to frames shown over {SEEKS}: {} fetched from the server, p50 {:.1} ms, \
         p99 {:.1} ms; {kept} already kept",
        cold.len(),
        percentile(&cold, 0.5) * 1e3,
        percentile(&cold, 0.99) * 1e3
    );
    let chromium = Chromium::launch();
    let mut page = chromium.page();
    let url = format!("http://{}/?token={}", review.addr(), review.tokens.view);
    let mut loads: Vec<f64> = (0..LOADS)
        .map(|_| {
            page.open("about:blank");
            let began = Instant::now();
            page.open(&url);
            page.wait("the review's first frame", 60.0, |s| {
                s["frames"].as_u64() > Some(0) && s["review"]["arrived"].as_f64() >= Some(1.0)
            });
            began.elapsed().as_secs_f64()
        })
        .collect();
    loads.sort_by(f64::total_cmp);
    println!(
        "review's first frame with the whole recording over {LOADS} loads: median {:.2} s, \
         worst {:.2} s",
        percentile(&loads, 0.5),
        loads[loads.len() - 1]
    );
    let _ = std::fs::remove_dir_all(file.parent().unwrap_or(&file));
}

fn main() {
    review_figures();
    // `cargo bench -p vader-app --bench web -- review`: the review's figures only.
    if std::env::args().any(|a| a == "review") {
        return;
    }
    let mut session = WebSession::serving_the_client(Gates::Targets);
    let download = session.web.download_size();
    println!(
        "download: {:.2} MB ({} bytes)",
        download as f64 / 1e6,
        download
    );
    let mut loads = first_frames(&session);
    loads.sort_by(f64::total_cmp);
    println!(
        "first frame over {LOADS} loads: median {:.2} s, worst {:.2} s",
        percentile(&loads, 0.5),
        loads[loads.len() - 1]
    );
    let acks = acknowledgements(&mut session);
    println!(
        "command to acknowledgement over {COMMANDS}: p50 {:.1} ms, p99 {:.1} ms, worst {:.1} ms",
        percentile(&acks, 0.5) * 1e3,
        percentile(&acks, 0.99) * 1e3,
        acks[acks.len() - 1] * 1e3
    );
    drop(session);
    println!("browsers | perception + planning per cycle | web worker CPU per cycle");
    for browsers in [0, 3] {
        let runs: Vec<(f64, f64)> = (0..ROWS).map(|_| row_cost(browsers)).collect();
        let compute = runs.iter().map(|r| r.0).sum::<f64>() / ROWS as f64;
        let cpu = runs.iter().map(|r| r.1).sum::<f64>() / ROWS as f64;
        println!("{browsers} | {:.1} ms | {:.1} ms", compute * 1e3, cpu * 1e3);
    }
}
