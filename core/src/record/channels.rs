//! The channels of a session recording: topic, schema and version. Messages are JSON; the
//! log uses Foxglove's well-known `foxglove.Log` schema, so the file opens in Foxglove; the rest
//! are VADER's own schemas, each versioned in its channel's metadata.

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

/// Every channel VADER writes.
pub const ALL: [ChannelSpec; 6] = [LOG, TRANSITIONS, COMMANDS, CYCLES, DEVICES, TELEOP];

/// The channel of `topic`, if VADER writes it.
pub fn spec(topic: &str) -> Option<&'static ChannelSpec> {
    ALL.iter().find(|c| c.topic == topic)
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
        }
        assert_eq!(spec("/log"), Some(&LOG));
        assert_eq!(spec("/nope"), None);
    }
}
