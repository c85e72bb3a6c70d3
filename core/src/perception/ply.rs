//! Point clouds from PLY files (ASCII and binary, through ply-rs): the `vertex` element's x, y
//! and z, in any numeric type.

use std::path::Path;

use nalgebra::Point3;
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};
use thiserror::Error;

/// A PLY file that cannot be used.
#[derive(Debug, Error)]
pub enum PlyError {
    /// The file cannot be read.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        error: std::io::Error,
    },
    /// The file is not PLY or has no usable vertices.
    #[error("{path}: not a usable PLY point cloud: {problem}")]
    Format {
        /// The file.
        path: String,
        /// What was wrong.
        problem: String,
    },
}

fn number(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

/// The parser's multi-line messages on one line.
fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Reads the vertices of a PLY file as points; every vertex needs finite numeric x, y and z.
pub fn read_points(path: &Path) -> Result<Vec<Point3<f64>>, PlyError> {
    let file = std::fs::File::open(path).map_err(|error| PlyError::Io {
        path: path.display().to_string(),
        error,
    })?;
    parse_points(&mut std::io::BufReader::new(file), path)
}

/// The vertices of the PLY data `reader` gives, as [`read_points`] reads a file; `path` only
/// names it in errors.
pub fn parse_points(
    reader: &mut impl std::io::BufRead,
    path: &Path,
) -> Result<Vec<Point3<f64>>, PlyError> {
    let shown = path.display().to_string();
    let format = |problem: String| PlyError::Format {
        path: shown.clone(),
        problem,
    };
    let ply = Parser::<DefaultElement>::new()
        .read_ply(reader)
        .map_err(|e| format(one_line(&e.to_string())))?;
    let vertices = ply
        .payload
        .get("vertex")
        .ok_or_else(|| format("no `vertex` element".into()))?;
    let mut points = Vec::with_capacity(vertices.len());
    for (i, v) in vertices.iter().enumerate() {
        let coordinate = |name: &str| {
            v.get(name)
                .and_then(number)
                .filter(|x| x.is_finite())
                .ok_or_else(|| format(format!("vertex {i} has no finite numeric `{name}`")))
        };
        points.push(Point3::new(
            coordinate("x")?,
            coordinate("y")?,
            coordinate("z")?,
        ));
    }
    if points.is_empty() {
        return Err(format("no vertices".into()));
    }
    Ok(points)
}
