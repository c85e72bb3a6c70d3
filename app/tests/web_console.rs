//! The web console's server against WebSocket clients: the desktop console runs a simulated
//! session with `--web-listen`'s server attached, and each "browser" here is a real WebSocket
//! client over loopback folding what it receives with the web console's own client logic
//! (`vader_web::client::Client`). Tokens, control, commands reaching the harvester, bad input
//! and a lost commanding link.

mod web_support;

use std::time::Duration;

use vader_core::harvest::{Command, Gates, Phase};
use vader_ui::action::Action;
use vader_ui::flow::RunStatus;
use vader_ui::model::Inadmissible;
use vader_ui::remote::{ClientMessage, Refusal, Rights};
use web_support::chromium::Chromium;
use web_support::{Browser, WebSession, phase_of};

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
    assert_eq!(first.ask(ClientMessage::TakeControl { id: 1 }), Ok(()));
    let first_name = first.client.welcome().unwrap().you.clone();
    let held = Err(Refusal::HeldBy(first_name.clone()));
    assert_eq!(second.ask(ClientMessage::TakeControl { id: 1 }), held);
    second.wait("who commands", |b| {
        b.client.control().holder.as_deref() == Some(first_name.as_str())
    });
    assert_eq!(second.act(Action::Command(Command::Pause)), held);

    assert_eq!(first.act(Action::Start), Ok(()));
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
