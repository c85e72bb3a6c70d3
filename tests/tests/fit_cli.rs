//! `vader fit CLOUD.ply`: ASCII and binary PLY clouds in, JSON out; bad files refused clearly.

use std::path::PathBuf;

use vader_app::cli::exit;
use vader_tests::vader;

fn scratch(name: &str) -> PathBuf {
    let dir = vader_testkit::scratch(&format!("fit-{name}"));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Points on an upright superellipsoid (a 0.04, b 0.035, c 0.05, e1 0.6, e2 0.9) at (0.9, 0.2, 0.45).
fn fruit_points() -> Vec<[f32; 3]> {
    let (a, b, c, e1, e2) = (0.04f64, 0.035, 0.05, 0.6, 0.9);
    let pow = |x: f64, e: f64| x.signum() * x.abs().powf(e);
    let mut out = Vec::new();
    for i in 0..40 {
        for j in 0..60 {
            let eta = -1.5 + 3.0 * i as f64 / 39.0;
            let omega = -3.1 + 6.2 * j as f64 / 59.0;
            let x = a * pow(eta.cos(), e1) * pow(omega.cos(), e2);
            let y = b * pow(eta.cos(), e1) * pow(omega.sin(), e2);
            let z = c * pow(eta.sin(), e1);
            out.push([(0.9 + x) as f32, (0.2 + y) as f32, (0.45 + z) as f32]);
        }
    }
    out
}

fn ascii_ply(points: &[[f32; 3]]) -> String {
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment synthetic fruit\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    );
    for p in points {
        s.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    s
}

fn binary_ply(points: &[[f32; 3]]) -> Vec<u8> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nend_header\n",
        points.len()
    );
    let mut bytes = header.into_bytes();
    for p in points {
        for v in p {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        bytes.push(200);
    }
    bytes
}

fn check_report(stdout: &str) {
    let report: serde_json::Value =
        serde_json::from_str(stdout).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    let centre: Vec<f64> = report["center"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (got, want) in centre.iter().zip([0.9, 0.2, 0.45]) {
        assert!((got - want).abs() < 1e-3, "centre {centre:?}");
    }
    let mut axes: Vec<f64> = report["axes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        (axes[2] - 0.05).abs() < 2e-3,
        "the fruit axis stays along z: {axes:?}"
    );
    axes.truncate(2);
    axes.sort_by(f64::total_cmp);
    assert!(
        (axes[0] - 0.035).abs() < 2e-3 && (axes[1] - 0.04).abs() < 2e-3,
        "{axes:?}"
    );
    assert_eq!(
        report["rotation"]["quaternion_xyzw"]
            .as_array()
            .unwrap()
            .len(),
        4
    );
    assert!(report["rms_distance"].as_f64().unwrap() < 1e-3);
    assert_eq!(report["points"].as_u64().unwrap(), 2400);
    assert!(report["time_ms"].as_f64().unwrap() > 0.0);
}

#[test]
fn ascii_and_binary_clouds_fit_to_the_same_fruit() {
    let dir = scratch("ok");
    let points = fruit_points();
    let ascii = dir.join("fruit.ply");
    std::fs::write(&ascii, ascii_ply(&points)).unwrap();
    let binary = dir.join("fruit_binary.ply");
    std::fs::write(&binary, binary_ply(&points)).unwrap();
    for path in [&ascii, &binary] {
        let run = vader(&["fit", path.to_str().unwrap(), "--axis-hint", "0.1,0,1"]);
        assert_eq!(run.code, exit::OK, "{}", run.stderr);
        check_report(&run.stdout);
    }
    let run = vader(&["fit", ascii.to_str().unwrap(), "--cost", "solina"]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    assert!(run.stdout.contains("\"cost\": \"solina\""));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn files_that_are_not_point_clouds_are_refused() {
    let dir = scratch("bad");
    let cases = [
        ("text.ply", "this is not a ply file\n".to_string(), "not a usable PLY"),
        ("faces.ply", "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n3 0 1 2\n".to_string(), "no `vertex`"),
        ("nan.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\nnan 0 0\n".to_string(), "not a usable PLY"),
        ("truncated.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n".to_string(), "not a usable PLY"),
    ];
    for (name, text, needle) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let run = vader(&["fit", path.to_str().unwrap()]);
        assert_eq!(run.code, exit::FAILURE, "{name}: {}", run.stdout);
        assert!(
            run.stderr.contains(name) && run.stderr.contains(needle),
            "{name}: {}",
            run.stderr
        );
        assert_eq!(
            run.stderr.trim_end().lines().count(),
            1,
            "one line: {}",
            run.stderr
        );
    }
    let missing = vader(&["fit", "/nonexistent/cloud.ply"]);
    assert_eq!(missing.code, exit::FAILURE);
    assert!(missing.stderr.contains("/nonexistent/cloud.ply"));
    let few = dir.join("few.ply");
    std::fs::write(&few, ascii_ply(&fruit_points()[..5])).unwrap();
    let run = vader(&["fit", few.to_str().unwrap()]);
    assert_eq!(run.code, exit::NEGATIVE, "{}", run.stdout);
    let run = vader(&["fit", few.to_str().unwrap(), "--axis-hint", "0,0,0"]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(run.stderr.contains("--axis-hint"));
    std::fs::remove_dir_all(&dir).ok();
}
