//! Malformed robot descriptions and rig files get errors that name the problem.

mod common;

use std::io::ErrorKind;
use std::path::Path;

use vader_core::robot::{ArmModel, ModelError, Rig, RigError};

fn shipped_urdf() -> String {
    std::fs::read_to_string(common::assets().join("robot/xarm7.urdf")).unwrap()
}

fn shipped_rig() -> String {
    std::fs::read_to_string(common::assets().join("rig.toml")).unwrap()
}

fn model_error(urdf: &str, tool: &str) -> ModelError {
    ArmModel::from_urdf_str(urdf, tool).expect_err("must be rejected")
}

/// A minimal chain of `n` revolute joints named j1.. with a gripper tool.
fn chain(n: usize, joint_type: &str) -> String {
    let mut s = String::from("<robot name=\"r\"><link name=\"l0\"/>");
    for i in 1..=n {
        s += &format!(
            "<link name=\"l{i}\"/><joint name=\"j{i}\" type=\"{joint_type}\"><parent link=\"l{}\"/>\
             <child link=\"l{i}\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>",
            i - 1
        );
    }
    s += &format!(
        "<link name=\"gripper_mount\"/><joint name=\"m\" type=\"fixed\"><parent link=\"l{n}\"/><child link=\"gripper_mount\"/></joint>\
         <link name=\"gripper_tcp\"/><joint name=\"t\" type=\"fixed\"><parent link=\"gripper_mount\"/><child link=\"gripper_tcp\"/></joint></robot>"
    );
    s
}

#[test]
fn a_minimal_seven_joint_chain_loads() {
    let model = ArmModel::from_urdf_str(&chain(7, "revolute"), "gripper").unwrap();
    assert_eq!(model.joints().len(), 7);
    assert_eq!(model.camera_link(), None);
}

#[test]
fn malformed_xml_is_a_parse_error() {
    let text = shipped_urdf().replace("</robot>", "");
    assert!(matches!(
        model_error(&text, "gripper"),
        ModelError::Parse(_)
    ));
    assert!(matches!(
        model_error("not xml at all", "gripper"),
        ModelError::Parse(_)
    ));
}

#[test]
fn unsupported_joint_types_are_named() {
    let text = shipped_urdf().replacen(
        "<joint name=\"joint3\" type=\"revolute\">",
        "<joint name=\"joint3\" type=\"prismatic\">",
        1,
    );
    assert_eq!(
        model_error(&text, "gripper"),
        ModelError::JointType {
            joint: "joint3".into(),
            kind: "Prismatic".into()
        }
    );
}

#[test]
fn a_wrong_joint_count_is_reported() {
    assert_eq!(
        model_error(&chain(6, "revolute"), "gripper"),
        ModelError::JointCount(6)
    );
}

#[test]
fn dangling_link_names_are_reported() {
    let text = shipped_urdf().replacen("<child link=\"link4\"/>", "<child link=\"link44\"/>", 1);
    assert_eq!(
        model_error(&text, "gripper"),
        ModelError::MissingLink {
            joint: "joint4".into(),
            role: "child",
            link: "link44".into()
        }
    );
}

#[test]
fn duplicate_names_are_rejected() {
    let text = chain(7, "revolute").replacen(
        "<link name=\"l3\"/>",
        "<link name=\"l3\"/><link name=\"l3\"/>",
        1,
    );
    assert_eq!(
        model_error(&text, "gripper"),
        ModelError::DuplicateLink("l3".into())
    );
    let text = chain(7, "revolute").replacen("name=\"j5\"", "name=\"j4\"", 1);
    assert_eq!(
        model_error(&text, "gripper"),
        ModelError::DuplicateJoint("j4".into())
    );
}

#[test]
fn loops_are_rejected() {
    // link3 gets a second parent.
    let text = shipped_urdf().replacen(
        "</robot>",
        "<joint name=\"extra\" type=\"fixed\"><parent link=\"link6\"/><child link=\"link3\"/></joint></robot>",
        1,
    );
    assert_eq!(
        model_error(&text, "gripper"),
        ModelError::TwoParents {
            link: "link3".into(),
            first: "joint3".into(),
            second: "extra".into()
        }
    );
    // Every link has a parent: no root.
    let text = chain(7, "revolute").replacen(
        "</robot>",
        "<joint name=\"back\" type=\"fixed\"><parent link=\"gripper_tcp\"/><child link=\"l0\"/></joint></robot>",
        1,
    );
    assert_eq!(model_error(&text, "gripper"), ModelError::NoRoot);
}

#[test]
fn branched_movable_chains_are_rejected() {
    let text = chain(7, "revolute").replacen(
        "</robot>",
        "<link name=\"side\"/><joint name=\"branch\" type=\"revolute\"><parent link=\"l3\"/><child link=\"side\"/>\
         <axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint></robot>",
        1,
    );
    assert_eq!(
        model_error(&text, "gripper"),
        ModelError::Branch {
            joint: "branch".into(),
            after: "j4".into()
        }
    );
}

#[test]
fn unknown_tools_list_the_available_ones() {
    match model_error(&shipped_urdf(), "sprayer") {
        ModelError::NoTool { tool, mut tools } => {
            tools.sort();
            assert_eq!(
                (tool.as_str(), tools),
                ("sprayer", vec!["cutter".to_string(), "gripper".into()])
            );
        }
        other => panic!("{other}"),
    }
}

#[test]
fn bad_limits_axes_and_geometry_are_named() {
    let text = shipped_urdf().replacen(
        "lower=\"-2.059\" upper=\"2.0944\"",
        "lower=\"2.0944\" upper=\"-2.059\"",
        1,
    );
    assert!(matches!(
        model_error(&text, "gripper"),
        ModelError::Limits { joint, lower, upper } if joint == "joint2" && lower > upper
    ));

    let text = chain(7, "revolute").replacen("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"0 0 0\"/>", 1);
    assert_eq!(
        model_error(&text, "gripper"),
        ModelError::ZeroAxis("j1".into())
    );

    let text = shipped_urdf().replacen(
        "<capsule radius=\"0.06\" length=\"0.09\"/></geometry></collision>",
        "<mesh filename=\"link1.stl\"/></geometry></collision>",
        1,
    );
    assert_eq!(
        model_error(&text, "gripper"),
        ModelError::Mesh {
            link: "link1".into(),
            mesh: "link1.stl".into()
        }
    );

    let text = shipped_urdf().replacen("<capsule radius=\"0.06\"", "<capsule radius=\"-0.06\"", 1);
    assert!(matches!(
        model_error(&text, "gripper"),
        ModelError::Shape { link, .. } if link == "link1"
    ));
}

fn rig_error(toml: &str) -> RigError {
    Rig::from_strs(
        toml,
        &shipped_urdf(),
        Path::new("rig.toml"),
        Path::new("xarm7.urdf"),
    )
    .expect_err("must be rejected")
}

#[test]
fn the_shipped_rig_parses_from_strings_too() {
    let rig = Rig::from_strs(
        &shipped_rig(),
        &shipped_urdf(),
        Path::new("rig.toml"),
        Path::new("x.urdf"),
    )
    .unwrap();
    assert_eq!(rig.arms.len(), 2);
    assert_eq!(rig, common::rig());
}

#[test]
fn toml_syntax_and_schema_errors_name_the_file_and_field() {
    let err =
        rig_error(&shipped_rig().replacen("[ground]\nz = 0.10", "[ground]\nz = ", 1)).to_string();
    assert!(
        err.starts_with("rig.toml:") && err.contains("line"),
        "{err}"
    );

    let err = rig_error(&shipped_rig().replacen(
        "[ground]\nz = 0.10",
        "[ground]\nz = 0.10\nheight = 3",
        1,
    ))
    .to_string();
    assert!(err.contains("unknown field `height`"), "{err}");

    let err = rig_error(&shipped_rig().replacen("fps = 30.0", "fps = \"thirty\"", 1)).to_string();
    assert!(err.contains("fps"), "{err}");

    let err = rig_error(&shipped_rig().replacen("[ground]\nz = 0.10\n", "", 1)).to_string();
    assert!(err.contains("missing field `ground`"), "{err}");

    let err = rig_error(&shipped_rig().replacen(
        "home_deg = [58.3, -107.9, -0.6, 54.0, 25.3, 40.6, 94.4]",
        "home_deg = [58.3, -107.9, -0.6, 54.0, 25.3, 40.6]",
        1,
    ))
    .to_string();
    assert!(
        err.contains("home_deg") || err.contains("7 elements"),
        "{err}"
    );
}

#[test]
fn semantic_errors_name_the_field() {
    let field_of = |e: RigError| match e {
        RigError::Invalid { field, problem, .. } => (field, problem),
        other => panic!("expected an invalid field, got {other}"),
    };
    let (field, problem) = field_of(rig_error(&shipped_rig().replacen(
        "home_deg = [58.3, -107.9,",
        "home_deg = [58.3, -150.0,",
        1,
    )));
    assert_eq!(field, "arms[0].home_deg[1]");
    assert!(
        problem.contains("joint2") && problem.contains("-150"),
        "{problem}"
    );

    let (field, _) = field_of(rig_error(&shipped_rig().replacen(
        "min = [0.82, 0.0, 0.2]",
        "min = [1.2, 0.0, 0.2]",
        1,
    )));
    assert_eq!(field, "workspace");

    let (field, _) = field_of(rig_error(&shipped_rig().replacen(
        "tool = \"cutter\"",
        "tool = \"saw\"",
        1,
    )));
    assert_eq!(field, "arms[1].tool");

    let (field, _) = field_of(rig_error(&shipped_rig().replacen(
        "name = \"cutter\"",
        "name = \"gripper\"",
        1,
    )));
    assert_eq!(field, "arms[1].name");

    let (field, _) = field_of(rig_error(&shipped_rig().replacen(
        "size = [0.8, 1.0, 0.6]",
        "size = [0.8, 0.0, 0.6]",
        1,
    )));
    assert_eq!(field, "platform.size");

    let (field, _) = field_of(rig_error(&shipped_rig().replacen(
        "velocity_scaling = 0.2",
        "velocity_scaling = 1.5",
        1,
    )));
    assert_eq!(field, "motion.velocity_scaling");

    let (field, _) = field_of(rig_error(&shipped_rig().replacen(
        "cx = 419.27",
        "cx = 900.0",
        1,
    )));
    assert_eq!(field, "camera.cx");

    let (field, problem) = field_of(rig_error(&shipped_rig().replacen(
        "allowed = []",
        "allowed = [[\"link1\", \"wing\"]]",
        1,
    )));
    assert_eq!(field, "collision.allowed[0][1]");
    assert!(problem.contains("wing"), "{problem}");

    // A tool link exists on one arm only; the pair still applies there.
    let rig = Rig::from_strs(
        &shipped_rig().replacen(
            "allowed = []",
            "allowed = [[\"link5\", \"gripper_mount\"]]",
            1,
        ),
        &shipped_urdf(),
        Path::new("rig.toml"),
        Path::new("xarm7.urdf"),
    );
    assert!(rig.is_ok(), "{:?}", rig.err());
}

#[test]
fn missing_files_name_the_path() {
    let err = Rig::load("/nonexistent/rig.toml").unwrap_err();
    assert!(
        matches!(&err, RigError::Io { path, error }
            if path == Path::new("/nonexistent/rig.toml") && error.kind() == ErrorKind::NotFound),
        "{err}"
    );

    let dir = vader_testkit::scratch("rig-test");
    std::fs::create_dir_all(&dir).unwrap();
    let rig = dir.join("rig.toml");
    std::fs::write(
        &rig,
        shipped_rig().replace("robot/xarm7.urdf", "robot/missing.urdf"),
    )
    .unwrap();
    let err = Rig::load(&rig).unwrap_err();
    assert!(
        matches!(&err, RigError::Io { path, error }
            if path.ends_with("robot/missing.urdf") && error.kind() == ErrorKind::NotFound),
        "{err}"
    );

    std::fs::create_dir_all(dir.join("robot")).unwrap();
    std::fs::write(dir.join("robot/missing.urdf"), "<robot name=\"x\">").unwrap();
    let err = Rig::load(&rig).unwrap_err();
    assert!(
        matches!(err, RigError::Model { ref path, .. } if path.ends_with("missing.urdf")),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
