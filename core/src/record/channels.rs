//! The channels of a session recording: topic, schema, encoding and version. The log, the
//! camera images, the point clouds, the frames, the joints and the scene use Foxglove's
//! well-known schemas, encoded in protobuf by Foxglove's SDK (`foxglove::messages`), so the file
//! opens in Foxglove as a first-class source; the rest are VADER's own schemas, JSON, each
//! versioned in its channel's metadata.
//!
//! Files written before the SDK came in (version 1 of the Foxglove channels) hold those
//! channels as JSON; the reader tells them apart by the channel's message encoding.

use std::borrow::Cow;

use foxglove::Encode;
use foxglove::messages as fox;

/// How a channel's messages are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// VADER's own: JSON, described by this JSON Schema.
    Json(&'static str),
    /// Foxglove's well-known schema of the channel's name: protobuf, with the file descriptor
    /// set Foxglove's SDK registers for it.
    Protobuf,
}

/// One channel's definition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Its MCAP topic; `{}` stands for the device on per-device channels.
    pub topic: &'static str,
    /// The schema's name.
    pub schema: &'static str,
    /// How its messages are encoded.
    pub encoding: Encoding,
    /// The schema's version, in the channel metadata `version`.
    pub version: u32,
}

/// The version of every Foxglove channel written through the SDK (1: hand-written JSON).
pub const FOXGLOVE_VERSION: u32 = 2;

/// A channel of Foxglove's well-known schema `schema`.
const fn foxglove(topic: &'static str, schema: &'static str) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema,
        encoding: Encoding::Protobuf,
        version: FOXGLOVE_VERSION,
    }
}

/// A channel of VADER's own schema `schema` (a JSON Schema) at `version`.
const fn vader(
    topic: &'static str,
    schema: &'static str,
    json_schema: &'static str,
    version: u32,
) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema,
        encoding: Encoding::Json(json_schema),
        version,
    }
}

/// The operator console's and the harvester's log lines (`foxglove.Log`).
pub const LOG: ChannelSpec = foxglove("/log", "foxglove.Log");

/// The harvester's state machine: every phase change with its reason and time spent.
pub const TRANSITIONS: ChannelSpec = vader(
    "/harvest/transitions",
    "vader.Transition",
    r#"{"title":"vader.Transition","type":"object","properties":{"at":{"type":"number","description":"clock time, s"},"from":{"type":"string"},"to":{"type":"string"},"spent":{"type":"number","description":"s in `from`"},"reason":{"type":"string"}}}"#,
    1,
);

/// Every operator command, taken or refused (with why).
pub const COMMANDS: ChannelSpec = vader(
    "/harvest/commands",
    "vader.Command",
    r#"{"title":"vader.Command","type":"object","properties":{"at":{"type":"number"},"command":{"type":"string"},"taken":{"type":"boolean"},"refused":{"type":["string","null"]}}}"#,
    1,
);

/// Each harvest cycle's record: target, outcome, failure, phase times. Version 2 added the
/// finer failure classes (`LostOnCloseLook` to `PlanRefused`, see
/// [`Failure`](crate::harvest::Failure)); version 1 files read unchanged.
pub const CYCLES: ChannelSpec = vader(
    "/harvest/cycles",
    "vader.CycleRecord",
    r#"{"title":"vader.CycleRecord","type":"object","description":"core::harvest::CycleRecord as serde writes it"}"#,
    2,
);

/// Both arms' joints, the tools and the platform, as the devices report them.
pub const DEVICES: ChannelSpec = vader(
    "/devices/state",
    "vader.DeviceState",
    r#"{"title":"vader.DeviceState","type":"object","properties":{"time":{"type":"number"},"arms":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"positions":{"type":"array","items":{"type":"number"},"minItems":7,"maxItems":7},"motion":{"type":"string"},"fault":{"type":["string","null"]}}}},"tools":{"type":"array","items":{"type":"object","properties":{"open_percent":{"type":"number"},"target_percent":{"type":"number"}}}},"platform":{"type":"object","properties":{"position":{"type":"number"},"target":{"type":"number"},"moving":{"type":"boolean"}}}}}"#,
    1,
);

/// Teleoperation: the link, and each arm's standing with its leader and the mismatch.
pub const TELEOP: ChannelSpec = vader(
    "/teleop/status",
    "vader.TeleopStatus",
    r#"{"title":"vader.TeleopStatus","type":"object","properties":{"enabled":{"type":"boolean"},"controller":{"type":["string","null"]},"rtt_ms":{"type":["number","null"]},"samples":{"type":"integer"},"arms":{"type":"array","items":{"type":"object","properties":{"engagement":{"type":"string"},"mismatch":{"type":"array","items":{"type":"number"}}}}}}}"#,
    1,
);

/// Every follower tick while a leader drives: the leader's joints and trigger, the targets and
/// tool commands sent.
pub const TELEOP_TICKS: ChannelSpec = vader(
    "/teleop/ticks",
    "vader.TeleopTick",
    r#"{"title":"vader.TeleopTick","type":"object","properties":{"time":{"type":"number"},"leader_seq":{"type":["integer","null"]},"leader_stamp":{"type":["number","null"]},"leader":{"type":"array","items":{"type":"array","items":{"type":"number"},"minItems":7,"maxItems":7}},"triggers":{"type":"array","items":{"type":["number","null"]}},"targets":{"type":"array","items":{"type":["array","null"],"items":{"type":"number"}}},"tools":{"type":"array","items":{"type":["number","null"]}},"engagement":{"type":"array","items":{"type":"string"}}}}"#,
    1,
);

/// Everything the console was sent, in order, as it was sent (frames without their pixels,
/// which are on the camera channels): what review replays.
/// Version 2 carries the finer failure classes, as [`CYCLES`] does.
pub const UPDATES: ChannelSpec = vader(
    "/console/updates",
    "vader.ConsoleUpdate",
    r#"{"title":"vader.ConsoleUpdate","type":"object","description":"vader_app::console::flow::Update as serde writes it; a frame's colour and depth are on /camera/<camera>/colour and /depth at the frame's stamp"}"#,
    2,
);

/// A palm camera's colour frames, JPEG (PNG in files recorded before JPEG came in: the
/// message's `format` says which) (`foxglove.CompressedImage`); `{}` is the camera's name.
pub const COLOUR: ChannelSpec = foxglove("/camera/{}/colour", "foxglove.CompressedImage");

/// A palm camera's depth frames, 16-bit PNG in the frame's depth units
/// (`foxglove.CompressedImage`); `{}` is the camera's name.
pub const DEPTH: ChannelSpec = foxglove("/camera/{}/depth", "foxglove.CompressedImage");

/// The fruit and peduncle pixels of each look's frames, back-projected into the platform
/// frame (`foxglove.PointCloud`: x, y, z float32 and the class, 1 fruit 2 peduncle);
/// `{}` is the camera's name.
pub const POINTS: ChannelSpec = foxglove("/camera/{}/points", "foxglove.PointCloud");

/// Where everything is (`foxglove.FrameTransforms`): the platform in the row, each arm's base,
/// every link and the tool centre point at the device sampling rate, each camera at its latest
/// frame.
pub const TRANSFORMS: ChannelSpec = foxglove("/tf", "foxglove.FrameTransforms");

/// What the harvester thinks (`foxglove.SceneUpdate`, platform frame), one entity per kind with
/// a stable id, replaced as it changes: each look's fitted superellipsoids, the grasp and cut
/// candidates (arrows, the chosen one brighter), each plan's tool paths, the perceived plant and
/// the branches assumed with it, the dividing wall where it stands; a cycle's candidates, plan
/// and wall are deleted when the cycle ends.
pub const SCENE: ChannelSpec = foxglove("/scene", "foxglove.SceneUpdate");

/// The robot itself (`foxglove.SceneUpdate`): every link of both arms as primitives locked to
/// the link's frame on [`TRANSFORMS`], so Foxglove's 3D panel draws the arms moving from a
/// recording alone. Written at the start and again every second, so a viewer that seeks or
/// joins late has it.
pub const ROBOT: ChannelSpec = foxglove("/robot", "foxglove.SceneUpdate");

/// One arm's joints as its device reports them (`foxglove.JointStates`: `joint1`..`joint7`,
/// rad, with velocities in rad/s where known), for Foxglove's plot panel; `{}` is the arm's name.
pub const JOINTS: ChannelSpec = foxglove("/arm/{}/joints", "foxglove.JointStates");

/// Every channel VADER writes.
pub const ALL: [ChannelSpec; 15] = [
    LOG,
    TRANSITIONS,
    COMMANDS,
    CYCLES,
    DEVICES,
    TELEOP,
    TELEOP_TICKS,
    UPDATES,
    COLOUR,
    DEPTH,
    POINTS,
    TRANSFORMS,
    SCENE,
    ROBOT,
    JOINTS,
];

impl ChannelSpec {
    /// The schema as the file registers it: its encoding (`jsonschema`, `protobuf`) and data
    /// (the JSON Schema, or the file descriptor set from Foxglove's SDK); `None` for a
    /// Foxglove channel whose schema the SDK lacks (every one of [`ALL`] has it: see the tests).
    pub fn schema_record(&self) -> Option<(&'static str, Cow<'static, [u8]>)> {
        match self.encoding {
            Encoding::Json(schema) => Some(("jsonschema", Cow::Borrowed(schema.as_bytes()))),
            Encoding::Protobuf => Some((PROTOBUF_SCHEMA, sdk_schema(self.schema)?.data)),
        }
    }

    /// The message encoding of its channel (`json`, `protobuf`).
    pub fn message_encoding(&self) -> &'static str {
        match self.encoding {
            Encoding::Json(_) => "json",
            Encoding::Protobuf => "protobuf",
        }
    }

    /// The topic for `name` (a camera's, an arm's) of a per-device channel (the topic itself for
    /// the others).
    pub fn topic_for(&self, camera: &str) -> String {
        self.topic.replace("{}", &camera.replace(' ', "_"))
    }

    /// Whether `topic` is this channel's (any device's, for a per-device one).
    pub fn matches(&self, topic: &str) -> bool {
        match self.topic.split_once("{}") {
            Some((head, tail)) => {
                topic.len() > head.len() + tail.len()
                    && topic.starts_with(head)
                    && topic.ends_with(tail)
            }
            None => topic == self.topic,
        }
    }
}

/// The schema encoding of the SDK's schemas.
const PROTOBUF_SCHEMA: &str = "protobuf";

/// The schema Foxglove's SDK registers for the well-known schema `name`, for those VADER writes.
pub fn sdk_schema(name: &str) -> Option<foxglove::Schema> {
    match name {
        "foxglove.Log" => fox::Log::get_schema(),
        "foxglove.CompressedImage" => fox::CompressedImage::get_schema(),
        "foxglove.PointCloud" => fox::PointCloud::get_schema(),
        "foxglove.FrameTransforms" => fox::FrameTransforms::get_schema(),
        "foxglove.SceneUpdate" => fox::SceneUpdate::get_schema(),
        "foxglove.JointStates" => fox::JointStates::get_schema(),
        _ => None,
    }
}

/// The channel of `topic`, if VADER writes it.
pub fn spec(topic: &str) -> Option<&'static ChannelSpec> {
    ALL.iter().find(|c| c.matches(topic))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_registered_and_every_topic_unique() {
        for c in ALL {
            let (encoding, data) = c
                .schema_record()
                .unwrap_or_else(|| panic!("{}: no schema", c.schema));
            match c.encoding {
                Encoding::Json(_) => {
                    assert_eq!(encoding, "jsonschema");
                    let schema: serde_json::Value = serde_json::from_slice(&data)
                        .unwrap_or_else(|e| panic!("{}: {e}", c.schema));
                    assert_eq!(schema["title"], c.schema);
                    assert!(c.schema.starts_with("vader."), "{}", c.schema);
                }
                Encoding::Protobuf => {
                    assert_eq!(encoding, "protobuf");
                    let sdk = sdk_schema(c.schema).expect("the SDK has it");
                    assert_eq!(sdk.name, c.schema);
                    assert_eq!(sdk.encoding, "protobuf");
                    assert_eq!(c.version, FOXGLOVE_VERSION);
                }
            }
            assert_eq!(ALL.iter().filter(|o| o.topic == c.topic).count(), 1);
            assert_eq!(
                ALL.iter().filter(|o| o.matches(&c.topic_for("x"))).count(),
                1
            );
        }
        assert_eq!(spec("/log"), Some(&LOG));
        assert_eq!(spec("/nope"), None);
        let topic = COLOUR.topic_for("gripper camera");
        assert_eq!(topic, "/camera/gripper_camera/colour");
        assert_eq!(spec(&topic), Some(&COLOUR));
        assert_eq!(spec("/camera//colour"), None);
        assert_eq!(spec(&JOINTS.topic_for("cutter")), Some(&JOINTS));
        assert!(sdk_schema("foxglove.Nothing").is_none());
    }
}
