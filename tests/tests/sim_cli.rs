//! `vader sim`: dataset export, scene files and camera frames through the command line.

use std::path::{Path, PathBuf};

use vader_app::cli::exit;
use vader_tests::{scratch, vader};

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    out.sort();
    out
}

/// Checks one YOLO label file: class ids allowed, at least 3 points, coordinates in 0..1.
fn check_labels(path: &Path, classes: &[usize]) -> Vec<usize> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .map(|line| {
            let mut fields = line.split_whitespace();
            let class: usize = fields.next().unwrap().parse().unwrap();
            assert!(
                classes.contains(&class),
                "{}: class {class}",
                path.display()
            );
            let coords: Vec<f64> = fields.map(|f| f.parse().unwrap()).collect();
            assert!(
                coords.len() >= 6 && coords.len().is_multiple_of(2),
                "{}: {line}",
                path.display()
            );
            assert!(
                coords.iter().all(|c| (0.0..=1.0).contains(c)),
                "{}: {line}",
                path.display()
            );
            class
        })
        .collect()
}

#[test]
fn dataset_export_writes_both_layouts_with_splits_and_valid_labels() {
    let dir = scratch("dataset");
    let run = vader(&[
        "sim",
        "dataset",
        "--out",
        dir.to_str().unwrap(),
        "--images",
        "10",
        "--seed",
        "4",
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    assert!(
        run.stdout.contains("wrote 10 frames (coarse, full)"),
        "{}",
        run.stdout
    );

    let coarse = dir.join("coarse");
    assert_eq!(files(&coarse.join("images/train")).len(), 8);
    assert_eq!(files(&coarse.join("images/val")).len(), 2);
    let yaml = std::fs::read_to_string(coarse.join("data.yaml")).unwrap();
    assert!(
        yaml.contains("train: images/train")
            && yaml.contains("0: pepper")
            && !yaml.contains("peduncle")
    );
    for layout in ["fine", "full"] {
        let yaml = std::fs::read_to_string(dir.join(layout).join("data.yaml")).unwrap();
        assert!(
            yaml.contains("0: pepper") && yaml.contains("1: peduncle") && yaml.contains("2: stem"),
            "{layout}"
        );
    }
    // The full layout labels the coarse frames with all three classes.
    let (mut full_peduncles, mut full_stems) = (0, 0);
    for split in ["train", "val"] {
        for image in files(&dir.join("full/images").join(split)) {
            let name = image.file_name().unwrap();
            assert_eq!(
                std::fs::read(&image).unwrap(),
                std::fs::read(coarse.join("images").join(split).join(name)).unwrap()
            );
            let label = dir
                .join("full/labels")
                .join(split)
                .join(image.with_extension("txt").file_name().unwrap());
            let classes = check_labels(&label, &[0, 1, 2]);
            full_peduncles += classes.iter().filter(|c| **c == 1).count();
            full_stems += classes.iter().filter(|c| **c == 2).count();
        }
    }
    assert!(full_peduncles > 0);
    assert!(
        full_stems >= 10,
        "stems and branches are labelled in the full layout ({full_stems})"
    );

    let mut fruit = 0;
    for split in ["train", "val"] {
        for image in files(&coarse.join("images").join(split)) {
            let decoded = image::open(&image).unwrap();
            assert_eq!((decoded.width(), decoded.height()), (848, 480));
            let label = coarse
                .join("labels")
                .join(split)
                .join(image.with_extension("txt").file_name().unwrap());
            fruit += check_labels(&label, &[0]).len();
        }
    }
    assert!(fruit >= 10, "most frames show fruit ({fruit} polygons)");

    let (mut peduncles, mut stems) = (0, 0);
    let fine_images = files(&dir.join("fine/images/train"));
    assert!(!fine_images.is_empty());
    for image in &fine_images {
        let label = dir
            .join("fine/labels/train")
            .join(image.with_extension("txt").file_name().unwrap());
        let classes = check_labels(&label, &[0, 1, 2]);
        assert!(
            classes.contains(&0),
            "every crop holds its fruit: {}",
            label.display()
        );
        peduncles += classes.iter().filter(|c| **c == 1).count();
        stems += classes.iter().filter(|c| **c == 2).count();
    }
    assert!(peduncles > 0, "peduncles are labelled in the fine layout");
    assert!(
        stems > 0,
        "the branches near each fruit are labelled in the fine layout"
    );

    let manifest = std::fs::read_to_string(dir.join("manifest.toml")).unwrap();
    for lighting in ["indoor", "sunny", "shaded", "evening"] {
        assert!(
            manifest.contains(&format!("lighting = \"{lighting}\"")),
            "every lighting condition appears"
        );
    }

    // The same seed renders the same dataset, byte for byte.
    let again = scratch("dataset-again");
    assert_eq!(
        vader(&[
            "sim",
            "dataset",
            "--out",
            again.to_str().unwrap(),
            "--images",
            "10",
            "--seed",
            "4"
        ])
        .code,
        exit::OK
    );
    for rel in [
        "coarse/images/train/000003.png",
        "coarse/labels/val/000004.txt",
        "fine/labels/train/000000_1.txt",
        "manifest.toml",
    ] {
        let (a, b) = (std::fs::read(dir.join(rel)), std::fs::read(again.join(rel)));
        assert!(a.is_ok() && a.ok() == b.ok(), "{rel} differs between runs");
    }
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&again).ok();
}

#[test]
fn a_saved_scene_renders_the_same_frames_as_its_seed() {
    let dir = scratch("scene");
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("scene.toml");
    let run = vader(&[
        "sim",
        "scene",
        "--seed",
        "17",
        "--out",
        scene.to_str().unwrap(),
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    let from_file = dir.join("file");
    let from_seed = dir.join("seed");
    assert_eq!(
        vader(&[
            "sim",
            "frame",
            "--scene",
            scene.to_str().unwrap(),
            "--out",
            from_file.to_str().unwrap()
        ])
        .code,
        exit::OK
    );
    let run = vader(&[
        "sim",
        "frame",
        "--seed",
        "17",
        "--out",
        from_seed.to_str().unwrap(),
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    assert!(
        run.stdout.contains("gripper camera: 848x480"),
        "{}",
        run.stdout
    );
    for name in [
        "gripper_colour.png",
        "gripper_depth.png",
        "cutter_class.png",
    ] {
        assert_eq!(
            std::fs::read(from_file.join(name)).unwrap(),
            std::fs::read(from_seed.join(name)).unwrap(),
            "{name}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_sim_arguments_and_files_fail_clearly() {
    let run = vader(&["sim", "dataset", "--images", "3"]);
    assert_eq!(run.code, exit::USAGE);
    assert!(run.stderr.contains("--out"), "{}", run.stderr);

    let dir = scratch("bad-scene");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "seed = \"not a number\"").unwrap();
    let run = vader(&[
        "sim",
        "frame",
        "--scene",
        bad.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(
        run.stderr.contains("bad.toml") && run.stderr.contains("not a scene file"),
        "{}",
        run.stderr
    );
    let scene = dir.join("scene.toml");
    let run = vader(&[
        "sim",
        "scene",
        "--occlusion",
        "2",
        "--out",
        scene.to_str().unwrap(),
    ]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(run.stderr.contains("occlusion"), "{}", run.stderr);
    assert!(!scene.exists(), "nothing is written for a refused scene");
    std::fs::remove_dir_all(&dir).ok();
}
