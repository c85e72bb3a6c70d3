//! `vader fit`: perception tools on files.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use nalgebra::{Unit, Vector3};
use serde_json::json;
use vader_core::perception::cloud::centroid;
use vader_core::perception::fit::{Cost, FitOptions, fit};
use vader_core::perception::ply::read_points;
use vader_core::perception::pose::coarse_frame;

use crate::cli::exit;

/// The fit's data term on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CostArg {
    /// Radial distance to the surface (the default: more accurate on one-sided views).
    Radial,
    /// The paper's Solina-Bajcsy residual.
    Solina,
}

/// Fits a superellipsoid to a PLY cloud and prints the result as JSON.
pub fn fit_cloud(
    cloud: &Path,
    axis_hint: Option<&[f64]>,
    cost: CostArg,
    out: &mut dyn Write,
) -> Result<i32> {
    let points = read_points(cloud)?;
    let hint = match axis_hint {
        None => Vector3::z_axis(),
        Some([x, y, z]) => Unit::try_new(Vector3::new(*x, *y, *z), 1e-9)
            .filter(|v| v.iter().all(|c| c.is_finite()))
            .context("--axis-hint must be a finite, non-zero vector")?,
        Some(other) => bail!(
            "--axis-hint needs 3 comma-separated values, got {}",
            other.len()
        ),
    };
    let start = coarse_frame(
        &centroid(&points).expect("read_points returns points"),
        &hint,
    );
    let options = FitOptions {
        cost: match cost {
            CostArg::Radial => Cost::Radial,
            CostArg::Solina => Cost::Solina,
        },
        ..FitOptions::default()
    };
    let started = std::time::Instant::now();
    let Some(result) = fit(&points, &start, &options) else {
        writeln!(
            out,
            "{}",
            json!({ "error": "too few finite points to fit", "points": points.len() })
        )?;
        return Ok(exit::NEGATIVE);
    };
    let elapsed = started.elapsed();
    let q = result.pose.rotation;
    let axis = q * Vector3::z();
    let report = json!({
        "center": result.pose.translation.vector.as_slice(),
        "axes": [result.shape.a, result.shape.b, result.shape.c],
        "exponents": [result.shape.e1, result.shape.e2],
        "rotation": { "quaternion_xyzw": [q.i, q.j, q.k, q.w] },
        "axis": axis.as_slice(),
        "cost": format!("{cost:?}").to_lowercase(),
        "points": points.len(),
        "rms_distance": result.rms_distance,
        "iterations": result.iterations,
        "time_ms": elapsed.as_secs_f64() * 1e3,
    });
    writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
    Ok(exit::OK)
}
