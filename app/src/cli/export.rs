//! `vader export SESSION.mcap`: a recorded session's camera frames and their segmentation as an
//! ultralytics dataset (to grow the training set from the field: the masks are the model's own,
//! to correct before training), and its harvest cycles as a CSV of metrics.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail};
use vader_core::camera::PixelBox;
use vader_core::harvest::{CycleRecord, Event, Outcome, View};
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE};
use vader_drivers::sim::dataset::polygon::mask_polygon;
use vader_drivers::sim::dataset::{data_yaml, write_line};

use super::exit;
use crate::console::review;
use vader_ui::flow::Update;

/// Mask pieces smaller than this are left out of a label, px.
const MIN_AREA: usize = 10;
/// Every this many frames one goes to the validation split.
const VAL_EVERY: usize = 5;

/// Writes the exports asked for.
pub fn execute(
    session: &Path,
    dataset: Option<&Path>,
    metrics: Option<&Path>,
    out: &mut dyn Write,
) -> Result<i32> {
    if dataset.is_none() && metrics.is_none() {
        bail!("nothing to export: give --dataset DIR and/or --metrics FILE.csv");
    }
    let replay = review::load(session)?;
    for warning in &replay.warnings {
        writeln!(out, "warning: {warning}")?;
    }
    if let Some(folder) = dataset {
        let recorded: Vec<&View> = replay.updates.iter().flat_map(|(_, u)| u.views()).collect();
        let views: Vec<View> = recorded
            .iter()
            .filter_map(|v| replay.frames.restore(v))
            .collect();
        if views.len() < recorded.len() {
            writeln!(
                out,
                "warning: {} frames have no pixels in the file and are left out",
                recorded.len() - views.len()
            )?;
        }
        let labels = write_dataset(folder, session, &views)?;
        writeln!(
            out,
            "{}: {} frames, {labels} labelled instances",
            folder.display(),
            views.len()
        )?;
    }
    if let Some(file) = metrics {
        let cycles: Vec<&CycleRecord> = replay
            .updates
            .iter()
            .filter_map(|(_, u)| match u {
                Update::Harvest(Event::Cycle(c)) => Some(c.as_ref()),
                _ => None,
            })
            .collect();
        std::fs::write(file, metrics_csv(&cycles))
            .with_context(|| format!("cannot write {}", file.display()))?;
        writeln!(out, "{}: {} cycles", file.display(), cycles.len())?;
    }
    Ok(exit::OK)
}

/// Writes `images/{train,val}`, `labels/{train,val}` and `data.yaml`; returns the instances
/// labelled.
fn write_dataset(folder: &Path, session: &Path, views: &[View]) -> Result<usize> {
    let stem = session
        .file_stem()
        .map_or("session".into(), |s| s.to_string_lossy().into_owned());
    for split in ["train", "val"] {
        for kind in ["images", "labels"] {
            let dir = folder.join(kind).join(split);
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
    }
    std::fs::write(
        folder.join("data.yaml"),
        data_yaml("recorded", &["pepper", "peduncle"]),
    )
    .with_context(|| format!("cannot write {}", folder.display()))?;
    let mut labelled = 0;
    for (i, view) in views.iter().enumerate() {
        let split = if i % VAL_EVERY == VAL_EVERY - 1 {
            "val"
        } else {
            "train"
        };
        let name = format!("{stem}_{i:05}");
        let frame = &view.frame;
        let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
        let image = folder
            .join("images")
            .join(split)
            .join(format!("{name}.png"));
        image::save_buffer(&image, &frame.colour, w, h, image::ExtendedColorType::Rgb8)
            .with_context(|| format!("cannot write {}", image.display()))?;
        let whole = PixelBox {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        };
        let mut text = String::new();
        for d in &view.detections {
            if d.class != FRUIT && d.class != PEDUNCLE {
                continue;
            }
            if let Some(polygon) =
                mask_polygon(d.mask.region, MIN_AREA, |x, y| d.mask.contains(x, y))
            {
                write_line(&mut text, d.class, &polygon, whole);
                labelled += 1;
            }
        }
        let label = folder
            .join("labels")
            .join(split)
            .join(format!("{name}.txt"));
        std::fs::write(&label, text)
            .with_context(|| format!("cannot write {}", label.display()))?;
    }
    Ok(labelled)
}

/// One line per cycle: when, how it ended, the target, and where the time went.
fn metrics_csv(cycles: &[&CycleRecord]) -> String {
    let mut csv = String::from(
        "cycle,start_s,end_s,outcome,failure,detail,last_phase,row_m,target_x,target_y,target_z,quality,perception_planning_s,scan_s,approach_s,cut_s,storage_s,total_s\n",
    );
    for c in cycles {
        let (outcome, failure, detail) = match &c.outcome {
            Outcome::Completed => ("completed", String::new(), String::new()),
            Outcome::Failed { failure, detail } => ("failed", failure.to_string(), detail.clone()),
        };
        let t = &c.times;
        let p = c.target.centre;
        let _ = writeln!(
            csv,
            "{},{:.3},{:.3},{outcome},{},{},{},{:.3},{:.4},{:.4},{:.4},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
            c.index + 1,
            c.span.0,
            c.span.1,
            quoted(&failure),
            quoted(&detail),
            c.last_phase,
            c.row,
            p.x,
            p.y,
            p.z,
            c.target.quality,
            t.perception_planning,
            t.scan,
            t.approach,
            t.cut,
            t.storage,
            t.total()
        );
    }
    csv
}

/// A CSV field, quoted when it holds a comma, a quote or a line break.
fn quoted(field: &str) -> String {
    if field.contains([',', '"', '\n']) {
        format!("\"{}\"", field.replace('"', "\"\""))
    } else {
        field.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::quoted;

    #[test]
    fn csv_fields_are_quoted_only_when_needed() {
        assert_eq!(quoted("unreachable"), "unreachable");
        assert_eq!(quoted("missed, by 2 mm"), "\"missed, by 2 mm\"");
        assert_eq!(quoted("the \"cut\""), "\"the \"\"cut\"\"\"");
    }
}
