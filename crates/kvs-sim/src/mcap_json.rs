//! The one MCAP writer of the project: JSON messages with JSON-schema schemas in
//! zstd-compressed chunks, as Foxglove reads them. The simulator's recording
//! ([`crate::record`]) and the controller process's log (`kvs-ipc`) both write through it.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde_json::Value;

/// A writer error (I/O, MCAP, or JSON encoding), as text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct McapError(pub String);

impl core::fmt::Display for McapError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "MCAP: {}", self.0)
    }
}

impl std::error::Error for McapError {}

impl From<mcap::McapError> for McapError {
    fn from(e: mcap::McapError) -> Self {
        Self(e.to_string())
    }
}

/// A channel of a [`JsonMcap`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Channel {
    id: u16,
    slot: usize,
}

/// JSON messages into an MCAP file.
pub struct JsonMcap<W: Write + Seek> {
    writer: mcap::Writer<W>,
    /// The last sequence number per channel (messages count from 1 on each).
    seq: Vec<u32>,
}

impl<W: Write + Seek> JsonMcap<W> {
    /// Starts the file (zstd-compressed chunks, no profile).
    pub fn new(w: W) -> Result<Self, McapError> {
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .create(w)?;
        Ok(Self {
            writer,
            seq: Vec::new(),
        })
    }

    /// Closes the open chunk and flushes the file: what is written so far survives the
    /// process being killed (a reader finds every closed chunk; only the open one's messages
    /// would be lost).
    pub fn flush(&mut self) -> Result<(), McapError> {
        Ok(self.writer.flush()?)
    }

    /// Adds a channel on `topic` whose messages follow the JSON schema `schema` named
    /// `schema_name` (Foxglove recognises its own schemas, e.g. `foxglove.FrameTransforms`, by
    /// name).
    pub fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
    ) -> Result<Channel, McapError> {
        let sid = self
            .writer
            .add_schema(schema_name, "jsonschema", schema.as_bytes())?;
        let id = self
            .writer
            .add_channel(sid, topic, "json", &BTreeMap::new())?;
        self.seq.push(0);
        Ok(Channel {
            id,
            slot: self.seq.len() - 1,
        })
    }

    /// Writes one message with its log and publish times (ns).
    pub fn write(
        &mut self,
        ch: Channel,
        log_time: u64,
        publish_time: u64,
        message: &Value,
    ) -> Result<(), McapError> {
        let seq = &mut self.seq[ch.slot];
        *seq = seq.wrapping_add(1);
        let bytes = serde_json::to_vec(message).map_err(|e| McapError(e.to_string()))?;
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch.id,
                sequence: *seq,
                log_time,
                publish_time,
            },
            &bytes,
        )?;
        Ok(())
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), McapError> {
        self.writer.finish()?;
        Ok(())
    }
}

/// The JSON schema of a flat object of numbers: `fields` as `(name, kind)` with kind
/// `"array"` (of numbers), `"vec3"` (`{x, y, z}`), or a JSON type name.
pub fn numeric_schema(title: &str, fields: &[(&str, &str)]) -> String {
    let props: Vec<String> = fields
        .iter()
        .map(|(k, ty)| match *ty {
            "array" => format!(r#""{k}":{{"type":"array","items":{{"type":"number"}}}}"#),
            "vec3" => format!(r#""{k}":{SCHEMA_VEC3}"#),
            _ => format!(r#""{k}":{{"type":"{ty}"}}"#),
        })
        .collect();
    format!(
        r#"{{"title":"{title}","type":"object","properties":{{{}}}}}"#,
        props.join(",")
    )
}

/// The schema of `{x, y, z}`.
pub(crate) const SCHEMA_VEC3: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
