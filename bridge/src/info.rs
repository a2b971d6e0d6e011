//! `bridge info`: channels, schemas, counts and duration of a recording.
//!
//! Uses the summary section when there is one; a file cut short by a crash has none, and is
//! then scanned linearly up to its last complete chunk.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use mcap::read::{MessageStream, Options};
use serde::Serialize;

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    /// `None` for a channel without schema.
    pub schema_name: Option<String>,
    pub schema_encoding: Option<String>,
    pub schema_bytes: usize,
    pub metadata: BTreeMap<String, String>,
    pub messages: u64,
}

/// What `bridge info` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FileInfo {
    pub path: PathBuf,
    pub size: u64,
    /// True if the counts come from the summary; false if from a linear scan.
    pub summary: bool,
    /// Why the linear scan stopped early (a file cut short), if it did.
    pub truncated: Option<String>,
    pub messages: u64,
    /// Log times of the first and last message, ns since the Unix epoch.
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    pub channels: Vec<ChannelInfo>,
}

impl FileInfo {
    pub fn duration_s(&self) -> f64 {
        match (self.start_ns, self.end_ns) {
            (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// The channel recorded under `topic`.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.topic == topic)
    }
}

/// Why a file could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum InfoError {
    #[error("cannot read {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not an MCAP file: {source}")]
    NotMcap { path: PathBuf, source: mcap::McapError },
}

fn channel_info(c: &mcap::Channel<'_>, messages: u64) -> ChannelInfo {
    ChannelInfo {
        id: c.id,
        topic: c.topic.clone(),
        message_encoding: c.message_encoding.clone(),
        schema_name: c.schema.as_ref().map(|s| s.name.clone()),
        schema_encoding: c.schema.as_ref().map(|s| s.encoding.clone()),
        schema_bytes: c.schema.as_ref().map_or(0, |s| s.data.len()),
        metadata: c.metadata.clone(),
        messages,
    }
}

/// Reads the channels and counts of the MCAP file at `path`.
pub fn read_info(path: &Path) -> Result<FileInfo, InfoError> {
    let buf = std::fs::read(path).map_err(|source| InfoError::Io { path: path.into(), source })?;
    if !buf.starts_with(mcap::MAGIC) {
        return Err(InfoError::NotMcap { path: path.into(), source: mcap::McapError::BadMagic });
    }
    let mut info = FileInfo {
        path: path.into(),
        size: buf.len() as u64,
        summary: false,
        truncated: None,
        messages: 0,
        start_ns: None,
        end_ns: None,
        channels: Vec::new(),
    };
    if let Ok(Some(summary)) = mcap::Summary::read(&buf) {
        if let Some(stats) = &summary.stats {
            info.summary = true;
            info.messages = stats.message_count;
            if stats.message_count > 0 {
                info.start_ns = Some(stats.message_start_time);
                info.end_ns = Some(stats.message_end_time);
            }
            let mut channels: Vec<_> = summary.channels.values().collect();
            channels.sort_by_key(|c| c.id);
            info.channels = channels
                .into_iter()
                .map(|c| channel_info(c, stats.channel_message_counts.get(&c.id).copied().unwrap_or(0)))
                .collect();
            return Ok(info);
        }
    }
    let stream = MessageStream::new_with_options(&buf, Options::IgnoreEndMagic.into())
        .map_err(|source| InfoError::NotMcap { path: path.into(), source })?;
    let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    for msg in stream {
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                info.truncated = Some(e.to_string());
                break;
            }
        };
        info.messages += 1;
        info.start_ns = Some(info.start_ns.map_or(msg.log_time, |t| t.min(msg.log_time)));
        info.end_ns = Some(info.end_ns.map_or(msg.log_time, |t| t.max(msg.log_time)));
        channels.entry(msg.channel.id).or_insert_with(|| channel_info(&msg.channel, 0)).messages += 1;
    }
    info.channels = channels.into_values().collect();
    Ok(info)
}

impl fmt::Display for FileInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "file:     {} ({} bytes)", self.path.display(), self.size)?;
        match (&self.summary, &self.truncated) {
            (true, _) => writeln!(f, "summary:  present")?,
            (false, None) => writeln!(f, "summary:  missing; counted by a linear scan of the whole file")?,
            (false, Some(e)) => writeln!(f, "summary:  missing; counted by a linear scan that stopped at: {e}")?,
        }
        writeln!(f, "messages: {}", self.messages)?;
        writeln!(f, "duration: {:.3} s", self.duration_s())?;
        writeln!(f, "channels: {}", self.channels.len())?;
        for c in &self.channels {
            let schema = match (&c.schema_name, &c.schema_encoding) {
                (Some(n), Some(e)) => format!("{n} ({e}, {} bytes)", c.schema_bytes),
                _ => "no schema".to_string(),
            };
            writeln!(f, "  {:>4} {:>9}  {}  [{}; {schema}]", c.id, c.messages, c.topic, c.message_encoding)?;
        }
        Ok(())
    }
}
