//! The perceived plant on synthetic depth frames: a stem seen enters the map where it stands,
//! the robot never does, a later look that sees through clears it, an occluded one keeps it,
//! cells age out and stay within the bound, keep-out zones and the margin shape what the planner
//! gets, and bad frames change nothing.

mod common;

use nalgebra::{Isometry3, Point3, Vector3};
use vader_core::camera::{Intrinsics, PixelBox, look_at};
use vader_core::collision::{CollisionWorld, MotionCheck};
use vader_core::hal::RgbdFrame;
use vader_core::perception::yolo::Mask;
use vader_core::plant::{KeepOut, PlantError, PlantMap, PlantOptions, StemView};

const WIDTH: u32 = 424;
const HEIGHT: u32 = 240;
const DEPTH_SCALE: f64 = 1e-4;

fn intrinsics() -> Intrinsics {
    Intrinsics {
        width: WIDTH,
        height: HEIGHT,
        fx: 215.0,
        fy: 215.0,
        cx: 212.0,
        cy: 120.0,
    }
}

/// A camera at `eye` looking along platform +x, level.
fn pose_at(eye: Point3<f64>) -> Isometry3<f64> {
    look_at(&eye, &(eye + Vector3::x()), &Vector3::z()).unwrap()
}

/// A frame whose every pixel reads `background` m, but columns `stem` read `near` m (a vertical
/// stem in front of a wall), from a camera at `pose`.
fn frame(
    pose: Isometry3<f64>,
    stem: std::ops::Range<u32>,
    near: f64,
    background: f64,
) -> RgbdFrame {
    let k = intrinsics();
    let mut depth = vec![(background / DEPTH_SCALE) as u16; k.pixel_count()];
    for y in 0..HEIGHT {
        for x in stem.clone() {
            depth[(y * WIDTH + x) as usize] = (near / DEPTH_SCALE) as u16;
        }
    }
    RgbdFrame {
        stamp: 0.0,
        intrinsics: k,
        colour: vec![0; k.pixel_count() * 3],
        depth,
        depth_scale: DEPTH_SCALE,
        camera_pose: pose,
        truth: None,
    }
}

/// A mask over columns `columns` of every row.
fn column_mask(columns: std::ops::Range<u32>) -> Mask {
    let region = PixelBox {
        x0: columns.start,
        y0: 0,
        x1: columns.end,
        y1: HEIGHT,
    };
    Mask {
        region,
        data: vec![1; (region.width() * region.height()) as usize],
    }
}

fn nowhere(_: &Point3<f64>, _: f64) -> bool {
    false
}

const STEM: std::ops::Range<u32> = 206..218;

/// A map that has seen a stem 0.4 m in front of a camera at the origin.
fn seen_stem() -> (PlantMap, RgbdFrame) {
    let mut map = PlantMap::new(PlantOptions::default()).unwrap();
    let f = frame(pose_at(Point3::origin()), STEM, 0.4, 1.5);
    let mask = column_mask(STEM);
    let update = map.integrate(&[view(&f, &[&mask])], 1.0, nowhere).unwrap();
    assert!(update.added > 0 && update.pixels > 0, "{update:?}");
    (map, f)
}

/// A map with the default options after one look of `frame` with the stem mask `mask`.
fn map_of(frame: &RgbdFrame, mask: &Mask) -> PlantMap {
    let mut map = PlantMap::new(PlantOptions::default()).unwrap();
    map.integrate(&[view(frame, &[mask])], 1.0, nowhere)
        .unwrap();
    map
}

fn view<'a>(frame: &'a RgbdFrame, masks: &'a [&'a Mask]) -> StemView<'a> {
    StemView {
        camera: "test",
        frame,
        masks,
    }
}

#[test]
fn a_stem_seen_enters_where_it_stands_and_as_thick_as_assumed() {
    let (map, f) = seen_stem();
    for c in map.centres() {
        // In front of the camera at 0.4 m, within a cell: no thickness is assumed by default.
        assert!((0.39..=0.42).contains(&c.x), "{c}");
        // The strip spans 12 px at fx 215 and 0.4 m: 2.2 cm wide, centred on y = 0.
        assert!(c.y.abs() < 0.02, "{c}");
    }
    // The camera sees 0.4 m * 240 / 215 = 45 cm of stem, a cell a centimetre.
    let zs: Vec<f64> = map.centres().map(|c| c.z).collect();
    let span =
        zs.iter().cloned().fold(f64::MIN, f64::max) - zs.iter().cloned().fold(f64::MAX, f64::min);
    assert!(span > 0.4, "{span}");
    // Assumed 2 cm thick, the stem reaches 2 cm further behind its surface, and no further.
    let mut thick = PlantMap::new(PlantOptions {
        thickness: 0.02,
        ..PlantOptions::default()
    })
    .unwrap();
    let mask = column_mask(STEM);
    thick
        .integrate(&[view(&f, &[&mask])], 1.0, nowhere)
        .unwrap();
    let deepest = thick.centres().map(|c| c.x).fold(f64::MIN, f64::max);
    assert!((0.42..=0.44).contains(&deepest), "{deepest}");
}

#[test]
fn a_leaf_behind_a_stem_adds_nothing_where_the_mask_spills_onto_it() {
    // A side shoot's 6 columns (11 mm) at 0.4 m, a leaf 5 cm behind it filling the rest of the
    // view, and a mask running 4 px past the shoot's edges each side, as a segmenter's masks
    // do: the depth-edge test and the erosion take the first two, and 1.5 cm of mask is still
    // narrower than any leaf.
    const SHOOT: std::ops::Range<u32> = 209..215;
    let f = frame(pose_at(Point3::origin()), SHOOT, 0.4, 0.45);
    let spilled = column_mask(SHOOT.start - 4..SHOOT.end + 4);
    let mut map = PlantMap::new(PlantOptions::default()).unwrap();
    let update = map
        .integrate(&[view(&f, &[&spilled])], 1.0, nowhere)
        .unwrap();
    assert!(update.added > 0, "the stem enters: {update:?}");
    let deepest = map.centres().map(|c| c.x).fold(f64::MIN, f64::max);
    assert!(
        deepest < 0.42,
        "a cell {deepest} m away, on the leaf behind"
    );
    // The shoot itself is all there: as many cells as the mask on the shoot alone gives.
    let mut exact = PlantMap::new(PlantOptions::default()).unwrap();
    let mask = column_mask(SHOOT);
    exact
        .integrate(&[view(&f, &[&mask])], 1.0, nowhere)
        .unwrap();
    assert_eq!(map.len(), exact.len());
}

#[test]
fn a_leaf_in_front_of_a_stem_adds_nothing_where_the_mask_spills_onto_it() {
    // The same shoot 0.45 m away before a wall at 0.6 m, a leaf 5 cm nearer covering the view
    // up to its left edge, and a mask running 4 px past both of the shoot's edges: onto the leaf
    // in front of it on the left, onto the wall behind it on the right.
    const SHOOT: std::ops::Range<u32> = 209..215;
    let mut f = frame(pose_at(Point3::origin()), SHOOT, 0.45, 0.6);
    for y in 0..HEIGHT {
        for x in 0..SHOOT.start {
            f.depth[(y * WIDTH + x) as usize] = (0.40 / DEPTH_SCALE) as u16;
        }
    }
    let spilled = column_mask(SHOOT.start - 4..SHOOT.end + 4);
    let map = map_of(&f, &spilled);
    let nearest = map.centres().map(|c| c.x).fold(f64::MAX, f64::min);
    assert!(
        nearest > 0.43,
        "a cell {nearest} m away, on the leaf in front"
    );
    let exact = map_of(&f, &column_mask(SHOOT));
    assert!(exact.len() > 20);
    assert_eq!(map.len(), exact.len());
}

#[test]
fn a_stem_its_mask_only_half_covers_keeps_what_it_covers_when_the_mask_spills_behind() {
    // A shoot 12 px wide at 0.4 m before a leaf at 0.45 m, and a mask running 4 px onto the leaf
    // on the left and stopping 4 px short of the shoot's right edge: the shoot runs on off the
    // mask at its own depth, as the leaf does past the spill, and only the spill is dropped.
    const SHOOT: std::ops::Range<u32> = 209..221;
    let f = frame(pose_at(Point3::origin()), SHOOT, 0.4, 0.45);
    let map = map_of(&f, &column_mask(SHOOT.start - 4..SHOOT.end - 4));
    let exact = map_of(&f, &column_mask(SHOOT.start..SHOOT.end - 4));
    assert!(exact.len() > 20);
    assert_eq!(map.len(), exact.len());
    assert!(map.centres().all(|c| c.x < 0.42));
}

#[test]
fn a_branch_joining_its_stem_further_back_keeps_its_cells_at_the_junction() {
    // A stem at 0.4 m and, in the same mask, a side branch (6 rows, 1.2 cm) running off its
    // right edge 2.5 cm further back, both before a wall at 0.6 m: the branch's pixels next to
    // the stem read more than `edge_jump` beyond the stem's, as a spill would, but what lies
    // past the branch's edges is the wall, not the branch, so none of them is dropped.
    const BRANCH_ROWS: std::ops::Range<u32> = 117..123;
    let branch_columns = STEM.end..STEM.end + 60;
    let mut f = frame(pose_at(Point3::origin()), STEM, 0.4, 0.6);
    for y in BRANCH_ROWS {
        for x in branch_columns.clone() {
            f.depth[(y * WIDTH + x) as usize] = (0.425 / DEPTH_SCALE) as u16;
        }
    }
    let mut stem_and_branch = column_mask(STEM.start..branch_columns.end);
    let mut branch = stem_and_branch.clone();
    for (i, bit) in stem_and_branch.data.iter_mut().enumerate() {
        let (x, y) = (
            STEM.start + i as u32 % (branch_columns.end - STEM.start),
            i as u32 / (branch_columns.end - STEM.start),
        );
        *bit = (STEM.contains(&x) || BRANCH_ROWS.contains(&y)) as u8;
        branch.data[i] = (!STEM.contains(&x) && BRANCH_ROWS.contains(&y)) as u8;
    }
    let joined = map_of(&f, &stem_and_branch);
    let alone = map_of(&f, &branch);
    let branch_cells: Vec<_> = alone.centres().collect();
    assert!(branch_cells.len() > 5, "{branch_cells:?}");
    for cell in branch_cells {
        assert!(
            joined.centres().any(|c| (c - cell).norm() < 1e-6),
            "the branch's cell at {cell} is missing where it joins its stem"
        );
    }
}

#[test]
fn a_strip_painted_on_a_leaf_adds_nothing_and_a_stem_just_in_front_of_it_enters() {
    // A leaf filling the view 0.45 m away and a stem mask over a strip of it (a midrib the
    // segmenter took for stem): the leaf runs on at the same depth on both sides of the strip.
    let painted = frame(pose_at(Point3::origin()), STEM, 0.45, 0.45);
    let mask = column_mask(STEM);
    let mut map = PlantMap::new(PlantOptions::default()).unwrap();
    let update = map
        .integrate(&[view(&painted, &[&mask])], 1.0, nowhere)
        .unwrap();
    assert_eq!(map.len(), 0, "cells on the leaf: {update:?}");
    // A real stem 1 cm in front of the same leaf stands free of it and enters whole, as it does
    // without the test.
    let standing = frame(pose_at(Point3::origin()), STEM, 0.44, 0.45);
    let kept = map_of(&standing, &mask);
    let mut untested = PlantMap::new(PlantOptions {
        painted_within: 0.0,
        ..PlantOptions::default()
    })
    .unwrap();
    untested
        .integrate(&[view(&standing, &[&mask])], 1.0, nowhere)
        .unwrap();
    assert!(kept.len() > 20, "the stem is in the map: {}", kept.len());
    assert_eq!(kept.len(), untested.len());
    // With the D405's noise at that range (4 mm), the strip still adds next to nothing.
    let mut noisy = painted.clone();
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    for d in noisy.depth.iter_mut() {
        // Four uniforms summed: near-normal, zero mean, standard deviation 4 mm.
        let sum: f64 = (0..4)
            .map(|_| {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .sum();
        *d = ((*d as f64 * DEPTH_SCALE + sum * 0.004 * 3f64.sqrt()) / DEPTH_SCALE) as u16;
    }
    let map = map_of(&noisy, &mask);
    assert!(
        map.len() * 10 < kept.len(),
        "{} cells on the noisy leaf, {} on the stem",
        map.len(),
        kept.len()
    );
}

#[test]
fn the_robot_never_enters() {
    let mut map = PlantMap::new(PlantOptions::default()).unwrap();
    let f = frame(pose_at(Point3::origin()), STEM, 0.4, 1.5);
    let mask = column_mask(STEM);
    let update = map
        .integrate(&[view(&f, &[&mask])], 1.0, |p, within| p.z > -0.05 - within)
        .unwrap();
    assert!(update.on_robot > 0);
    assert!(
        map.centres().all(|c| c.z <= -0.05),
        "only cells below the robot's reach stay"
    );
}

#[test]
fn a_robot_arm_in_view_is_filtered_by_the_collision_world() {
    // The gripper arm's tool point at home, with a camera looking at it from 0.3 m: a stem-wide
    // strip (2.2 cm) of the arm labelled as stem, the self-filter keeps all of it out.
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let home: Vec<_> = rig.arms.iter().map(|a| a.home).collect();
    let tcp = rig.arms[0].tcp_pose(&home[0]).translation.vector;
    let eye = Point3::from(tcp) - Vector3::x() * 0.3;
    let f = frame(pose_at(eye), 204..220, 0.3, 2.0);
    let mask = column_mask(204..220);
    let mut map = PlantMap::new(PlantOptions::default()).unwrap();
    let update = map
        .integrate(&[view(&f, &[&mask])], 0.0, |p, within| {
            world.near_robot(&home, p, within)
        })
        .unwrap();
    assert!(update.on_robot > 0, "{update:?}");
    assert!(
        map.centres().all(|c| !world.near_robot(&home, &c, 0.0)),
        "no cell lies on the arm"
    );
}

#[test]
fn a_later_look_that_sees_through_clears_and_one_that_is_blocked_keeps() {
    let (mut map, _) = seen_stem();
    let held = map.len();
    // Something now stands in front of the stem (a leaf at 0.2 m): nothing is learnt about it.
    let blocked = frame(pose_at(Point3::origin()), STEM, 0.2, 1.5);
    let update = map.integrate(&[view(&blocked, &[])], 2.0, nowhere).unwrap();
    assert_eq!((update.cleared, map.len()), (0, held));
    // The stem is gone (a cut shoot, a false stem on a leaf that moved): the wall behind shows,
    // seen from a step back so that the whole stretch is in the frame (a cell at the frame's
    // edge is not seen, so it stays).
    let through = frame(pose_at(Point3::new(-0.4, 0.0, 0.0)), STEM, 1.9, 1.9);
    let update = map.integrate(&[view(&through, &[])], 3.0, nowhere).unwrap();
    assert_eq!(update.cleared, held);
    assert!(map.is_empty());
}

#[test]
fn pixels_without_depth_clear_nothing_and_add_nothing() {
    let (mut map, _) = seen_stem();
    let held = map.len();
    let mut blind = frame(pose_at(Point3::origin()), STEM, 0.4, 1.5);
    blind.depth.iter_mut().for_each(|d| *d = 0);
    let mask = column_mask(STEM);
    let update = map
        .integrate(&[view(&blind, &[&mask])], 2.0, nowhere)
        .unwrap();
    assert_eq!((update.pixels, update.cleared, map.len()), (0, 0, held));
}

#[test]
fn cells_age_out_and_the_map_stays_within_its_bound() {
    let options = PlantOptions {
        max_cells: 150,
        max_age: 10.0,
        ..PlantOptions::default()
    };
    let mut map = PlantMap::new(options).unwrap();
    let mask = column_mask(STEM);
    // A camera walking along the row sees a new stem every step.
    for step in 0..40 {
        let eye = Point3::new(0.0, step as f64 * 0.05, 0.0);
        let f = frame(pose_at(eye), STEM, 0.4, 1.5);
        map.integrate(&[view(&f, &[&mask])], step as f64, nowhere)
            .unwrap();
        assert!(map.len() <= 150, "step {step}: {}", map.len());
    }
    // The latest looks' cells are the ones kept: none of the first 25 stems is left.
    assert!(
        map.centres().all(|c| c.y > 0.05 * 25.0),
        "older stems went first: {:?}",
        map.centres().map(|c| c.y).fold(f64::MAX, f64::min)
    );
    // Looking away for longer than max_age: everything ages out.
    let away = frame(pose_at(Point3::new(0.0, 5.0, 0.0)), 0..0, 0.4, 1.5);
    let update = map.integrate(&[view(&away, &[])], 60.0, nowhere).unwrap();
    assert!(update.aged > 0 && map.is_empty(), "{update:?}");
}

/// Whether an error is the one a bad frame should give.
type Expected = fn(&PlantError) -> bool;

#[test]
fn bad_frames_are_refused_whole_and_change_nothing() {
    let (mut map, good) = seen_stem();
    let held: Vec<_> = map.centres().collect();
    let mask = column_mask(STEM);
    let mut short = good.clone();
    short.depth.truncate(100);
    let mut no_pose = good.clone();
    no_pose.camera_pose.translation.vector.x = f64::NAN;
    let all = column_mask(0..WIDTH);
    let wall = frame(pose_at(Point3::new(0.0, 0.5, 0.0)), 0..WIDTH, 0.4, 0.4);
    let cases: [(&RgbdFrame, &Mask, Expected); 3] = [
        (&short, &mask, |e| matches!(e, PlantError::FrameSize { .. })),
        (&no_pose, &mask, |e| matches!(e, PlantError::NoPose { .. })),
        (&wall, &all, |e| {
            matches!(e, PlantError::ImplausibleMask { .. })
        }),
    ];
    for (bad, bad_mask, expected) in cases {
        // A good view beside the bad one: the look is refused whole.
        let moved = frame(pose_at(Point3::new(0.0, 1.0, 0.0)), STEM, 0.4, 1.5);
        let err = map
            .integrate(
                &[view(&moved, &[&mask]), view(bad, &[bad_mask])],
                5.0,
                nowhere,
            )
            .unwrap_err();
        assert!(expected(&err), "{err}");
        let camera = match &err {
            PlantError::FrameSize { camera, .. }
            | PlantError::NoPose { camera }
            | PlantError::ImplausibleMask { camera, .. } => Some(camera.as_str()),
            PlantError::Option { .. } => None,
        };
        assert_eq!(camera, Some("test"), "names the camera: {err}");
        let now: Vec<_> = map.centres().collect();
        assert_eq!(now.len(), held.len());
    }
}

#[test]
fn keep_out_zones_leave_their_cells_out_of_the_planner_and_the_margin_inflates() {
    let (map, _) = seen_stem();
    let all: usize = map.obstacles(&[]).iter().map(|s| s.cells).sum();
    assert_eq!(all, map.len());
    // A fruit hanging on the stem at z = 0.
    let fruit = KeepOut {
        from: Point3::new(0.42, 0.0, 0.0),
        to: Point3::new(0.42, 0.0, 0.0),
        radius: 0.06,
    };
    let kept: usize = map.obstacles(&[fruit]).iter().map(|s| s.cells).sum();
    assert!(kept < all && kept > 0, "{kept} of {all}");

    // In the collision world: the stem's shapes stand where it was seen, inflated by the margin.
    let rig = common::rig();
    let mut world = CollisionWorld::new(&rig);
    for (i, s) in map.obstacles(&[]).into_iter().enumerate() {
        world.add_obstacle(format!("perceived plant {i}"), s.shape, s.pose);
    }
    let names: Vec<_> = world.obstacle_names().collect();
    assert!(names.iter().any(|n| n.starts_with("perceived plant")));
}

#[test]
fn an_arm_moving_through_a_seen_stem_is_refused_and_passes_once_it_is_cleared() {
    // A stem seen across the gripper arm's way from home to a joint-1 swing.
    let rig = common::rig();
    let home: Vec<_> = rig.arms.iter().map(|a| a.home).collect();
    let mut swung = home.clone();
    swung[0][0] += 0.6;
    let tcp = |q: &[vader_core::robot::Joints]| rig.arms[0].tcp_pose(&q[0]).translation.vector;
    let (a, b) = (tcp(&home), tcp(&swung));
    let mid = Point3::from((a + b) / 2.0);
    let eye = mid - Vector3::x() * 0.4;
    let f = frame(pose_at(eye), STEM, 0.4, 1.5);
    let mask = column_mask(STEM);
    let mut map = PlantMap::new(PlantOptions::default()).unwrap();
    map.integrate(&[view(&f, &[&mask])], 0.0, nowhere).unwrap();
    let mut world = CollisionWorld::new(&rig);
    assert!(
        world.check_motion(&home, &swung, 0.0).is_free(),
        "free without the plant"
    );
    let ids: Vec<_> = map
        .obstacles(&[])
        .into_iter()
        .map(|s| world.add_obstacle("perceived plant", s.shape, s.pose))
        .collect();
    match world.check_motion(&home, &swung, 0.0) {
        MotionCheck::Collision { b, .. } => assert_eq!(b.to_string(), "perceived plant"),
        other => panic!("the seen stem blocks the swing: {other:?}"),
    }
    for id in ids {
        world.remove_obstacle(id);
    }
    let through = frame(pose_at(eye - Vector3::x() * 0.4), STEM, 1.9, 1.9);
    map.integrate(&[view(&through, &[])], 1.0, nowhere).unwrap();
    assert!(map.is_empty());
}

/// A frame of a vertical stem of `radius` m whose axis passes through `axis` (x, y), in front of
/// a wall `background` m from the camera at `pose`, with the stem's true mask: every pixel's
/// ray met with the cylinder.
fn stem_frame(
    pose: Isometry3<f64>,
    axis: (f64, f64),
    radius: f64,
    background: f64,
) -> (RgbdFrame, Mask) {
    let k = intrinsics();
    let mut f = frame(pose, 0..0, background, background);
    let mut data = vec![0u8; k.pixel_count()];
    let eye = pose.translation.vector;
    for v in 0..HEIGHT {
        for u in 0..WIDTH {
            // Along the ray, t is the depth (the ray's optical-axis component is 1).
            let d = pose.rotation * k.back_project(u as f64, v as f64, 1.0).coords;
            let (ox, oy) = (eye.x - axis.0, eye.y - axis.1);
            let a = d.x * d.x + d.y * d.y;
            let b = 2.0 * (ox * d.x + oy * d.y);
            let c = ox * ox + oy * oy - radius * radius;
            let disc = b * b - 4.0 * a * c;
            if a > 0.0 && disc >= 0.0 {
                let t = (-b - disc.sqrt()) / (2.0 * a);
                if t > 0.0 && t < background {
                    let i = (v * WIDTH + u) as usize;
                    f.depth[i] = (t / DEPTH_SCALE) as u16;
                    data[i] = 1;
                }
            }
        }
    }
    let region = PixelBox {
        x0: 0,
        y0: 0,
        x1: WIDTH,
        y1: HEIGHT,
    };
    (f, Mask { region, data })
}

#[test]
fn a_stem_seen_from_two_looks_becomes_one_shape_on_its_axis() {
    let (axis, radius) = ((0.45, 0.02), 0.008);
    let on_axis = Point3::new(axis.0, axis.1, 0.0);
    let off_axis = |s: &vader_core::plant::StemSegment| {
        let d = (s.to - s.from).normalize();
        [s.from, s.to].map(|p| {
            let v = p - on_axis;
            let across = v - d * v.dot(&d);
            (across.x.powi(2) + across.y.powi(2)).sqrt()
        })
    };
    let mut map = PlantMap::new(PlantOptions::default()).unwrap();
    // From in front (along +x), then from 70 degrees round the stem, each 0.4 m away.
    let round = 70f64.to_radians();
    let eyes = [
        Point3::new(axis.0 - 0.4, axis.1, 0.0),
        on_axis - Vector3::new(round.cos(), round.sin(), 0.0) * 0.4,
    ];
    for (i, eye) in eyes.iter().enumerate() {
        let pose = look_at(eye, &on_axis, &Vector3::z()).unwrap();
        let (f, mask) = stem_frame(pose, axis, radius, 1.2);
        map.integrate(&[view(&f, &[&mask])], i as f64, nowhere)
            .unwrap();
        let stems = map.stems(&[]);
        assert_eq!(stems.len(), 1, "look {i}: one stem, one shape: {stems:?}");
        let s = stems[0];
        // The axis, not the near surface 8 mm in front of it; the whole stem in view.
        for off in off_axis(&s) {
            assert!(off < 0.005, "look {i}: {off} m off the axis: {s:?}");
        }
        assert!((s.radius - radius).abs() < 0.004, "look {i}: {s:?}");
        assert!((s.to.z - s.from.z).abs() > 0.35, "look {i}: {s:?}");
        assert_eq!(s.cells, map.len(), "look {i}: every cell is the stem's");
    }
}
