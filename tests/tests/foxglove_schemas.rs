//! Every recorded message matches its channel's schema. A campaign with the real perception
//! pipeline is recorded; then, channel by channel and message by message:
//! - a Foxglove channel's schema in the file is exactly the one Foxglove's SDK registers for it,
//!   and every message decodes against that descriptor with no field the schema lacks, every
//!   enum value one it declares, every timestamp normalised, and encodes back to the same bytes;
//! - a VADER channel's messages are JSON objects whose fields have the types its JSON Schema
//!   declares, and only fields it declares (where it lists them).

use std::collections::BTreeMap;

use foxglove::messages::SceneUpdate;
use prost_reflect::prost::Message as _;
use prost_reflect::{
    DescriptorPool, DynamicMessage, Kind, MessageDescriptor, ReflectMessage, Value,
};
use vader_app::cli::exit;
use vader_core::record::channels::{ALL, CYCLES, Encoding, SCENE, sdk_schema, spec};
use vader_tests::{scratch, vader};

/// Problems found in one decoded message, with the path to each.
fn check(message: &DynamicMessage, path: &str, problems: &mut Vec<String>) {
    if message.unknown_fields().next().is_some() {
        problems.push(format!("{path}: fields the schema lacks"));
    }
    let desc = message.descriptor();
    if desc.full_name() == "google.protobuf.Timestamp" {
        let nanos = message
            .get_field_by_name("nanos")
            .and_then(|v| v.as_i32())
            .unwrap_or(0);
        if !(0..1_000_000_000).contains(&nanos) {
            problems.push(format!("{path}: nanos {nanos} out of range"));
        }
    }
    for (field, value) in message.fields() {
        let at = format!("{path}.{}", field.name());
        let values: Vec<&Value> = match value {
            Value::List(items) => items.iter().collect(),
            one => vec![one],
        };
        for (i, v) in values.into_iter().enumerate() {
            let at = format!("{at}[{i}]");
            match (v, field.kind()) {
                (Value::Message(inner), _) => check(inner, &at, problems),
                (Value::EnumNumber(n), Kind::Enum(e)) if e.get_value(*n).is_none() => {
                    problems.push(format!("{at}: {n} is no value of {}", e.full_name()))
                }
                _ => {}
            }
        }
    }
}

/// The message descriptor `name` in a file descriptor set.
fn descriptor(set: &[u8], name: &str) -> MessageDescriptor {
    let pool = DescriptorPool::decode(set).expect("the schema is a file descriptor set");
    pool.get_message_by_name(name)
        .unwrap_or_else(|| panic!("{name} is not in its own schema"))
}

/// Whether `value` is of JSON Schema type `kind`.
fn is_json_type(value: &serde_json::Value, kind: &str) -> bool {
    match kind {
        "null" => value.is_null(),
        "boolean" => value.is_boolean(),
        "integer" => value.is_i64() || value.is_u64(),
        "number" => value.is_number(),
        "string" => value.is_string(),
        "array" => value.is_array(),
        "object" => value.is_object(),
        _ => false,
    }
}

/// Problems of one JSON message against its channel's JSON Schema (top-level properties).
fn check_json(schema: &serde_json::Value, data: &[u8], problems: &mut Vec<String>) {
    let Ok(message) = serde_json::from_slice::<serde_json::Value>(data) else {
        return problems.push("not JSON".into());
    };
    let Some(fields) = message.as_object() else {
        return problems.push("not a JSON object".into());
    };
    let Some(properties) = schema["properties"].as_object() else {
        return;
    };
    for (name, value) in fields {
        let Some(declared) = properties.get(name) else {
            problems.push(format!("{name}: not in the schema"));
            continue;
        };
        let kinds: Vec<&str> = match &declared["type"] {
            serde_json::Value::String(one) => vec![one.as_str()],
            serde_json::Value::Array(many) => many.iter().filter_map(|k| k.as_str()).collect(),
            _ => continue,
        };
        if !kinds.iter().any(|k| is_json_type(value, k)) {
            problems.push(format!("{name}: {value} is not {kinds:?}"));
        }
    }
}

#[test]
fn every_recorded_message_matches_its_channels_schema() {
    let dir = scratch("foxglove-schemas");
    let file = dir.join("campaign.mcap");
    let run = vader(&[
        "sim",
        "--trials",
        "2",
        "--jobs",
        "2",
        "--seed",
        "3",
        "--perception",
        "full",
        "--out",
        dir.to_str().unwrap(),
        "--record",
        file.to_str().unwrap(),
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    let bytes = std::fs::read(&file).unwrap();
    let recording = vader_record::Recording::from_bytes(&bytes).unwrap();
    // The scene's entities are replaced, and a cycle's are deleted when it ends.
    let (scenes, _) = recording.decode_foxglove::<SceneUpdate>(&SCENE);
    let cycles = recording.count(&CYCLES);
    assert!(cycles > 0);
    let deleted = scenes
        .iter()
        .filter(|(_, s)| s.deletions.iter().any(|d| d.id == "plan"))
        .count();
    assert_eq!(deleted, cycles);

    let mut messages: BTreeMap<String, usize> = BTreeMap::new();
    let mut problems = Vec::new();
    let mut descriptors = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let message = message.expect("every record reads");
        let channel = &message.channel;
        let known = spec(&channel.topic)
            .unwrap_or_else(|| panic!("{} is not a channel of VADER's", channel.topic));
        let schema = channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.name, known.schema, "{}", channel.topic);
        let mut found = Vec::new();
        match known.encoding {
            Encoding::Protobuf => {
                assert_eq!(channel.message_encoding, "protobuf");
                assert_eq!(schema.encoding, "protobuf");
                let desc = descriptors.entry(schema.name.clone()).or_insert_with(|| {
                    let sdk = sdk_schema(&schema.name).expect("the SDK registers it");
                    assert_eq!(schema.data.as_ref(), sdk.data.as_ref(), "{}", schema.name);
                    descriptor(&schema.data, &schema.name)
                });
                match DynamicMessage::decode(desc.clone(), message.data.as_ref()) {
                    Ok(decoded) => {
                        check(&decoded, &schema.name, &mut found);
                        if decoded.encode_to_vec() != message.data.as_ref() {
                            found.push("does not encode back to its bytes".into());
                        }
                    }
                    Err(e) => found.push(format!("does not decode: {e}")),
                }
            }
            Encoding::Json(json_schema) => {
                assert_eq!(channel.message_encoding, "json");
                assert_eq!(schema.encoding, "jsonschema");
                let json: serde_json::Value = serde_json::from_str(json_schema).unwrap();
                check_json(&json, &message.data, &mut found);
            }
        }
        problems.extend(
            found
                .into_iter()
                .map(|p| format!("{} at {} ns: {p}", channel.topic, message.log_time)),
        );
        *messages.entry(channel.topic.clone()).or_default() += 1;
    }
    assert!(
        problems.is_empty(),
        "{}",
        problems[..problems.len().min(20)].join("\n")
    );
    // Every channel a harvest feeds was there to check (teleoperation has no leader here).
    for channel in ALL {
        if channel.topic.starts_with("/teleop") || channel.topic == "/harvest/commands" {
            continue;
        }
        assert!(
            messages.keys().any(|t| channel.matches(t)),
            "nothing on {}: {messages:?}",
            channel.topic
        );
    }
}

/// Every panel `layout` places, by id.
fn placed(layout: &serde_json::Value, into: &mut Vec<String>) {
    match layout {
        serde_json::Value::String(id) => into.push(id.clone()),
        serde_json::Value::Object(split) => {
            for side in ["first", "second"] {
                placed(&split[side], into);
            }
        }
        other => panic!("not a layout node: {other}"),
    }
}

#[test]
fn the_foxglove_layout_places_every_panel_on_topics_vader_writes() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/foxglove/vader-layout.json"
    ))
    .unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let configs = layout["configById"].as_object().unwrap();
    let mut panels = Vec::new();
    placed(&layout["layout"], &mut panels);
    panels.sort();
    let mut configured: Vec<String> = configs.keys().cloned().collect();
    configured.sort();
    assert_eq!(panels, configured, "every configured panel placed once");
    // Every topic a panel names is one VADER writes (message paths: the topic before the
    // first field).
    let mut topics = Vec::new();
    for config in configs.values() {
        if let Some(topic) = config["imageMode"]["imageTopic"].as_str() {
            topics.push(topic.to_string());
        }
        topics.extend(
            config["topics"]
                .as_object()
                .into_iter()
                .flatten()
                .map(|(t, _)| t.clone()),
        );
        for path in config["paths"].as_array().into_iter().flatten() {
            let value = path["value"].as_str().unwrap();
            topics.push(value.split('.').next().unwrap().to_string());
        }
    }
    for kind in ["Image", "3D", "Plot", "StateTransitions", "RosOut"] {
        assert!(
            panels.iter().any(|p| p.starts_with(&format!("{kind}!"))),
            "no {kind} panel"
        );
    }
    for topic in &topics {
        assert!(
            spec(topic).is_some(),
            "{topic} is not a channel VADER writes"
        );
    }
    assert!(topics.iter().any(|t| t == "/robot"));
}
