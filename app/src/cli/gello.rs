//! `vader gello`: a GELLO station. It opens the leader arms (Dynamixel buses, one per arm, as
//! the station file describes; or simulated leaders with `--sim`), resolves each joint's turn
//! nearest the rig's home pose, and streams the readings to the console; `--calibrate` finds
//! the quarter-turn offsets with the leaders held in the home pose and writes the file.
//! Also `vader simulate dynamixel`: a servo bus on a pseudo-terminal for any Dynamixel client.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use vader_core::robot::{Joints, Rig};
use vader_core::teleop::calibrate;
use vader_drivers::dynamixel::{
    GelloConfig, GelloLeader, LeaderScript, LeaderTrajectory, SimBus, SimGello, SimPort,
};
use vader_drivers::link::{Station, StationConfig};
use vader_drivers::pace::percentile;

use super::exit;

/// The station's options.
#[derive(Debug, Args)]
pub struct GelloArgs {
    /// Station file: bus rate, each leader arm's port and joint map (default:
    /// assets/gello.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Serial device of each leader arm, in the rig's order (replaces the file's ports).
    #[arg(long = "port", value_name = "DEV")]
    pub ports: Vec<String>,
    /// The console to stream to.
    #[arg(long, value_name = "URL", default_value = "ws://127.0.0.1:7341")]
    pub connect: String,
    /// The console's token (default: $VADER_GELLO_TOKEN).
    #[arg(long, value_name = "TOKEN")]
    pub token: Option<String>,
    /// Leader reads per second.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// This station's name in the console.
    #[arg(long, default_value = "gello")]
    pub name: String,
    /// Only watch: do not ask for control.
    #[arg(long)]
    pub watch: bool,
    /// Simulated leaders (servos on pseudo-terminals, waving around the rig's home pose)
    /// instead of the file's ports.
    #[arg(long, conflicts_with = "ports")]
    pub sim: bool,
    /// With --sim: replay this recorded leader trajectory (CSV: `t`, then `armN_j1`..`armN_j7`
    /// in rad and optionally `armN_trigger` per arm) instead of waving around home.
    #[arg(long, value_name = "FILE.csv", requires = "sim")]
    pub trajectory: Option<PathBuf>,
    /// Hold the leaders in the rig's home pose: find the offsets and write the station file
    /// here, then exit.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["sim", "watch"])]
    pub calibrate: Option<PathBuf>,
    /// How long a servo may take to answer, ms.
    #[arg(long, default_value_t = 20)]
    pub bus_timeout_ms: u64,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    pub seconds: Option<f64>,
}

/// The shipped GELLO station file.
fn default_config() -> PathBuf {
    super::shipped("assets/gello.toml")
}

/// Runs the station (or the calibration).
pub fn execute(rig: &Rig, args: &GelloArgs, out: &mut dyn Write) -> Result<i32> {
    // Before the first line says it serves: a signal from then on stops it cleanly.
    let stop = crate::stop::install()?;
    let path = args.config.clone().unwrap_or_else(default_config);
    let mut config = GelloConfig::load(&path)?;
    if config.arm.len() != rig.arms.len() {
        bail!(
            "{} describes {} leader arms; the rig has {}",
            path.display(),
            config.arm.len(),
            rig.arms.len()
        );
    }
    if !args.ports.is_empty() {
        if args.ports.len() != config.arm.len() {
            bail!(
                "--port given {} times; give one per leader arm ({})",
                args.ports.len(),
                config.arm.len()
            );
        }
        for (arm, port) in config.arm.iter_mut().zip(&args.ports) {
            arm.port = port.clone();
        }
    }
    let homes = rig.homes();
    // The simulated leaders live as long as the station.
    let sim = if args.sim {
        let maps: Vec<_> = config.arm.iter().map(|a| a.map.clone()).collect();
        let script = match &args.trajectory {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read {}", path.display()))?;
                LeaderTrajectory::from_csv(&text, rig.arms.len())
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
                    .script()
            }
            None => waving_operator(homes.clone()),
        };
        let gello = SimGello::start(&maps, script)?;
        config = gello.config.clone();
        Some(gello)
    } else {
        None
    };
    let mut leader = GelloLeader::open(&args.name, &config, args.bus_timeout_ms)?;
    if let Some(target) = &args.calibrate {
        return write_calibration(&mut leader, &config, &homes, target, out);
    }
    leader.resolve_near(&homes)?;
    let token = match &args.token {
        Some(t) => t.clone(),
        None => std::env::var("VADER_GELLO_TOKEN")
            .context("no token: give --token or set VADER_GELLO_TOKEN (the console shows its token under Devices)")?,
    };
    let station = Station::spawn(
        StationConfig {
            url: args.connect.clone(),
            token,
            name: args.name.clone(),
            rate_hz: args.rate,
            control: !args.watch,
            retry: Duration::from_millis(500),
        },
        Box::new(leader),
    )?;
    let ports: Vec<&str> = config.arm.iter().map(|a| a.port.as_str()).collect();
    writeln!(
        out,
        "GELLO station {}: {} leader arms on {} streaming to {} at {} Hz",
        args.name,
        config.arm.len(),
        ports.join(", "),
        args.connect,
        args.rate
    )?;
    out.flush()?;
    let started = Instant::now();
    let mut reported = Instant::now();
    while args
        .seconds
        .is_none_or(|s| started.elapsed().as_secs_f64() < s)
    {
        if station.finished() || stop.requested() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
        if reported.elapsed() >= Duration::from_secs(1) {
            reported = Instant::now();
            report(&station, out)?;
        }
    }
    drop(sim);
    station.stop()?;
    Ok(stop.exit(
        "the station closed its link; the console holds the arms where they stand",
        out,
    )?)
}

/// One status line: the role, counts and the round trip's percentiles.
fn report(station: &Station, out: &mut dyn Write) -> Result<()> {
    let s = station.stats();
    let mut rtts = s.rtts.iter().rev().take(200).copied().collect::<Vec<_>>();
    rtts.sort_unstable();
    let pick = |q: f64| {
        percentile(&rtts, q).map_or("-".to_string(), |d| {
            format!("{:.2} ms", d.as_secs_f64() * 1e3)
        })
    };
    let role = s.role.map_or("not connected".to_string(), |r| {
        format!("{r:?}").to_lowercase()
    });
    writeln!(
        out,
        "{role}: read {}, sent {}, acked {}, round trip p50 {} p99 {}{}",
        s.read,
        s.sent,
        s.acked,
        pick(0.5),
        pick(0.99),
        s.last_problem
            .map(|p| format!(" ({p})"))
            .unwrap_or_default()
    )?;
    out.flush()?;
    Ok(())
}

fn write_calibration(
    leader: &mut GelloLeader,
    config: &GelloConfig,
    homes: &[Joints],
    target: &Path,
    out: &mut dyn Write,
) -> Result<i32> {
    let raw = leader.raw()?;
    let mut calibrated = config.clone();
    for (i, ((arm, raw), home)) in calibrated.arm.iter_mut().zip(&raw).zip(homes).enumerate() {
        let map = &arm.map;
        arm.map = calibrate(map.ids, map.signs, map.trigger, raw, home)
            .with_context(|| format!("leader arm {}", i + 1))?;
        writeln!(out, "arm {}: offsets {:?} rad", i + 1, arm.map.offsets)?;
    }
    let text = calibrated.to_toml()?;
    std::fs::write(target, text).with_context(|| format!("cannot write {}", target.display()))?;
    writeln!(out, "wrote {}", target.display())?;
    Ok(exit::OK)
}

/// The simulated station's operator: the leaders wave joints 1, 4 and 6 around the home pose.
fn waving_operator(homes: Vec<Joints>) -> LeaderScript {
    Box::new(move |t| {
        let s = 0.2 * (std::f64::consts::TAU * 0.2 * t).sin();
        homes
            .iter()
            .map(|home| {
                let mut q = *home;
                q[0] += s;
                q[3] += 0.6 * s;
                q[5] += 0.8 * s;
                (q, Some(0.5 + 0.5 * (std::f64::consts::TAU * 0.1 * t).sin()))
            })
            .collect()
    })
}

/// Parses servo ids: `1-8`, `1,2,5` or a mix (`1-3,7`).
pub fn parse_ids(spec: &str) -> Result<Vec<u8>> {
    let mut ids = Vec::new();
    for part in spec.split(',').map(str::trim) {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        let parse = |v: &str| -> Result<u8> {
            let id: u8 = v
                .trim()
                .parse()
                .with_context(|| format!("--ids: `{v}` is not a servo id"))?;
            if id > 252 {
                bail!("--ids: {id} is beyond the last servo id, 252");
            }
            Ok(id)
        };
        let (a, b) = (parse(a)?, parse(b)?);
        if a > b {
            bail!("--ids: {part} runs backwards");
        }
        ids.extend(a..=b);
    }
    ids.sort_unstable();
    ids.dedup();
    Ok(ids)
}

/// `vader simulate dynamixel`: serves simulated XL330 servos on a pseudo-terminal and prints
/// its path, until a stop signal (or `seconds`).
pub fn simulate_bus(ids: &str, seconds: Option<f64>, out: &mut dyn Write) -> Result<i32> {
    // Before the first line says it serves: a signal from then on stops it cleanly.
    let stop = crate::stop::install()?;
    let ids = parse_ids(ids)?;
    let bus = Arc::new(Mutex::new(SimBus::new(ids.iter().copied())));
    let port = SimPort::spawn(bus).context("cannot open a pseudo-terminal")?;
    writeln!(
        out,
        "simulated Dynamixel bus (protocol 2.0, XL330-M288 servos {}): {}",
        ids.iter().map(u8::to_string).collect::<Vec<_>>().join(","),
        port.path()
    )?;
    out.flush()?;
    let started = Instant::now();
    while seconds.is_none_or(|s| started.elapsed().as_secs_f64() < s) && !stop.requested() {
        std::thread::sleep(Duration::from_millis(50));
    }
    drop(port);
    Ok(stop.exit("the simulated bus closed", out)?)
}

#[cfg(test)]
mod tests {
    use super::parse_ids;

    #[test]
    fn servo_ids_parse_as_ranges_and_lists() {
        assert_eq!(parse_ids("1-8").unwrap(), (1..=8).collect::<Vec<u8>>());
        assert_eq!(parse_ids("7, 1-3,2").unwrap(), [1, 2, 3, 7]);
        assert!(parse_ids("3-1").is_err());
        assert!(parse_ids("1-x").is_err());
        assert!(parse_ids("253").is_err());
    }
}
