//! The real `vader` binary under Xvfb: it opens the console on the simulator, harvests a pepper,
//! and the screen then shows both camera feeds and the 3D view (not blank).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use vader_app::console::playback;
use vader_app::console::review;
use vader_core::harvest::Outcome;
use vader_core::record::channels;
use vader_core::record::messages::CycleMessage;
use vader_record::Recording;

use x11rb::connection::Connection;
use x11rb::protocol::xproto::{ConnectionExt, ImageFormat};

/// An X server of its own, stopped on drop.
mod signals;

struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start(width: u32, height: u32) -> Xvfb {
        // The first display number from a per-process start that no other server holds.
        let number = (0..100)
            .map(|k| 90 + (std::process::id() + k) % 100)
            .find(|n| !Path::new(&format!("/tmp/.X{n}-lock")).exists())
            .expect("a free X display number");
        let display = format!(":{number}");
        let child = Command::new("Xvfb")
            .args([
                &display,
                "-screen",
                "0",
                &format!("{width}x{height}x24"),
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb runs (./setup installs it: Debian package xvfb)");
        let socket = PathBuf::from(format!("/tmp/.X11-unix/X{number}"));
        let began = Instant::now();
        while !socket.exists() {
            assert!(
                began.elapsed() < Duration::from_secs(20),
                "Xvfb did not come up"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        Xvfb { child, display }
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The whole screen of `display` as RGB rows.
fn screenshot(display: &str) -> image::RgbImage {
    let (conn, screen) = x11rb::connect(Some(display)).expect("connects to Xvfb");
    let root = &conn.setup().roots[screen];
    let (w, h) = (root.width_in_pixels, root.height_in_pixels);
    let reply = conn
        .get_image(ImageFormat::Z_PIXMAP, root.root, 0, 0, w, h, !0)
        .expect("asks for the image")
        .reply()
        .expect("gets the image");
    // 24-bit depth comes as 32 bits per pixel, blue first.
    image::RgbImage::from_fn(w as u32, h as u32, |x, y| {
        let i = ((y * w as u32 + x) * 4) as usize;
        image::Rgb([reply.data[i + 2], reply.data[i + 1], reply.data[i]])
    })
}

/// How many distinct colours (to 4 bits a channel) a region of `image` holds.
fn colours(image: &image::RgbImage, x: std::ops::Range<u32>, y: std::ops::Range<u32>) -> usize {
    let mut seen = std::collections::HashSet::new();
    for yy in y {
        for xx in x.clone() {
            let p = image.get_pixel(xx, yy).0;
            seen.insert([p[0] >> 4, p[1] >> 4, p[2] >> 4]);
        }
    }
    seen.len()
}

/// More distinct colours than a feed's placeholder or an undrawn texture holds (about ten: its
/// grey and the caption's anti-aliased text). A camera image holds hundreds, and a few dozen even
/// when the camera looks at bare soil.
const FEED_COLOURS: usize = 40;

fn repository() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

#[test]
fn the_console_harvests_a_pepper_and_shows_the_feeds_and_the_scene() {
    let x = Xvfb::start(1600, 1000);
    let runtime = vader_testkit::scratch("xdg");
    std::fs::create_dir_all(&runtime).unwrap();
    let sessions = runtime.join("sessions");
    let mut vader = Command::new(env!("CARGO_BIN_EXE_vader"))
        .current_dir(repository())
        .args(["--start", "--rate", "4", "--peppers", "1", "--seed", "6"])
        .arg("--sessions")
        .arg(&sessions)
        .env("DISPLAY", &x.display)
        .env("RUST_LOG", "vader_app=info,vader_ui=info")
        .env("XDG_RUNTIME_DIR", &runtime)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("vader starts");
    let stderr = vader.stderr.take().expect("piped");
    let (lines, log) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = lines.send(line);
        }
    });
    let began = Instant::now();
    let mut seen = Vec::new();
    let harvested = loop {
        match log.recv_timeout(Duration::from_secs(1)) {
            Ok(line) => {
                let (done, over) = (line.contains("completed in"), line.contains("harvest over"));
                seen.push(line);
                if done || over {
                    break done;
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => break false,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
        if began.elapsed() > Duration::from_secs(400) {
            break false;
        }
    };
    // Let a frame or two be drawn with the fruit in the bin, then look until both feeds show a
    // camera image: a feed whose camera sweeps past the soil or the platform holds few colours for
    // a moment, one that never draws (its placeholder) stays at a handful.
    let feeds = [(20..420, 90..300), (20..420, 330..540)];
    let feed_colours = |shot: &image::RgbImage| feeds.clone().map(|(xs, ys)| colours(shot, xs, ys));
    std::thread::sleep(Duration::from_secs(2));
    let mut shot = screenshot(&x.display);
    let deadline = Instant::now() + Duration::from_secs(5);
    while !feed_colours(&shot).iter().all(|&n| n > FEED_COLOURS) && Instant::now() < deadline {
        // Paced by the console's log: a new line or half a second, whichever comes first.
        if let Ok(line) = log.recv_timeout(Duration::from_millis(500)) {
            seen.push(line);
        }
        shot = screenshot(&x.display);
    }
    // Stopped as the system stops a service: the window closes, the arms stop and the
    // recording is closed with its summary, which the official MCAP library reads.
    signals::send(&vader, "TERM");
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(status) = vader.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "the console ignored SIGTERM");
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut said = String::new();
    std::io::Read::read_to_string(&mut vader.stdout.take().unwrap(), &mut said).unwrap();
    assert_eq!(status.code(), Some(143), "{said}");
    assert!(
        said.contains("stopped by SIGTERM: the window closed"),
        "{said}"
    );
    let file = std::fs::read_dir(&sessions)
        .expect("the session was recorded")
        .flatten()
        .next()
        .expect("one file")
        .path();
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::read::Summary::read(&bytes).unwrap();
    assert!(summary.is_some_and(|s| s.stats.is_some_and(|s| s.message_count > 0)));
    let recording = Recording::open(&file).unwrap();
    assert!(recording.warnings.is_empty(), "{:?}", recording.warnings);
    let (cycles, _) = recording.decode::<CycleMessage>(&channels::CYCLES);
    if harvested {
        assert!(
            cycles.iter().any(|(_, c)| c.outcome == Outcome::Completed),
            "{cycles:?} {:?}",
            recording.warnings
        );
        // Review lists it among the session's harvests.
        let playback = playback::of(review::load(&file).unwrap());
        let harvest = &playback.harvests()[0];
        assert_eq!(harvest.outcome, "harvested");
        assert!(harvest.span.0 < harvest.span.1 && harvest.span.1 <= playback.end());
        // Exported: the cycle's metrics, and the frames with the model's masks as a dataset.
        let (dataset, metrics) = (runtime.join("dataset"), runtime.join("metrics.csv"));
        let export = Command::new(env!("CARGO_BIN_EXE_vader"))
            .arg("export")
            .arg(&file)
            .arg("--dataset")
            .arg(&dataset)
            .arg("--metrics")
            .arg(&metrics)
            .output()
            .expect("vader export runs");
        let said = String::from_utf8_lossy(&export.stdout);
        assert!(
            export.status.success(),
            "{said} {}",
            String::from_utf8_lossy(&export.stderr)
        );
        let csv = std::fs::read_to_string(&metrics).unwrap();
        assert!(
            csv.lines()
                .nth(1)
                .is_some_and(|l| l.starts_with("1,") && l.contains(",completed,")),
            "{csv}"
        );
        let labels: usize = std::fs::read_dir(dataset.join("labels/train"))
            .unwrap()
            .flatten()
            .map(|f| std::fs::read_to_string(f.path()).unwrap().lines().count())
            .sum();
        assert!(labels > 0, "no instance labelled: {said}");
        assert!(dataset.join("data.yaml").is_file());
    }
    let out = std::env::temp_dir().join("vader-console-window.png");
    shot.save(&out).unwrap();
    assert!(
        harvested,
        "no cycle completed; the console said:\n{}",
        seen.join("\n")
    );
    // The left panel holds both feeds, one above the other; the middle the 3D view. An empty
    // feed (its placeholder) or an undrawn view holds a handful of colours.
    for (i, n) in feed_colours(&shot).into_iter().enumerate() {
        assert!(
            n > FEED_COLOURS,
            "feed {i} looks blank ({n} colours; see {})",
            out.display()
        );
    }
    let n = colours(&shot, 500..1200, 150..650);
    assert!(
        n > 20,
        "the 3D view looks blank ({n} colours; see {})",
        out.display()
    );
    // Both arms are drawn: light grey, lit, over a large part of the view.
    let grey = (500..1200)
        .flat_map(|x| (150..650).map(move |y| (x, y)))
        .filter(|&(x, y)| {
            let [r, g, b] = shot.get_pixel(x, y).0;
            r > 150 && r.abs_diff(g) < 12 && r.abs_diff(b) < 16
        })
        .count();
    assert!(
        grey > 5_000,
        "the arms are not in the 3D view ({grey} grey pixels; see {})",
        out.display()
    );
}
