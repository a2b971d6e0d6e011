//! `bridge recover`: rewrite a recording cut short by a crash as a well-formed MCAP file.
//!
//! A killed recorder leaves a file without data end record, summary and footer: linear readers
//! read it, indexed readers (Python's `make_reader`, most tools) refuse it. Recovery walks the
//! file record by record (the framing of the MCAP linear reader: opcode, length, body), unpacks
//! each complete chunk with the `mcap` crate's [`ChunkReader`], and writes every schema, channel,
//! message (with its sequence, log and publish time), metadata and attachment into a new file with
//! chunk indexes, statistics and summary. It stops at the first incomplete or damaged record.
//!
//! The output is written to `OUT.partial` and renamed to `OUT` once finished, so an interrupted
//! recovery never leaves a half-written `OUT`.

use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use mcap::read::ChunkReader;
use mcap::records::{op, Record};
use serde::Serialize;

/// What to recover and where to.
#[derive(Debug, Clone)]
pub struct RecoverOptions {
    pub input: PathBuf,
    pub out: PathBuf,
    /// Print progress to stderr this often; `None` for silence.
    pub progress_interval: Option<Duration>,
    /// Set to stop early: the recovery then fails with [`RecoverError::Cancelled`] and leaves
    /// no output.
    pub cancel: Arc<AtomicBool>,
}

impl RecoverOptions {
    pub fn new(input: impl Into<PathBuf>, out: impl Into<PathBuf>) -> Self {
        Self { input: input.into(), out: out.into(), progress_interval: None, cancel: Arc::default() }
    }
}

/// What was recovered.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RecoverStats {
    pub messages: u64,
    pub schemas: u64,
    pub channels: u64,
    pub metadata: u64,
    pub attachments: u64,
    /// Complete chunks read.
    pub chunks: u64,
    /// Size of the input file.
    pub input_bytes: u64,
    /// Bytes of the input up to the end of the last complete record that was read.
    pub read_bytes: u64,
    /// True if the input reached its data end record: nothing was cut off.
    pub complete: bool,
    /// Why reading stopped before the data end record, if it did.
    pub cut: Option<String>,
    /// Records left out because they contradict earlier ones (a message on an unknown channel,
    /// a channel on an unknown schema, a redefinition), with the first reason.
    pub skipped_records: u64,
    pub first_skip_reason: Option<String>,
}

impl fmt::Display for RecoverStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "recovered {} messages on {} channels ({} schemas, {} metadata, {} attachments) from {} chunks",
            self.messages, self.channels, self.schemas, self.metadata, self.attachments, self.chunks
        )?;
        match &self.cut {
            None => writeln!(f, "tail: intact (the input reaches its data end record)")?,
            Some(why) => writeln!(
                f,
                "tail: cut: {why}; read {} of {} bytes, {} bytes after the last complete record dropped",
                self.read_bytes,
                self.input_bytes,
                self.input_bytes - self.read_bytes
            )?,
        }
        if self.skipped_records > 0 {
            writeln!(
                f,
                "skipped {} inconsistent records, the first: {}",
                self.skipped_records,
                self.first_skip_reason.as_deref().unwrap_or("?")
            )?;
        }
        Ok(())
    }
}

/// Why recovery failed.
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{0} is not an MCAP file: it does not start with the MCAP magic")]
    NotMcap(PathBuf),
    #[error("the output {0} is the input file; choose another --out")]
    SameFile(PathBuf),
    #[error("cannot create {path}: {source}")]
    Create { path: PathBuf, source: std::io::Error },
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: mcap::McapError },
    #[error("recovery interrupted; {0} not written")]
    Cancelled(PathBuf),
    #[error("cannot rename {from} to {to}: {source}")]
    Rename { from: PathBuf, to: PathBuf, source: std::io::Error },
}

/// Opcode + record length.
const RECORD_PREFIX: usize = 1 + 8;

fn opcode_name(opcode: u8) -> String {
    match opcode {
        op::HEADER => "header".into(),
        op::FOOTER => "footer".into(),
        op::SCHEMA => "schema".into(),
        op::CHANNEL => "channel".into(),
        op::MESSAGE => "message".into(),
        op::CHUNK => "chunk".into(),
        op::MESSAGE_INDEX => "message index".into(),
        op::CHUNK_INDEX => "chunk index".into(),
        op::ATTACHMENT => "attachment".into(),
        op::ATTACHMENT_INDEX => "attachment index".into(),
        op::STATISTICS => "statistics".into(),
        op::METADATA => "metadata".into(),
        op::METADATA_INDEX => "metadata index".into(),
        op::SUMMARY_OFFSET => "summary offset".into(),
        op::DATA_END => "data end".into(),
        other => format!("opcode 0x{other:02x}"),
    }
}

/// One top-level record of the input, or why there is none.
enum Next<'a> {
    Record {
        opcode: u8,
        body: &'a [u8],
        end: usize,
    },
    /// The file ends exactly here.
    End,
    Cut(String),
}

fn next_record(buf: &[u8], pos: usize) -> Next<'_> {
    let left = buf.len() - pos;
    if left == 0 {
        return Next::End;
    }
    if left < RECORD_PREFIX {
        return Next::Cut(format!("{left} bytes at offset {pos} are too few for a record header"));
    }
    let opcode = buf[pos];
    let len = u64::from_le_bytes(buf[pos + 1..pos + RECORD_PREFIX].try_into().expect("8 bytes"));
    let available = (left - RECORD_PREFIX) as u64;
    if len > available {
        return Next::Cut(format!(
            "incomplete {} record at offset {pos}: {available} of its {len} bytes present",
            opcode_name(opcode)
        ));
    }
    let end = pos + RECORD_PREFIX + len as usize;
    Next::Record { opcode, body: &buf[pos + RECORD_PREFIX..end], end }
}

struct Output<'p> {
    writer: mcap::Writer<BufWriter<File>>,
    path: &'p Path,
    stats: RecoverStats,
}

impl Output<'_> {
    fn skip(&mut self, why: String) {
        self.stats.skipped_records += 1;
        self.stats.first_skip_reason.get_or_insert(why);
    }

    /// Writes one data record; `Err` only for a write failure of the output.
    fn put(&mut self, record: Record<'_>) -> Result<(), RecoverError> {
        let path = self.path;
        let write_err = |source| RecoverError::Write { path: path.into(), source };
        match record {
            Record::Schema { header, data } => {
                match self.writer.add_schema_with_id(header.id, &header.name, &header.encoding, &data) {
                    Ok(_) => self.stats.schemas += 1,
                    Err(e) => self.skip(format!("schema {} ({:?}): {e}", header.id, header.name)),
                }
            }
            Record::Channel(c) => {
                match self.writer.add_channel_with_id(c.id, c.schema_id, &c.topic, &c.message_encoding, &c.metadata) {
                    Ok(_) => self.stats.channels += 1,
                    Err(e) => self.skip(format!("channel {} ({:?}): {e}", c.id, c.topic)),
                }
            }
            Record::Message { header, data } => match self.writer.write_to_known_channel(&header, &data) {
                Ok(()) => self.stats.messages += 1,
                Err(e @ mcap::McapError::UnknownChannel(..)) => {
                    self.skip(format!("message on channel {}: {e}", header.channel_id))
                }
                Err(e) => return Err(write_err(e)),
            },
            Record::Metadata(m) => {
                self.writer.write_metadata(&m).map_err(write_err)?;
                self.stats.metadata += 1;
            }
            Record::Attachment { header, data, .. } => {
                let attachment = mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                };
                self.writer.attach(&attachment).map_err(write_err)?;
                self.stats.attachments += 1;
            }
            // Indexes, statistics and the summary are rebuilt by the writer; private records
            // of other tools are not copied.
            _ => {}
        }
        Ok(())
    }
}

/// Reads every complete record of `opts.input` and writes them to `opts.out` with a summary.
pub fn recover(opts: &RecoverOptions) -> Result<RecoverStats, RecoverError> {
    let input = &opts.input;
    let buf = std::fs::read(input).map_err(|source| RecoverError::Read { path: input.clone(), source })?;
    if !buf.starts_with(mcap::MAGIC) {
        return Err(RecoverError::NotMcap(input.clone()));
    }
    if let (Ok(a), Ok(b)) = (input.canonicalize(), opts.out.canonicalize()) {
        if a == b {
            return Err(RecoverError::SameFile(opts.out.clone()));
        }
    }
    let mut pos = mcap::MAGIC.len();

    // The header's profile is kept; a file without header gets the empty profile.
    let mut profile = String::new();
    if let Next::Record { opcode: op::HEADER, body, end } = next_record(&buf, pos) {
        if let Ok(Record::Header(h)) = mcap::parse_record(op::HEADER, body) {
            profile = h.profile;
            pos = end;
        }
    }

    let partial = partial_path(&opts.out);
    let file = File::create(&partial).map_err(|source| RecoverError::Create { path: partial.clone(), source })?;
    let writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile(profile)
        .library(concat!("footfall-bridge ", env!("CARGO_PKG_VERSION"), " recover"))
        .create(BufWriter::with_capacity(1 << 20, file))
        .map_err(|source| RecoverError::Write { path: partial.clone(), source })?;
    let mut out =
        Output { writer, path: &partial, stats: RecoverStats { input_bytes: buf.len() as u64, ..Default::default() } };

    let started = Instant::now();
    let mut next_progress = opts.progress_interval.map(|p| started + p);
    let result = copy_records(&buf, pos, &mut out, |stats| {
        if opts.cancel.load(Ordering::Relaxed) {
            return Err(RecoverError::Cancelled(opts.out.clone()));
        }
        if let (Some(at), Some(every)) = (next_progress, opts.progress_interval) {
            let now = Instant::now();
            if now >= at {
                eprintln!(
                    "[recover {:.0} s] {:.1} of {:.1} MB read, {} messages",
                    started.elapsed().as_secs_f64(),
                    stats.read_bytes as f64 / 1e6,
                    stats.input_bytes as f64 / 1e6,
                    stats.messages
                );
                next_progress = Some(now + every);
            }
        }
        Ok(())
    });
    let finished = result.and_then(|()| {
        let write_err = |source| RecoverError::Write { path: partial.clone(), source };
        out.writer.finish().map_err(write_err)?;
        Ok(())
    });
    let Output { writer, stats, .. } = out;
    let flushed = finished.and_then(|()| {
        let io_err = |e: std::io::Error| RecoverError::Write { path: partial.clone(), source: e.into() };
        let file = writer.into_inner().into_inner().map_err(|e| io_err(e.into_error()))?;
        file.sync_all().map_err(io_err)
    });
    if let Err(e) = flushed {
        let _ = std::fs::remove_file(&partial);
        return Err(e);
    }
    std::fs::rename(&partial, &opts.out).map_err(|source| {
        let _ = std::fs::remove_file(&partial);
        RecoverError::Rename { from: partial.clone(), to: opts.out.clone(), source }
    })?;
    Ok(stats)
}

fn partial_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".partial");
    out.with_file_name(name)
}

/// Copies the records from `pos` on until the data end record, the end of the file or the first
/// damaged record; records why it stopped early in `out.stats.cut`.
fn copy_records(
    buf: &[u8],
    mut pos: usize,
    out: &mut Output<'_>,
    mut progress: impl FnMut(&RecoverStats) -> Result<(), RecoverError>,
) -> Result<(), RecoverError> {
    out.stats.read_bytes = pos as u64;
    loop {
        let (opcode, body, end) = match next_record(buf, pos) {
            Next::Record { opcode, body, end } => (opcode, body, end),
            Next::End => {
                out.stats.cut = Some(format!(
                    "the file ends at byte {pos}, after a complete record, without data end record and summary"
                ));
                return Ok(());
            }
            Next::Cut(why) => {
                out.stats.cut = Some(why);
                return Ok(());
            }
        };
        let record = match mcap::parse_record(opcode, body) {
            Ok(r) => r,
            Err(e) => {
                out.stats.cut = Some(format!("damaged {} record at offset {pos}: {e}", opcode_name(opcode)));
                return Ok(());
            }
        };
        match record {
            Record::DataEnd(_) => {
                out.stats.read_bytes = end as u64;
                out.stats.complete = true;
                return Ok(());
            }
            Record::Footer(_) => {
                out.stats.cut = Some(format!("footer at offset {pos} before any data end record"));
                return Ok(());
            }
            Record::Chunk { header, data } => {
                // Records of a chunk are written even if a later one in it is damaged; the
                // damage then ends the recovery.
                let records = match ChunkReader::new(header, &data) {
                    Ok(r) => r,
                    Err(e) => {
                        out.stats.cut = Some(format!("damaged chunk at offset {pos}: {e}"));
                        return Ok(());
                    }
                };
                for r in records {
                    match r {
                        Ok(r) => out.put(r)?,
                        Err(e) => {
                            out.stats.cut = Some(format!("damaged chunk at offset {pos}: {e}"));
                            return Ok(());
                        }
                    }
                }
                out.stats.chunks += 1;
            }
            other => out.put(other)?,
        }
        pos = end;
        out.stats.read_bytes = pos as u64;
        progress(&out.stats)?;
    }
}
