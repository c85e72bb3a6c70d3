//! The channels of a session recording: topic, schema and version. Messages are JSON. The log,
//! the camera images, the point clouds, the frames and the scene (fitted superellipsoids, grasp
//! candidates, planned tool paths) use Foxglove's well-known schemas, so the file opens in
//! Foxglove; the rest are VADER's own schemas, each versioned in its channel's metadata.

/// One channel's definition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// The topic.
    pub topic: &'static str,
    /// The schema's name.
    pub schema: &'static str,
    /// The schema (JSON Schema).
    pub schema_json: &'static str,
    /// The schema's version, in the channel metadata `version`.
    pub version: u32,
}

/// The operator console's and the harvester's log lines (`foxglove.Log`).
pub const LOG: ChannelSpec = ChannelSpec {
    topic: "/log",
    schema: "foxglove.Log",
    schema_json: r#"{"title":"foxglove.Log","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"level":{"type":"integer","description":"1 debug, 2 info, 3 warning, 4 error, 5 fatal"},"message":{"type":"string"},"name":{"type":"string"},"file":{"type":"string"},"line":{"type":"integer","minimum":0}}}"#,
    version: 1,
};

/// The harvester's state machine: every phase change with its reason and time spent.
pub const TRANSITIONS: ChannelSpec = ChannelSpec {
    topic: "/harvest/transitions",
    schema: "vader.Transition",
    schema_json: r#"{"title":"vader.Transition","type":"object","properties":{"at":{"type":"number","description":"clock time, s"},"from":{"type":"string"},"to":{"type":"string"},"spent":{"type":"number","description":"s in `from`"},"reason":{"type":"string"}}}"#,
    version: 1,
};

/// Every operator command, taken or refused (with why).
pub const COMMANDS: ChannelSpec = ChannelSpec {
    topic: "/harvest/commands",
    schema: "vader.Command",
    schema_json: r#"{"title":"vader.Command","type":"object","properties":{"at":{"type":"number"},"command":{"type":"string"},"taken":{"type":"boolean"},"refused":{"type":["string","null"]}}}"#,
    version: 1,
};

/// Each harvest cycle's record: target, outcome, failure, phase times.
pub const CYCLES: ChannelSpec = ChannelSpec {
    topic: "/harvest/cycles",
    schema: "vader.CycleRecord",
    schema_json: r#"{"title":"vader.CycleRecord","type":"object","description":"core::harvest::CycleRecord as serde writes it"}"#,
    version: 1,
};

/// Both arms' joints, the tools and the platform, as the devices report them.
pub const DEVICES: ChannelSpec = ChannelSpec {
    topic: "/devices/state",
    schema: "vader.DeviceState",
    schema_json: r#"{"title":"vader.DeviceState","type":"object","properties":{"time":{"type":"number"},"arms":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"positions":{"type":"array","items":{"type":"number"},"minItems":7,"maxItems":7},"motion":{"type":"string"},"fault":{"type":["string","null"]}}}},"tools":{"type":"array","items":{"type":"object","properties":{"open_percent":{"type":"number"},"target_percent":{"type":"number"}}}},"platform":{"type":"object","properties":{"position":{"type":"number"},"target":{"type":"number"},"moving":{"type":"boolean"}}}}}"#,
    version: 1,
};

/// Teleoperation: the link, and each arm's standing with its leader and the mismatch.
pub const TELEOP: ChannelSpec = ChannelSpec {
    topic: "/teleop/status",
    schema: "vader.TeleopStatus",
    schema_json: r#"{"title":"vader.TeleopStatus","type":"object","properties":{"enabled":{"type":"boolean"},"controller":{"type":["string","null"]},"rtt_ms":{"type":["number","null"]},"samples":{"type":"integer"},"arms":{"type":"array","items":{"type":"object","properties":{"engagement":{"type":"string"},"mismatch":{"type":"array","items":{"type":"number"}}}}}}}"#,
    version: 1,
};

/// Every follower tick while a leader drives: the leader's joints and trigger, the targets and
/// tool commands sent.
pub const TELEOP_TICKS: ChannelSpec = ChannelSpec {
    topic: "/teleop/ticks",
    schema: "vader.TeleopTick",
    schema_json: r#"{"title":"vader.TeleopTick","type":"object","properties":{"time":{"type":"number"},"leader_seq":{"type":["integer","null"]},"leader_stamp":{"type":["number","null"]},"leader":{"type":"array","items":{"type":"array","items":{"type":"number"},"minItems":7,"maxItems":7}},"triggers":{"type":"array","items":{"type":["number","null"]}},"targets":{"type":"array","items":{"type":["array","null"],"items":{"type":"number"}}},"tools":{"type":"array","items":{"type":["number","null"]}},"engagement":{"type":"array","items":{"type":"string"}}}}"#,
    version: 1,
};

/// Everything the console was sent, in order, as it was sent (frames without their pixels,
/// which are on the camera channels): what review replays.
pub const UPDATES: ChannelSpec = ChannelSpec {
    topic: "/console/updates",
    schema: "vader.ConsoleUpdate",
    schema_json: r#"{"title":"vader.ConsoleUpdate","type":"object","description":"vader_app::console::model::Update as serde writes it; a frame's colour and depth are on /camera/<camera>/colour and /depth at the frame's stamp"}"#,
    version: 1,
};

const COMPRESSED_IMAGE: &str = r#"{"title":"foxglove.CompressedImage","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"data":{"type":"string","contentEncoding":"base64"},"format":{"type":"string"}}}"#;

/// A palm camera's colour frames, JPEG (PNG in files recorded before JPEG came in: the
/// message's `format` says which) (`foxglove.CompressedImage`); `{}` is the camera's name.
pub const COLOUR: ChannelSpec = ChannelSpec {
    topic: "/camera/{}/colour",
    schema: "foxglove.CompressedImage",
    schema_json: COMPRESSED_IMAGE,
    version: 1,
};

/// A palm camera's depth frames, 16-bit PNG in the frame's depth units
/// (`foxglove.CompressedImage`); `{}` is the camera's name.
pub const DEPTH: ChannelSpec = ChannelSpec {
    topic: "/camera/{}/depth",
    schema: "foxglove.CompressedImage",
    schema_json: COMPRESSED_IMAGE,
    version: 1,
};

/// The fruit and peduncle pixels of each look's frames, back-projected into the platform
/// frame (`foxglove.PointCloud`: x, y, z float32 and the class, 1 fruit 2 peduncle);
/// `{}` is the camera's name.
pub const POINTS: ChannelSpec = ChannelSpec {
    topic: "/camera/{}/points",
    schema: "foxglove.PointCloud",
    schema_json: r#"{"title":"foxglove.PointCloud","type":"object","properties":{"timestamp":{"type":"object"},"frame_id":{"type":"string"},"pose":{"type":"object"},"point_stride":{"type":"integer"},"fields":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"offset":{"type":"integer"},"type":{"type":"integer"}}}},"data":{"type":"string","contentEncoding":"base64"}}}"#,
    version: 1,
};

/// Where everything is (`foxglove.FrameTransforms`): the platform in the row, each arm's base
/// and tool centre point, each camera at its latest frame.
pub const TRANSFORMS: ChannelSpec = ChannelSpec {
    topic: "/tf",
    schema: "foxglove.FrameTransforms",
    schema_json: r#"{"title":"foxglove.FrameTransforms","type":"object","properties":{"transforms":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object"},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"type":"object"},"rotation":{"type":"object"}}}}}}"#,
    version: 1,
};

/// What the harvester thinks (`foxglove.SceneUpdate`, platform frame): each look's fitted
/// superellipsoids, the grasp and cut candidates (arrows, the chosen one brighter) and each
/// plan's tool paths.
pub const SCENE: ChannelSpec = ChannelSpec {
    topic: "/scene",
    schema: "foxglove.SceneUpdate",
    schema_json: r#"{"title":"foxglove.SceneUpdate","type":"object","properties":{"deletions":{"type":"array"},"entities":{"type":"array","items":{"type":"object","properties":{"id":{"type":"string"},"frame_id":{"type":"string"},"arrows":{"type":"array"},"lines":{"type":"array"},"triangles":{"type":"array"}}}}}}"#,
    version: 1,
};

/// Every channel VADER writes.
pub const ALL: [ChannelSpec; 13] = [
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
];

impl ChannelSpec {
    /// The topic for `camera` of a per-camera channel (the topic itself for the others).
    pub fn topic_for(&self, camera: &str) -> String {
        self.topic.replace("{}", &camera.replace(' ', "_"))
    }

    /// Whether `topic` is this channel's (any camera's, for a per-camera one).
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

/// The channel of `topic`, if VADER writes it.
pub fn spec(topic: &str) -> Option<&'static ChannelSpec> {
    ALL.iter().find(|c| c.matches(topic))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_json_and_every_topic_unique() {
        for c in ALL {
            let schema: serde_json::Value =
                serde_json::from_str(c.schema_json).unwrap_or_else(|e| panic!("{}: {e}", c.schema));
            assert_eq!(schema["title"], c.schema);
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
    }
}
