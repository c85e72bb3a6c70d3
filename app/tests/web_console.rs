//! The web console's server against WebSocket clients: the desktop console runs a simulated
//! session with `--web-listen`'s server attached, and each "browser" here is a real WebSocket
//! client over loopback folding what it receives with the web console's own client logic
//! (`vader_web::client::Client`). Tokens, control, commands reaching the harvester, bad input
//! and a lost commanding link; a recorded session reviewed by browsers, each on its own cursor.

#[path = "signals/mod.rs"]
mod signals;
mod web_support;

use std::time::Duration;

use vader_core::harvest::{Command, Gates, Phase};
use vader_ui::action::Action;
use vader_ui::flow::RunStatus;
use vader_ui::flow::Update;
use vader_ui::model::Inadmissible;
use vader_ui::remote::{ClientMessage, MAX_FRAMES_ASKED, Refusal, Rights, Served, WantedFrame};
use web_support::chromium::Chromium;
use web_support::{
    Browser, ReviewSession, WebSession, built_client, phase_of, placeholder_files, recorded_session,
};

#[test]
fn a_wrong_or_missing_token_gets_a_401_and_nothing_else() {
    let session = WebSession::start(Gates::None);
    for query in ["?token=not-the-token", "", "?token="] {
        match Browser::try_connect(session.addr(), query) {
            Err(status) => assert_eq!(status, 401, "{query:?}"),
            Ok(_) => panic!("{query:?} was let in"),
        }
    }
    assert_eq!(session.web.browsers(), 0);
}

#[test]
fn a_viewing_token_sees_the_session_but_commands_nothing() {
    let mut session = WebSession::start(Gates::Targets);
    let mut viewer = Browser::connect(session.addr(), &session.tokens.view);
    viewer.wait("the welcome", |b| b.client.welcome().is_some());
    assert_eq!(viewer.client.welcome().unwrap().rights, Rights::View);
    let view_only = Err(Refusal::ViewOnly);
    assert_eq!(viewer.ask(ClientMessage::TakeControl { id: 1 }), view_only);
    let start = ClientMessage::Act {
        id: 2,
        action: Action::Start,
    };
    assert_eq!(viewer.ask(start), view_only);
    let estop = ClientMessage::Act {
        id: 3,
        action: Action::Command(Command::EStop),
    };
    assert_eq!(
        viewer.ask(estop),
        view_only,
        "a viewer's e-stop is refused too"
    );
    let started = session.changes_within(Duration::from_millis(300), |m| m.run != RunStatus::Ready);
    assert!(!started, "nothing started");
}

#[test]
fn one_browser_commands_at_a_time_and_its_approve_abort_and_estop_take_effect() {
    let mut session = WebSession::start(Gates::Targets);
    let mut first = Browser::connect(session.addr(), &session.tokens.command);
    let mut second = Browser::connect(session.addr(), &session.tokens.command);
    first.wait("the welcome", |b| b.client.welcome().is_some());
    second.wait("the welcome", |b| b.client.welcome().is_some());
    assert!(
        session.shows("2 browsers"),
        "the robot's console lists them"
    );
    assert_eq!(first.ask(ClientMessage::TakeControl { id: 1 }), Ok(()));
    let first_name = first.client.welcome().unwrap().you.clone();
    assert!(
        session.shows(&format!("{first_name} commands the robot")),
        "the robot's console shows who commands"
    );
    let held = Err(Refusal::HeldBy(first_name.clone()));
    assert_eq!(second.ask(ClientMessage::TakeControl { id: 1 }), held);
    second.wait("who commands", |b| {
        b.client.control().holder.as_deref() == Some(first_name.as_str())
    });
    assert_eq!(second.act(Action::Command(Command::Pause)), held);

    assert_eq!(first.act(Action::Start), Ok(()));
    assert_eq!(
        first.act(Action::NextRow),
        Err(Refusal::RowNotOver),
        "the next row waits for this one's end"
    );
    first.wait_long("a target awaiting approval", |b| {
        b.model().is_some_and(|m| m.awaiting.is_some())
    });
    assert_eq!(first.act(Action::Command(Command::Approve)), Ok(()));
    first.wait_long("the harvest past its gate", |b| {
        b.model()
            .is_some_and(|m| m.awaiting.is_none() && m.run == RunStatus::Running)
    });
    assert_eq!(first.act(Action::Command(Command::Abort)), Ok(()));
    // The e-stop from a browser that may command but does not hold control.
    assert_eq!(second.act(Action::Command(Command::EStop)), Ok(()));
    second.wait_long("the e-stop latched", |b| {
        phase_of(b) == Some(Phase::EStopped)
    });
    session.wait("the desktop console in e-stop", |m| {
        m.phase.0 == Phase::EStopped
    });
    let logged = session.log_texts();
    for said in [
        "took control",
        ": Start",
        ": approve",
        ": abort",
        ": e-stop",
    ] {
        assert!(
            logged
                .iter()
                .any(|l| l.contains("browser") && l.contains(said)),
            "the log says who sent {said:?}: {logged:?}"
        );
    }
}

#[test]
fn bad_input_is_refused_and_changes_nothing() {
    let mut session = WebSession::start(Gates::Targets);
    let mut browser = Browser::connect(session.addr(), &session.tokens.command);
    browser.wait("the welcome", |b| b.client.welcome().is_some());
    assert!(matches!(
        browser.garbage("{ not json"),
        Refusal::NotAMessage(_)
    ));
    let unknown = browser.garbage(r#"{"Act":{"id":1,"action":"Fly"}}"#);
    assert!(matches!(unknown, Refusal::NotAMessage(_)), "{unknown:?}");
    let oversized = format!(
        r#"{{"TakeControl":{{"id":1}}, "pad":"{}"}}"#,
        "x".repeat(20_000)
    );
    let bytes = oversized.len();
    assert_eq!(browser.garbage(&oversized), Refusal::TooLong { bytes });
    let pixels = ClientMessage::Pixels {
        id: 8,
        frames: Vec::new(),
    };
    assert_eq!(
        browser.ask(pixels),
        Err(Refusal::Live),
        "a live session's frames come with its updates"
    );
    assert_eq!(browser.binary(&[1, 2, 3]), Refusal::Binary { bytes: 3 });
    assert_eq!(browser.ask(ClientMessage::TakeControl { id: 9 }), Ok(()));
    // Approve before Start: the console's own rule refuses it, nothing is sent.
    let not_started = Refusal::NotNow {
        command: Command::Approve,
        why: Inadmissible::NotStarted.to_string(),
    };
    let early = browser.act(Action::Command(Command::Approve));
    assert_eq!(early, Err(not_started));
    let started = session.changes_within(Duration::from_millis(300), |m| m.run != RunStatus::Ready);
    assert!(!started, "nothing started");
    // Past the socket's own limit the link is closed, with the reason.
    let closed = browser.flood(2 * 1024 * 1024);
    assert!(closed, "a 2 MB message closes the link");
}

#[test]
fn losing_the_commanding_browser_pauses_the_harvest() {
    let mut session = WebSession::start(Gates::None);
    let mut watcher = Browser::connect(session.addr(), &session.tokens.view);
    let mut commander = Browser::connect(session.addr(), &session.tokens.command);
    commander.wait("the welcome", |b| b.client.welcome().is_some());
    assert_eq!(commander.ask(ClientMessage::TakeControl { id: 1 }), Ok(()));
    assert_eq!(commander.act(Action::Start), Ok(()));
    commander.wait_long("the harvest under way", |b| {
        b.model()
            .is_some_and(|m| m.run == RunStatus::Running && m.phase.0 != Phase::Home)
    });
    drop(commander);
    watcher.wait_long("the harvest paused", |b| phase_of(b) == Some(Phase::Paused));
    watcher.wait("nobody in control", |b| b.client.control().holder.is_none());
    let logged = session.log_texts();
    assert!(
        logged
            .iter()
            .any(|l| l.contains("lost its link while commanding")),
        "{logged:?}"
    );
}

/// Distinct colours (at 5 bits a channel) and the luminance's spread over `region` of `shot`
/// (x0, y0, x1, y1, pixels): a blank or uniform panel has few and none.
fn texture(shot: &image::RgbImage, region: [u32; 4]) -> (usize, f64) {
    let [x0, y0, x1, y1] = region;
    let mut colours = std::collections::HashSet::new();
    let mut lum = Vec::new();
    for y in y0..y1.min(shot.height()) {
        for x in x0..x1.min(shot.width()) {
            let [r, g, b] = shot.get_pixel(x, y).0;
            colours.insert((r >> 3, g >> 3, b >> 3));
            lum.push(0.299 * r as f64 + 0.587 * g as f64 + 0.114 * b as f64);
        }
    }
    let mean = lum.iter().sum::<f64>() / lum.len().max(1) as f64;
    let var = lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len().max(1) as f64;
    (colours.len(), var.sqrt())
}

#[test]
fn a_real_browser_shows_the_session_and_its_clicks_reach_the_harvester() {
    let mut session = WebSession::serving_the_client(Gates::Targets);
    let chromium = Chromium::launch();
    let mut page = chromium.page();
    page.open(&format!(
        "http://{}/?token={}",
        session.addr(),
        session.tokens.command
    ));
    page.wait("the console's first frames", 60.0, |s| {
        s["frames"].as_u64() > Some(3)
    });
    page.wait("a live frame in each feed", 60.0, |s| s["feeds"] == 2);
    // The token leaves the address bar (and so the history) once the page has it.
    assert_eq!(page.eval("location.search"), "");
    // The first feed, top left, and the 3D view in the middle (the panels' default sizes). A
    // panel never drawn is one or two flat colours; the scene and the frames bring dozens.
    let regions = [
        ("feed", [20, 120, 420, 300]),
        ("3D view", [480, 160, 1040, 500]),
    ];
    let drawn = |shot: &image::RgbImage| {
        regions.map(|(what, region)| {
            let (colours, spread) = texture(shot, region);
            (what, colours, spread, colours > 16 && spread > 8.0)
        })
    };
    let mut shot = page.screenshot();
    vader_testkit::wait::within(Duration::from_secs(20), || {
        shot = page.screenshot();
        drawn(&shot).iter().all(|r| r.3)
    });
    let out = std::env::temp_dir().join("vader-web-console.png");
    shot.save(&out).unwrap();
    for (what, colours, spread, ok) in drawn(&shot) {
        assert!(
            ok,
            "the {what} looks blank: {colours} colours, spread {spread:.1} (see {})",
            out.display()
        );
    }
    let desktop_phase = session.model().phase.0.to_string();
    let shown = page.wait("the phase", 10.0, |s| s["phase"].is_string());
    assert_eq!(shown["phase"], desktop_phase.as_str());

    page.click("Take control", 10.0);
    page.wait("control", 10.0, |s| s["holding"] == true);
    page.click("Start", 10.0);
    session.wait_long("a target at its gate", |m| m.awaiting.is_some());
    page.click("Approve", 20.0);
    session.wait_long("the approval taken", |m| {
        m.log.iter().any(|l| l.text == "approve: taken")
    });
    page.click("Abort", 60.0);
    session.wait_long("the abort taken", |m| {
        m.log.iter().any(|l| l.text == "abort: taken")
    });
    page.click("E-STOP", 10.0);
    session.wait("the e-stop latched", |m| m.phase.0 == Phase::EStopped);
    page.wait("the page in e-stop", 10.0, |s| {
        s["phase"] == Phase::EStopped.to_string().as_str()
    });
}

/// The times of a recording's live camera frames on the file's clock, s.
fn feeds(updates: &[(f64, Update)]) -> Vec<f64> {
    let times: Vec<f64> = updates
        .iter()
        .filter(|(_, u)| matches!(u, Update::Feed(_)))
        .map(|(t, _)| *t)
        .collect();
    assert!(!times.is_empty(), "the recording has live frames");
    times
}

/// The stamps of the frames a browser's feeds show.
fn stamps(browser: &Browser) -> Vec<f64> {
    let feeds = &browser.model().unwrap().feeds;
    feeds.iter().flatten().map(|f| f.view.frame.stamp).collect()
}

#[test]
fn browsers_review_a_recorded_session_each_on_its_own_cursor() {
    let file = recorded_session("review", 1);
    let review = ReviewSession::start(&file, placeholder_files());
    let updates = review.replay.updates.len();
    let mut first = Browser::connect(review.addr(), &review.tokens.view);
    let mut second = Browser::connect(review.addr(), &review.tokens.command);
    for browser in [&mut first, &mut second] {
        browser.wait("the whole recording", |b| {
            b.client.playback().is_some_and(|p| p.arrived() >= 1.0)
        });
        assert_eq!(browser.client.welcome().unwrap().served, Served::Review);
        let playback = browser.client.playback().unwrap();
        let end = review.replay.updates[updates - 1].0;
        assert!(
            (playback.end() - end).abs() < 1e-9,
            "{} {end}",
            playback.end()
        );
        assert!(!playback.harvests().is_empty(), "its harvest is listed");
    }
    // A recording takes no commands, whatever the token.
    assert_eq!(
        second.ask(ClientMessage::TakeControl { id: 1 }),
        Err(Refusal::Recording)
    );
    assert_eq!(
        second.act(Action::Command(Command::EStop)),
        Err(Refusal::Recording)
    );
    // The first browser goes to the last live frame; its pixels come from the file.
    let at = *feeds(&review.replay.updates).last().unwrap() + 0.01;
    first.client.playback_mut().unwrap().seek(at);
    first.review_until("the feed's pixels", |b| {
        b.model().unwrap().feeds.iter().flatten().any(|f| {
            let k = f.view.frame.intrinsics;
            f.view.frame.colour.len() == (k.width * k.height * 3) as usize
                && f.view.frame.colour.iter().any(|&c| c != 0)
        })
    });
    // The second stays where it was, at the start, showing other frames (if any).
    second.review_step();
    assert_eq!(second.client.playback().unwrap().time(), 0.0);
    let (shown_first, shown_second) = (stamps(&first), stamps(&second));
    assert!(
        shown_second.iter().all(|t| !shown_first.contains(t)),
        "{shown_first:?} {shown_second:?}"
    );
    // Its phase at the end is what the recording's own fold gives.
    let end = second.client.playback().unwrap().end();
    second.client.playback_mut().unwrap().seek(end);
    second.review_step();
    let mut folded = vader_ui::model::ConsoleModel::new(
        std::sync::Arc::new(vader_testkit::rig()),
        second.client.welcome().unwrap().settings,
        0.03,
    );
    for (_, update) in &review.replay.updates {
        folded.apply(update.clone());
    }
    assert_eq!(phase_of(&second), Some(folded.phase.0));
    assert_eq!(second.model().unwrap().cycles.len(), folded.cycles.len());
    // Asking for too many frames at once is refused.
    let wanted = WantedFrame {
        camera: "gripper camera".into(),
        stamp: 1,
        depth: false,
    };
    let asked = MAX_FRAMES_ASKED + 1;
    let too_many = ClientMessage::Pixels {
        id: 5,
        frames: vec![wanted; asked],
    };
    assert_eq!(second.ask(too_many), Err(Refusal::TooManyFrames { asked }));
    let _ = std::fs::remove_dir_all(file.parent().unwrap());
}

#[test]
fn a_real_browser_reviews_a_recorded_session() {
    let file = recorded_session("review-browser", 1);
    let review = ReviewSession::start(&file, built_client());
    let chromium = Chromium::launch();
    let mut page = chromium.page();
    page.open(&format!(
        "http://{}/?token={}",
        review.addr(),
        review.tokens.view
    ));
    page.wait("the whole recording", 60.0, |s| {
        s["review"]["arrived"].as_f64() >= Some(1.0)
    });
    // Jump from event to event until both cameras' frames are shown.
    let start = page.wait("the cursor", 10.0, |s| s["review"]["at"].is_number());
    assert_eq!(start["review"]["at"].as_f64(), Some(0.0));
    page.click("Next event", 10.0);
    let moved = page.wait("the cursor on the first event", 10.0, |s| {
        s["review"]["at"].as_f64() > Some(0.0)
    });
    let first_mark = moved["review"]["marks"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|m| m.as_f64())
        .find(|&m| m > 0.0)
        .unwrap();
    assert_eq!(moved["review"]["at"].as_f64(), Some(first_mark));
    let feed = feeds(&review.replay.updates)[0];
    while page.shown().unwrap()["review"]["at"].as_f64() < Some(feed + 1.0) {
        page.click("Next event", 10.0);
    }
    page.wait("the frames at the cursor", 30.0, |s| {
        s["feeds"] == 2 && s["review"]["in_flight"] == 0
    });
    let region = [20, 160, 420, 340];
    let mut shot = page.screenshot();
    vader_testkit::wait::within(Duration::from_secs(20), || {
        shot = page.screenshot();
        let (colours, spread) = texture(&shot, region);
        colours > 16 && spread > 8.0
    });
    let out = std::env::temp_dir().join("vader-web-review.png");
    shot.save(&out).unwrap();
    let (colours, spread) = texture(&shot, region);
    assert!(
        colours > 16 && spread > 8.0,
        "the recorded feed looks blank: {colours} colours, spread {spread:.1} (see {})",
        out.display()
    );
    // Nothing here commands: the page has no control to take.
    let shown = page.shown().unwrap();
    assert!(web_support::chromium::Page::button(&shown, "Take control").is_none());
    let _ = std::fs::remove_dir_all(file.parent().unwrap());
}

#[test]
fn vader_review_serves_a_session_without_a_window_until_stopped() {
    use std::io::Read;
    let file = recorded_session("review-cli", 1);
    let (mut vader, mut said, addr) = serving_review(&file, 0);
    let mut browser = Browser::connect(addr, REVIEW_TOKEN);
    browser.wait("the whole recording", |b| {
        b.client.playback().is_some_and(|p| p.arrived() >= 1.0)
    });
    signals::send(&vader, "TERM");
    let mut rest = String::new();
    said.read_to_string(&mut rest).unwrap();
    assert_eq!(vader.wait().unwrap().code(), Some(143), "{rest}");
    assert!(
        rest.contains("stopped by SIGTERM: stopped serving the session"),
        "{rest}"
    );
    let _ = std::fs::remove_dir_all(file.parent().unwrap());
}

/// Reads `vader`'s output until its web console's announcement; the address and the
/// commanding token.
fn announced(lines: &mut impl std::io::BufRead) -> (std::net::SocketAddr, String) {
    let mut said = String::new();
    while !said.contains("serving the web console") {
        assert!(lines.read_line(&mut said).unwrap() > 0, "{said}");
    }
    // "... and http://ADDR/?token=T (may command)"
    let commanding = said.rsplit("http://").next().unwrap();
    let url = commanding.split_whitespace().next().unwrap();
    let (addr, token) = url.split_once("/?token=").unwrap();
    (addr.parse().unwrap(), token.to_string())
}

#[test]
fn vader_with_no_window_runs_rows_for_the_browser_until_stopped() {
    use std::io::Read;
    let sessions = vader_testkit::scratch("web-headless");
    let _ = std::fs::remove_dir_all(&sessions);
    let mut vader = std::process::Command::new(env!("CARGO_BIN_EXE_vader"))
        .args(["--web-listen", "127.0.0.1:0", "--no-window", "--no-gello"])
        .args([
            "--perception",
            "noise",
            "--rate",
            "8",
            "--peppers",
            "2",
            "--seed",
            "7",
        ])
        .args(["--feed-hz", "0"])
        .arg("--sessions")
        .arg(&sessions)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("vader starts");
    let mut lines = std::io::BufReader::new(vader.stdout.take().unwrap());
    let (addr, token) = announced(&mut lines);
    let mut browser = Browser::connect(addr, &token);
    browser.wait("the welcome", |b| b.client.welcome().is_some());
    let first_model = browser.client.generation();
    assert_eq!(browser.ask(ClientMessage::TakeControl { id: 1 }), Ok(()));
    // The server answers before the session behind it is built: a browser that commands that
    // soon is told no session is running, and its Start is taken once one is.
    let started = vader_testkit::wait::within(Duration::from_secs(30), || {
        match browser.act(Action::Start) {
            Err(Refusal::NoSession) => false,
            outcome => {
                assert_eq!(outcome, Ok(()));
                true
            }
        }
    });
    assert!(started, "no session came up");
    browser.wait_long("the row harvested", |b| {
        b.model()
            .is_some_and(|m| matches!(m.run, RunStatus::Finished(_)))
    });
    assert_eq!(browser.act(Action::NextRow), Ok(()));
    browser.wait_long("the next row's session", |b| {
        b.client.generation() > first_model && b.model().is_some_and(|m| m.run == RunStatus::Ready)
    });
    signals::send(&vader, "TERM");
    let mut rest = String::new();
    lines.read_to_string(&mut rest).unwrap();
    assert_eq!(vader.wait().unwrap().code(), Some(143), "{rest}");
    assert!(
        rest.contains("the console stopped serving, the arms stopped"),
        "{rest}"
    );
    // Two rows, two recordings; the first holds the browser's commands, by name.
    let mut files: Vec<_> = std::fs::read_dir(&sessions)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 2, "{files:?}");
    let first_row = vader_app::console::review::load(&files[0]).unwrap();
    let logged: Vec<&str> = first_row
        .updates
        .iter()
        .filter_map(|(_, u)| match u {
            Update::Log(entry) => Some(entry.text.as_str()),
            _ => None,
        })
        .collect();
    assert!(
        logged
            .iter()
            .any(|l| l.ends_with(": Start") && l.starts_with("browser 1 at")),
        "{logged:?}"
    );
    assert!(
        logged.iter().any(|l| l.ends_with(": next row")),
        "{logged:?}"
    );
    let _ = std::fs::remove_dir_all(&sessions);
}

/// The viewing token the review commands are given.
const REVIEW_TOKEN: &str = "a-view-token-42";

/// `vader review FILE --web-listen 127.0.0.1:PORT --no-window`, once it serves; its output
/// (kept open: it says why it stopped) and the address it announced.
fn serving_review(
    file: &std::path::Path,
    port: u16,
) -> (
    std::process::Child,
    impl std::io::BufRead,
    std::net::SocketAddr,
) {
    use std::io::BufRead;
    let mut vader = std::process::Command::new(env!("CARGO_BIN_EXE_vader"))
        .arg("review")
        .arg(file)
        .args(["--web-listen", &format!("127.0.0.1:{port}"), "--no-window"])
        .args(["--web-view-token", REVIEW_TOKEN])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("vader starts");
    let mut lines = std::io::BufReader::new(vader.stdout.take().unwrap());
    let mut said = String::new();
    while !said.contains("serving the recorded session") {
        assert!(lines.read_line(&mut said).unwrap() > 0, "{said}");
    }
    // "... on http://ADDR/?token=T"
    let url = said.rsplit("http://").next().unwrap().trim();
    let (addr, token) = url.split_once("/?token=").unwrap();
    assert_eq!(token, REVIEW_TOKEN);
    (vader, lines, addr.parse().unwrap())
}

#[test]
fn a_real_browser_reconnects_by_itself_when_the_robot_comes_back() {
    let file = recorded_session("reconnect", 1);
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let (mut vader, _said, _) = serving_review(&file, port);
    let chromium = Chromium::launch();
    let mut page = chromium.page();
    page.open(&format!("http://127.0.0.1:{port}/?token={REVIEW_TOKEN}"));
    let whole =
        |s: &serde_json::Value| s["link"] == "open" && s["review"]["arrived"].as_f64() >= Some(1.0);
    page.wait("the whole recording", 60.0, whole);
    signals::send(&vader, "TERM");
    assert_eq!(vader.wait().unwrap().code(), Some(143));
    page.wait("the lost link", 10.0, |s| s["link"] != "open");
    let (mut again, _said_again, _) = serving_review(&file, port);
    page.wait("the link back, the recording again", 30.0, whole);
    signals::send(&again, "TERM");
    assert_eq!(again.wait().unwrap().code(), Some(143));
    let _ = std::fs::remove_dir_all(file.parent().unwrap());
}
