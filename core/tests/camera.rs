//! The pinhole model: projection and back-projection invert each other, look-at gives an upright
//! optical frame, and crops grow as the pipeline grows them.

use nalgebra::{Point3, Vector3};
use vader_core::camera::{Intrinsics, PixelBox, look_at};

fn d405() -> Intrinsics {
    Intrinsics {
        width: 848,
        height: 480,
        fx: 421.31,
        fy: 421.31,
        cx: 419.27,
        cy: 244.69,
    }
}

#[test]
fn back_projection_inverts_projection() {
    let k = d405();
    for p in [
        Point3::new(0.01, -0.02, 0.2),
        Point3::new(-0.1, 0.05, 0.45),
        Point3::new(0.0, 0.0, 0.07),
    ] {
        let px = k.project(&p).unwrap();
        let q = k.back_project(px.x, px.y, p.z);
        assert!((q - p).norm() < 1e-12);
    }
    assert!(
        k.project(&Point3::new(0.0, 0.0, -0.1)).is_none(),
        "nothing behind the camera"
    );
    let centre = k.project(&Point3::new(0.0, 0.0, 1.0)).unwrap();
    assert_eq!((centre.x, centre.y), (k.cx, k.cy));
}

#[test]
fn look_at_points_z_at_the_target_with_y_down() {
    let eye = Point3::new(0.6, 0.2, 0.5);
    let target = Point3::new(0.9, 0.25, 0.45);
    let pose = look_at(&eye, &target, &Vector3::z()).unwrap();
    let forward = pose.rotation * Vector3::z();
    assert!((forward - (target - eye).normalize()).norm() < 1e-12);
    assert!(
        (pose.rotation * Vector3::y()).z < 0.0,
        "image y points down"
    );
    assert!(
        (pose.rotation * Vector3::x()).z.abs() < 1e-12,
        "image x is level"
    );
    let in_camera = pose.inverse_transform_point(&target);
    assert!(in_camera.x.abs() < 1e-12 && in_camera.y.abs() < 1e-12 && in_camera.z > 0.0);
    assert!(look_at(&eye, &eye, &Vector3::z()).is_none());
    assert!(
        look_at(&eye, &(eye + Vector3::z()), &Vector3::z()).is_none(),
        "straight up has no roll"
    );
}

#[test]
fn crops_grow_by_a_factor_of_the_larger_side_and_stay_in_the_image() {
    let b = PixelBox {
        x0: 100,
        y0: 200,
        x1: 150,
        y1: 220,
    };
    assert_eq!(
        b.grown(0.6, 848, 480),
        PixelBox {
            x0: 70,
            y0: 170,
            x1: 180,
            y1: 250
        }
    );
    let edge = PixelBox {
        x0: 5,
        y0: 400,
        x1: 105,
        y1: 470,
    };
    assert_eq!(
        edge.grown(0.6, 848, 480),
        PixelBox {
            x0: 0,
            y0: 340,
            x1: 165,
            y1: 480
        }
    );
}

#[test]
fn a_crop_copies_the_pixels_inside_the_box() {
    // A 4 x 3 image whose pixel (x, y) holds (x, y, 7).
    let rgb: Vec<u8> = (0..3u8)
        .flat_map(|y| (0..4u8).flat_map(move |x| [x, y, 7]))
        .collect();
    let b = PixelBox {
        x0: 1,
        y0: 1,
        x1: 3,
        y1: 3,
    };
    assert_eq!(
        b.crop_rgb(&rgb, 4),
        vec![1, 1, 7, 2, 1, 7, 1, 2, 7, 2, 2, 7]
    );
}
