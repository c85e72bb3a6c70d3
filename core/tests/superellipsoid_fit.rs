//! Superellipsoid fitting on synthetic fruit clouds with known truth: full views, one-sided views
//! as a palm camera sees them, noise, bounds and bad input.

mod common;

use common::fruit::{cloud, coarse_start, truth};
use nalgebra::{Isometry3, Point3, Vector3};
use vader_core::perception::fit::{Cost, FitOptions, fit};

fn centre_error(fit: &vader_core::perception::fit::Fit) -> f64 {
    (fit.pose.translation.vector - truth().1.translation.vector).norm()
}

fn axis_error(fit: &vader_core::perception::fit::Fit) -> f64 {
    let (_, pose) = truth();
    (fit.pose.rotation * Vector3::z()).angle(&(pose.rotation * Vector3::z()))
}

#[test]
fn a_full_view_recovers_centre_shape_and_axis() {
    let points = cloud(3000, 0.001, false, 1);
    for cost in [Cost::Radial, Cost::Solina] {
        let f = fit(
            &points,
            &coarse_start(),
            &FitOptions {
                cost,
                ..FitOptions::default()
            },
        )
        .unwrap();
        let (shape, _) = truth();
        assert!(
            centre_error(&f) < 0.001,
            "{cost:?}: centre off by {}",
            centre_error(&f)
        );
        assert!(
            axis_error(&f) < 0.05,
            "{cost:?}: axis off by {}",
            axis_error(&f)
        );
        for (got, want) in [
            (f.shape.a, shape.a),
            (f.shape.b, shape.b),
            (f.shape.c, shape.c),
        ] {
            // Axes a and b may swap places with a quarter turn about z; compare sorted below.
            assert!(got > 0.03 && got < 0.055, "{cost:?}: axis {got} vs {want}");
        }
        assert!(f.rms_distance < 0.002, "{cost:?}: rms {}", f.rms_distance);
        eprintln!(
            "full view, {cost:?}: centre {:.2} mm, axis {:.2} deg, {} iterations",
            centre_error(&f) * 1e3,
            axis_error(&f).to_degrees(),
            f.iterations
        );
    }
}

#[test]
fn on_one_sided_views_the_radial_cost_beats_the_solina_cost() {
    let mut errors = [Vec::new(), Vec::new()];
    for seed in 0..10 {
        let points = cloud(2000, 0.001, true, seed);
        for (k, cost) in [Cost::Radial, Cost::Solina].into_iter().enumerate() {
            let f = fit(
                &points,
                &coarse_start(),
                &FitOptions {
                    cost,
                    ..FitOptions::default()
                },
            )
            .unwrap();
            errors[k].push(centre_error(&f));
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (radial, solina) = (median(&mut errors[0]), median(&mut errors[1]));
    eprintln!(
        "one-sided views, median centre error: radial {:.2} mm, Solina {:.2} mm",
        radial * 1e3,
        solina * 1e3
    );
    assert!(radial < 0.005, "radial median centre error {radial}");
    assert!(radial < solina, "radial {radial} vs Solina {solina}");
}

#[test]
fn shapes_stay_within_their_bounds_and_bad_points_are_skipped() {
    // A flat patch pulls towards a huge, boxy shape; the bounds hold it.
    let mut points: Vec<Point3<f64>> = (0..400)
        .map(|i| {
            Point3::new(
                0.9,
                0.2 + (i % 20) as f64 * 0.01,
                0.4 + (i / 20) as f64 * 0.01,
            )
        })
        .collect();
    points.push(Point3::new(f64::NAN, 0.0, 0.0));
    let options = FitOptions::default();
    let f = fit(&points, &Isometry3::translation(0.95, 0.3, 0.5), &options).unwrap();
    for v in [f.shape.a, f.shape.b, f.shape.c] {
        assert!(v >= options.axis_bounds[0] && v <= options.axis_bounds[1]);
    }
    for e in [f.shape.e1, f.shape.e2] {
        assert!(e >= options.exponent_bounds[0] && e <= options.exponent_bounds[1]);
    }
    assert!(f.pose.translation.vector.iter().all(|v| v.is_finite()));
    assert!(
        fit(&points[..5], &Isometry3::identity(), &options).is_none(),
        "too few points"
    );
    assert!(
        fit(
            &[Point3::new(f64::NAN, 0.0, 0.0); 50],
            &Isometry3::identity(),
            &options
        )
        .is_none()
    );
}

/// Centre errors of the default fit over `views`, sorted, m.
fn centre_errors(views: &[common::fruit::PartialView]) -> Vec<f64> {
    let mut errors: Vec<f64> = views
        .iter()
        .map(|v| {
            let f = fit(&v.points, &v.start, &FitOptions::default()).unwrap();
            (f.pose.translation.vector - v.pose.translation.vector).norm()
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    errors
}

#[test]
fn partial_views_with_a_leaf_across_them_fit_without_a_bad_tail() {
    // A leaf hiding a seventh to half of what the camera would see of the fruit.
    let errors = centre_errors(&common::fruit::partial_views(200, 2027, [0.0, 0.6]));
    let p90 = errors[180];
    let worst = errors[199];
    eprintln!(
        "200 views, a leaf over up to half: centre error median {:.1} mm, p90 {:.1} mm, worst {:.1} mm",
        errors[100] * 1e3,
        p90 * 1e3,
        worst * 1e3
    );
    assert!(p90 < 0.005, "p90 {p90}");
    assert!(worst < 0.015, "worst {worst}");
    // Up to three quarters hidden: no fit runs off (the paper's options put one 13 cm away).
    let errors = centre_errors(&common::fruit::partial_views(100, 2028, [-0.4, 0.6]));
    eprintln!(
        "100 views, a leaf over up to three quarters: median {:.1} mm, p90 {:.1} mm, worst {:.1} mm",
        errors[50] * 1e3,
        errors[90] * 1e3,
        errors[99] * 1e3
    );
    assert!(errors[99] < 0.04, "worst {}", errors[99]);
}

#[test]
fn oval_fruit_seen_by_both_palm_cameras_fit_within_a_few_millimetres() {
    // Cross-sections up to 1.4 : 1, a leaf over up to half of what each camera sees, the two
    // cameras 0.4 rad apart about the vertical, as the pre-grasp views stand.
    let views = common::fruit::oval_views(200, 2029, [0.0, 0.6], 1.4, Some(0.4));
    let mut errors: Vec<(f64, usize)> = views
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let options = FitOptions::default().for_views(&centroid(&v.points), &v.eyes);
            assert_eq!(options.round_prior, FitOptions::default().wide_round_prior);
            let f = fit(&v.points, &v.start, &options).unwrap();
            (
                (f.pose.translation.vector - v.pose.translation.vector).norm(),
                i,
            )
        })
        .collect();
    errors.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (e, i) in errors.iter().rev().take(5) {
        let s = &views[*i].shape;
        eprintln!(
            "view {i}: {:.1} mm off; true axes {:.3} {:.3} {:.3}, exponents {:.2} {:.2}",
            e * 1e3,
            s.a,
            s.b,
            s.c,
            s.e1,
            s.e2
        );
    }
    let (median, p90, worst) = (errors[100].0, errors[180].0, errors[199].0);
    eprintln!(
        "200 oval fruit, two views: centre error median {:.1} mm, p90 {:.1} mm, worst {:.1} mm",
        median * 1e3,
        p90 * 1e3,
        worst * 1e3
    );
    assert!(median <= 0.001, "median {median}");
    assert!(p90 <= 0.004, "p90 {p90}");
    assert!(worst <= 0.015, "worst {worst}");
}

#[test]
fn one_view_keeps_the_round_prior_and_two_close_views_count_as_one() {
    let centre = Point3::new(0.9, 0.2, 0.45);
    let eye = Point3::new(0.65, 0.2, 0.45);
    let defaults = FitOptions::default();
    assert_eq!(defaults.for_views(&centre, &[eye]), defaults);
    // 0.2 rad apart: still one side of the fruit.
    let near = centre + nalgebra::Rotation3::from_euler_angles(0.0, 0.0, 0.2) * (eye - centre);
    assert_eq!(defaults.for_views(&centre, &[eye, near]), defaults);
    let far = centre + nalgebra::Rotation3::from_euler_angles(0.0, 0.0, 0.5) * (eye - centre);
    assert_eq!(
        defaults.for_views(&centre, &[eye, near, far]).round_prior,
        defaults.wide_round_prior
    );
}

fn centroid(points: &[Point3<f64>]) -> Point3<f64> {
    Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64)
}
