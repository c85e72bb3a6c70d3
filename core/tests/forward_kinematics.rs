//! Forward kinematics and Jacobian of the shipped xArm7 model.

mod common;

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Matrix4, Point3, UnitQuaternion, Vector3};
use vader_core::robot::{DOF, Joints};

fn assert_close(actual: Vector3<f64>, expected: Vector3<f64>, tol: f64, what: &str) {
    assert!(
        (actual - expected).norm() <= tol,
        "{what}: got {actual:?}, expected {expected:?}"
    );
}

#[test]
fn zero_pose_matches_the_xarm_zero() {
    let rig = common::rig();
    let model = &rig.arms[0].model;
    let poses = model.link_poses(&Joints::zeros());
    let flange = poses[model.link_index("link7").unwrap()];
    // UFactory gives the xArm7 flange at (206, 0, 120.5) mm at zero, pointing down.
    assert_close(
        flange.translation.vector,
        Vector3::new(0.206, 0.0, 0.1205),
        1e-12,
        "flange",
    );
    assert_close(flange * Vector3::z(), -Vector3::z(), 1e-12, "flange z axis");
    let tcp = model.tcp_pose(&Joints::zeros());
    assert_close(
        tcp.translation.vector,
        Vector3::new(0.206, 0.0, 0.1205 - 0.126),
        1e-12,
        "tcp",
    );
}

#[test]
fn hand_computed_poses() {
    let rig = common::rig();
    let model = &rig.arms[0].model;
    let flange = |q: Joints| model.link_poses(&q)[model.link_index("link7").unwrap()];

    // Joint 1 at +90 deg turns the folded arm about the base z axis.
    let mut q = Joints::zeros();
    q[0] = FRAC_PI_2;
    assert_close(
        flange(q).translation.vector,
        Vector3::new(0.0, 0.206, 0.1205),
        1e-12,
        "j1",
    );

    // Joint 2 at +90 deg pitches everything above the shoulder (z = 0.267) about +y.
    let mut q = Joints::zeros();
    q[1] = FRAC_PI_2;
    let f = flange(q);
    assert_close(
        f.translation.vector,
        Vector3::new(-0.1465, 0.0, 0.267 - 0.206),
        1e-12,
        "j2",
    );
    assert_close(f * Vector3::z(), -Vector3::x(), 1e-12, "j2 tool axis");

    // Joint 4 at +90 deg swings the forearm forward about the elbow at (0.0525, 0, 0.56):
    // the tool then points along +x.
    let mut q = Joints::zeros();
    q[3] = FRAC_PI_2;
    let f = flange(q);
    assert_close(
        f.translation.vector,
        Vector3::new(0.492, 0.0, 0.7135),
        1e-12,
        "j4",
    );
    assert_close(f * Vector3::z(), Vector3::x(), 1e-12, "j4 tool axis");
    let tcp = model.tcp_pose(&q);
    assert_close(
        tcp.translation.vector,
        Vector3::new(0.618, 0.0, 0.7135),
        1e-12,
        "j4 tcp",
    );

    // Joint 7 only spins the flange about its own axis.
    let mut q = Joints::zeros();
    q[6] = PI / 3.0;
    let f = flange(q);
    assert_close(
        f.translation.vector,
        Vector3::new(0.206, 0.0, 0.1205),
        1e-12,
        "j7",
    );
    assert_close(f * Vector3::z(), -Vector3::z(), 1e-12, "j7 tool axis");
}

/// Standard DH transform: Rz(theta) Tz(d) Tx(a) Rx(alpha), written out as a matrix.
fn dh(theta: f64, d: f64, a: f64, alpha: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        a * ct, //
        st,
        ct * ca,
        -ct * sa,
        a * st, //
        0.0,
        sa,
        ca,
        d, //
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

#[test]
fn fk_agrees_with_the_standard_dh_table() {
    // (d, a, alpha) from REFERENCE.md; theta_i = q_i.
    let table = [
        (0.267, 0.0, -FRAC_PI_2),
        (0.0, 0.0, FRAC_PI_2),
        (0.293, 0.0525, FRAC_PI_2),
        (0.0, 0.0775, FRAC_PI_2),
        (0.3425, 0.0, FRAC_PI_2),
        (0.0, 0.076, -FRAC_PI_2),
        (0.097, 0.0, 0.0),
    ];
    let rig = common::rig();
    let arm = &rig.arms[0];
    let flange_link = arm.model.link_index("link7").unwrap();
    let mut rng = common::rng(7);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..1000 {
        let q = common::random_joints(arm, &mut rng);
        let t = (0..DOF).fold(Matrix4::identity(), |t, i| {
            let (d, a, alpha) = table[i];
            t * dh(q[i], d, a, alpha)
        });
        let fk = arm.model.link_poses(&q)[flange_link].to_homogeneous();
        let position = (fk.fixed_view::<3, 1>(0, 3) - t.fixed_view::<3, 1>(0, 3)).norm();
        let rotation = (fk.fixed_view::<3, 3>(0, 0) - t.fixed_view::<3, 3>(0, 0)).norm();
        worst = (worst.0.max(position), worst.1.max(rotation));
    }
    assert!(worst.0 < 1e-9, "worst position disagreement {} m", worst.0);
    assert!(worst.1 < 1e-9, "worst rotation disagreement {}", worst.1);
}

#[test]
fn tools_cameras_and_tcp_sit_at_their_mounts() {
    let rig = common::rig();
    for arm in &rig.arms {
        let m = &arm.model;
        let tool = m.tool();
        let other = if tool == "gripper" {
            "cutter"
        } else {
            "gripper"
        };
        assert!(
            m.link_index(&format!("{other}_mount")).is_none(),
            "{tool} arm carries {other}"
        );
        let q = common::random_joints(arm, &mut common::rng(3));
        let poses = m.link_poses(&q);
        let flange = poses[m.link_index("link7").unwrap()];
        let tcp = flange.inverse() * poses[m.tcp_link()];
        assert_close(
            tcp.translation.vector,
            Vector3::new(0.0, 0.0, 0.126),
            1e-12,
            "tcp",
        );
        let cam = flange.inverse() * poses[m.camera_link().expect("tools carry a D405")];
        let mount = if tool == "gripper" {
            Vector3::new(0.0, 0.01, 0.093)
        } else {
            Vector3::new(0.0, -0.06, 0.107)
        };
        assert_close(cam.translation.vector, mount, 1e-12, "camera position");
        // The palm camera looks along the tool axis, image x along the flange x.
        assert_close(cam * Vector3::z(), Vector3::z(), 1e-12, "optical axis");
        assert_close(cam * Vector3::x(), Vector3::x(), 1e-12, "image x");
        // The camera body carries REFERENCE's quaternion (x, y, z, w) = (0.5, -0.5, 0.5, 0.5).
        let body = flange.inverse() * poses[m.link_index(&format!("{tool}_camera_link")).unwrap()];
        let expected =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.5, 0.5, -0.5, 0.5));
        assert!(body.rotation.angle_to(&expected) < 1e-12);
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let rig = common::rig();
    let arm = &rig.arms[1];
    let mut rng = common::rng(11);
    let h = 1e-6;
    for _ in 0..200 {
        let q = common::random_joints(arm, &mut rng);
        let jac = arm.model.jacobian(&q);
        let base: Isometry3<f64> = arm.model.tcp_pose(&q);
        for i in 0..DOF {
            let mut qh = q;
            qh[i] += h;
            let moved = arm.model.tcp_pose(&qh);
            let v = (moved.translation.vector - base.translation.vector) / h;
            let w = (moved.rotation * base.rotation.inverse()).scaled_axis() / h;
            let col = jac.column(i);
            assert!(
                (col.fixed_rows::<3>(0) - v).norm() < 1e-5,
                "linear column {i}"
            );
            assert!(
                (col.fixed_rows::<3>(3) - w).norm() < 1e-5,
                "angular column {i}"
            );
        }
    }
}

#[test]
fn rig_places_arms_at_their_mounts() {
    let rig = common::rig();
    let cutter = rig.arm("cutter").unwrap();
    // The mount pitches the base +90 deg about y: base z points at the plant row (+x).
    let q = Joints::zeros();
    let base_tcp = cutter.model.tcp_pose(&q).translation.vector;
    let platform_tcp = cutter.tcp_pose(&q).translation.vector;
    let expected = Point3::new(base_tcp.z, 0.52 + base_tcp.y, 0.5 - base_tcp.x);
    assert_close(
        platform_tcp,
        expected.coords,
        1e-12,
        "cutter tcp in the platform frame",
    );
    // Every link pose of the rig arm is the mount times the model's.
    let q = common::random_joints(cutter, &mut common::rng(5));
    for (a, b) in cutter
        .link_poses(&q)
        .iter()
        .zip(cutter.model.link_poses(&q))
    {
        assert!((a.to_homogeneous() - (cutter.mount * b).to_homogeneous()).norm() < 1e-12);
    }
}

#[test]
fn visual_geometry_is_the_collision_geometry() {
    let rig = common::rig();
    for arm in &rig.arms {
        let mut shapes = 0;
        for link in arm.model.links() {
            assert_eq!(link.visual, link.collision, "link {}", link.name);
            shapes += link.collision.len();
        }
        // Base, links 1-4, 6 and 7, the tool and its camera all carry geometry.
        assert!(shapes >= 12, "{} has only {shapes} shapes", arm.name);
    }
}
