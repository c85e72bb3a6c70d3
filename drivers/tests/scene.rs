//! Scene generation: randomisation within the configured ranges, determinism from the seed, and
//! exact save / load.

use nalgebra::Vector3;
use vader_drivers::sim::{Lighting, Scene, SceneConfig, SceneError, ScenePart};

fn config() -> SceneConfig {
    SceneConfig {
        peppers: 4,
        ..SceneConfig::default()
    }
}

#[test]
fn peppers_are_drawn_within_the_configured_ranges() {
    let c = config();
    for seed in 0..40 {
        let scene = Scene::generate(&c, seed).unwrap();
        assert_eq!(scene.peppers.len(), 4);
        for (i, p) in scene.peppers.iter().enumerate() {
            let centre = p.centre();
            for k in 0..3 {
                assert!(
                    centre[k] >= c.region.min[k] && centre[k] <= c.region.max[k],
                    "seed {seed} pepper {i} outside the region"
                );
            }
            let tilt = (p.pose.rotation * Vector3::z()).angle(&Vector3::z());
            assert!(tilt <= c.max_tilt + 1e-9, "tilt {tilt}");
            let width = 2.0 * p.shape.a.max(p.shape.b);
            assert!(
                width >= c.width[0] * 0.95 - 1e-9 && width <= c.width[1] * 1.05 + 1e-9,
                "width {width}"
            );
            assert!(2.0 * p.shape.c >= c.height[0] && 2.0 * p.shape.c <= c.height[1]);
            assert!(
                p.peduncle_radius >= c.peduncle_radius[0]
                    && p.peduncle_radius <= c.peduncle_radius[1]
            );
            // The peduncle leaves the fruit top and rises.
            let first = p.peduncle_points()[0];
            assert!(
                p.shape
                    .inside_outside(&p.pose.inverse_transform_point(&first))
                    < 1.0,
                "starts inside the fruit"
            );
            assert!(p.peduncle.last().unwrap()[2] > first.z);
            for q in scene.peppers.iter().skip(i + 1) {
                assert!((q.centre() - centre).norm() >= c.min_separation);
            }
        }
        assert_eq!(scene.branches.len(), 4);
        assert!(
            !scene.stems.is_empty() && scene.leaves.len() >= scene.stems.len() * c.leaves_per_plant
        );
    }
}

#[test]
fn tilts_cover_the_range() {
    let c = config();
    let tilts: Vec<f64> = (0..50)
        .flat_map(|seed| Scene::generate(&c, seed).unwrap().peppers)
        .map(|p| (p.pose.rotation * Vector3::z()).angle(&Vector3::z()))
        .collect();
    assert!(tilts.iter().any(|t| *t > 0.4), "strong tilts occur");
    assert!(tilts.iter().any(|t| *t < 0.1), "near-upright fruit occur");
}

#[test]
fn the_same_seed_gives_the_same_scene_and_another_seed_does_not() {
    let c = config();
    assert_eq!(
        Scene::generate(&c, 11).unwrap(),
        Scene::generate(&c, 11).unwrap()
    );
    assert_ne!(
        Scene::generate(&c, 11).unwrap(),
        Scene::generate(&c, 12).unwrap()
    );
}

#[test]
fn a_saved_scene_loads_back_identically() {
    let dir = vader_testkit::scratch("scene");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("scene.toml");
    let c = SceneConfig {
        lighting: Lighting::Evening,
        occlusion: 1.0,
        ..config()
    };
    let scene = Scene::generate(&c, 99).unwrap();
    scene.save(&path).unwrap();
    let loaded = Scene::load(&path).unwrap();
    assert_eq!(
        loaded, scene,
        "every float survives the round trip bit for bit"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_scene_files_are_rejected_with_the_reason() {
    let err = Scene::from_toml("seed = 1\nwhat = 2").unwrap_err();
    assert!(matches!(err, SceneError::Parse { .. }), "{err}");
    let missing = Scene::load(std::path::Path::new("/nonexistent/scene.toml")).unwrap_err();
    assert!(
        matches!(&missing, SceneError::Io { path, error }
            if path == "/nonexistent/scene.toml" && error.kind() == std::io::ErrorKind::NotFound),
        "{missing}"
    );

    let mut scene = Scene::generate(&config(), 3).unwrap();
    scene.peppers[1].shape.a = -0.01;
    let text = toml::to_string(&scene).unwrap();
    let err = Scene::from_toml(&text).unwrap_err();
    assert!(
        matches!(
            err,
            SceneError::UnusablePart {
                part: ScenePart::Pepper,
                index: 1
            }
        ),
        "{err}"
    );
}

#[test]
fn impossible_configurations_are_refused() {
    let crowded = SceneConfig {
        peppers: 40,
        min_separation: 0.3,
        ..SceneConfig::default()
    };
    assert!(matches!(
        Scene::generate(&crowded, 1),
        Err(SceneError::Crowded { peppers: 40, separation }) if separation == 0.3
    ));
    let inverted = SceneConfig {
        width: [0.1, 0.06],
        ..SceneConfig::default()
    };
    assert!(Scene::generate(&inverted, 1).is_err());
    let tilted = SceneConfig {
        max_tilt: 3.0,
        ..SceneConfig::default()
    };
    assert!(Scene::generate(&tilted, 1).is_err());
}
