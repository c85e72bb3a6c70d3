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
        /// The point cloud file, as given.
        path: String,
        /// The OS error.
        #[source]
        error: std::io::Error,
    },
    /// The file is not PLY or has no usable vertices.
    #[error("{path}: not a usable PLY point cloud: {problem}")]
    Format {
        /// The point cloud file, as given.
        path: String,
        /// What was wrong.
        problem: String,
    },
    /// The header declares more elements than the bytes after it could hold (refused before
    /// the parser would reserve room for them).
    #[error(
        "{path}: not a usable PLY point cloud: the header declares {declared} elements, and only {body} bytes follow it"
    )]
    Truncated {
        /// The point cloud file, as given.
        path: String,
        /// Elements the header declares.
        declared: u64,
        /// Bytes after the header.
        body: u64,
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

/// Refuses a header whose element counts cannot fit the data after it. The header ends at the
/// first line that is `end_header`, as the parser reads it.
/// Returns the declared count and the bytes after the header when they cannot fit.
fn overdeclared(bytes: &[u8]) -> Option<(u64, u64)> {
    let mut declared = 0u64;
    let mut at = 0;
    for line in bytes.split(|&b| b == b'\n') {
        at += line.len() + 1;
        let line = String::from_utf8_lossy(line);
        let line = line.trim();
        if line == "end_header" {
            let body = bytes.len().saturating_sub(at) as u64;
            return (declared > body).then_some((declared, body));
        }
        if let Some(count) = line
            .strip_prefix("element ")
            .and_then(|rest| rest.split_whitespace().last()?.parse::<u64>().ok())
        {
            declared = declared.saturating_add(count);
        }
    }
    // No header end: the parser says what is wrong.
    None
}

/// Reads the vertices of a PLY file as points; every vertex needs finite numeric x, y and z.
pub fn read_points(path: &Path) -> Result<Vec<Point3<f64>>, PlyError> {
    let bytes = std::fs::read(path).map_err(|error| PlyError::Io {
        path: path.display().to_string(),
        error,
    })?;
    parse_points(&bytes, path)
}

/// The vertices of PLY data, as [`read_points`] reads a file; `path` only names it in errors.
/// Every element count in the header must fit the bytes after it (each element takes at least
/// one): the parser reserves room for what a header declares, and a 600-byte file declaring half
/// a billion vertices took it past 2 GB (found by fuzzing, `tests/fuzz-regressions/ply_cloud/`).
pub fn parse_points(bytes: &[u8], path: &Path) -> Result<Vec<Point3<f64>>, PlyError> {
    let shown = path.display().to_string();
    let format = |problem: String| PlyError::Format {
        path: shown.clone(),
        problem,
    };
    if let Some((declared, body)) = overdeclared(bytes) {
        return Err(PlyError::Truncated {
            path: shown,
            declared,
            body,
        });
    }
    let mut reader = std::io::Cursor::new(bytes);
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut reader)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<Point3<f64>>, PlyError> {
        parse_points(text.as_bytes(), Path::new("t.ply"))
    }

    const HEADER: &str = "ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nend_header\n";

    #[test]
    fn a_header_declaring_more_than_follows_is_refused_before_parsing() {
        let text = HEADER.replace("{n}", "4000000000") + "0 0 0\n";
        assert!(
            matches!(
                parse(&text),
                Err(PlyError::Truncated {
                    declared: 4_000_000_000,
                    body: 6,
                    ..
                })
            ),
            "{:?}",
            parse(&text)
        );
        // An `end_header` inside a comment does not end the header early.
        let hidden = text.replace("ply\n", "ply\ncomment end_header\n");
        assert!(parse(&hidden).is_err());
        // What fits is read.
        let fine = HEADER.replace("{n}", "2") + "0 0 0.5\n1 2 3\n";
        assert_eq!(parse(&fine).unwrap()[1], Point3::new(1.0, 2.0, 3.0));
    }
}
