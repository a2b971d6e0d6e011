//! `bridge record`: subscribe to key expressions and write every sample to MCAP.
//!
//! Zenoh callbacks only timestamp and queue samples; one writer thread owns the file, writes
//! zstd chunks and closes the current chunk every [`RecordOptions::flush_interval`], so a killed
//! recorder loses at most that much. Chunks are buffered in memory and written whole (the
//! writer never seeks back to patch a chunk header), so a killed recorder leaves a file that
//! ends at a chunk boundary, which linear readers in any language recover.
//!
//! Beside the raw channels, the writer thread feeds the decoded messages to a
//! [`SceneBuilder`](crate::scene::SceneBuilder) and writes its Foxglove messages (protobuf) on
//! their own channels, `/footfall/<robot>/...`, stamped with the log time of their cause.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::future::Future;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, UNIX_EPOCH};

use footfall_link::{Topic, MESSAGE_ENCODING, SCHEMA_ENCODING};
use mcap::records::MessageHeader;
use serde::Serialize;
use zenoh::bytes::Encoding;
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Session;

use crate::scene::{Output, SceneBuilder, SceneOptions};
use crate::{now_ns, ZENOH_ENCODING_KEY};

/// What to record and how.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    pub out: PathBuf,
    /// Key expressions to subscribe to; overlapping ones record each sample once.
    pub keys: Vec<String>,
    /// How often the current chunk is closed and written out.
    pub flush_interval: Duration,
    /// Print per-channel counts to stderr this often; `None` for silence.
    pub progress_interval: Option<Duration>,
    /// Decode samples on Footfall topics and count those `footfall-link` rejects.
    pub validate: bool,
    /// Write the Foxglove scene beside the raw channels; `None` for raw channels only.
    pub scene: Option<SceneOptions>,
}

impl RecordOptions {
    pub fn new(out: impl Into<PathBuf>, keys: Vec<String>) -> Self {
        Self {
            out: out.into(),
            keys,
            flush_interval: Duration::from_millis(500),
            progress_interval: None,
            validate: true,
            scene: Some(SceneOptions::default()),
        }
    }
}

/// Counts of one channel.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ChannelStats {
    pub messages: u64,
    pub bytes: u64,
    /// Samples on a Footfall topic that `footfall-link` decoding rejected (recorded anyway).
    pub invalid: u64,
}

/// Counts of a recording, by key expression.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RecordStats {
    pub channels: BTreeMap<String, ChannelStats>,
    pub messages: u64,
    pub bytes: u64,
    pub flushes: u64,
    /// Seconds from the first to the last message.
    pub duration_s: f64,
    /// The Foxglove channels written from them (not counted in `messages` and `bytes`).
    pub foxglove: BTreeMap<String, ChannelStats>,
}

impl std::fmt::Display for RecordStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "{} messages, {} bytes over {:.3} s", self.messages, self.bytes, self.duration_s)?;
        for (key, c) in &self.channels {
            write!(f, "  {:>9}  {key}", c.messages)?;
            if c.invalid > 0 {
                write!(f, "  ({} invalid)", c.invalid)?;
            }
            writeln!(f)?;
        }
        for (topic, c) in &self.foxglove {
            writeln!(f, "  {:>9}  {topic} (foxglove)", c.messages)?;
        }
        Ok(())
    }
}

/// Why recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot create {path}: {source}")]
    Create { path: PathBuf, source: std::io::Error },
    #[error("MCAP write failed: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("invalid key expression {key:?}: {source}")]
    Key { key: String, source: zenoh::Error },
    #[error("cannot subscribe to {key}: {source}")]
    Subscribe { key: String, source: zenoh::Error },
    #[error("no key expression to record")]
    NoKeys,
    #[error("the MCAP writer thread panicked")]
    WriterPanicked,
}

struct Received {
    key: String,
    encoding: String,
    payload: Vec<u8>,
    log_time: u64,
    publish_time: u64,
}

enum Event {
    Sample(Received),
    Stop,
}

/// A running recording. Dropping it without [`Recorder::finish`] leaves the writer thread to
/// finish the file in the background, which a process exit may cut short.
pub struct Recorder {
    subscribers: Vec<Subscriber<()>>,
    tx: mpsc::Sender<Event>,
    writer: JoinHandle<Result<RecordStats, RecordError>>,
    stats: Arc<Mutex<RecordStats>>,
}

impl Recorder {
    /// Creates the file and subscribes to every key of `opts`.
    pub async fn start(session: &Session, opts: &RecordOptions) -> Result<Recorder, RecordError> {
        if opts.keys.is_empty() {
            return Err(RecordError::NoKeys);
        }
        let keys = opts
            .keys
            .iter()
            .map(|k| KeyExpr::try_from(k.clone()).map_err(|source| RecordError::Key { key: k.clone(), source }))
            .collect::<Result<Vec<_>, _>>()?;
        let file = File::create(&opts.out).map_err(|source| RecordError::Create { path: opts.out.clone(), source })?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .disable_seeking(true)
            .profile("")
            .library(concat!("footfall-bridge ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::with_capacity(1 << 20, file))?;
        let (tx, rx) = mpsc::channel();
        let stats = Arc::new(Mutex::new(RecordStats::default()));
        let thread = {
            let (stats, opts) = (stats.clone(), opts.clone());
            std::thread::Builder::new()
                .name("mcap-writer".into())
                .spawn(move || write_loop(writer, rx, &opts, &stats))
                .expect("spawn the MCAP writer thread")
        };
        let mut subscribers = Vec::with_capacity(keys.len());
        for (i, key) in keys.iter().enumerate() {
            let earlier: Vec<KeyExpr<'static>> = keys[..i].to_vec();
            let tx = tx.clone();
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample: Sample| {
                    let log_time = now_ns();
                    if earlier.iter().any(|k| k.intersects(sample.key_expr())) {
                        return;
                    }
                    let publish_time = sample
                        .timestamp()
                        .and_then(|ts| ts.get_time().to_system_time().duration_since(UNIX_EPOCH).ok())
                        .map_or(log_time, |d| d.as_nanos() as u64);
                    let _ = tx.send(Event::Sample(Received {
                        key: sample.key_expr().as_str().to_string(),
                        encoding: sample.encoding().to_string(),
                        payload: sample.payload().to_bytes().into_owned(),
                        log_time,
                        publish_time,
                    }));
                })
                .await
                .map_err(|source| RecordError::Subscribe { key: key.to_string(), source })?;
            subscribers.push(sub);
        }
        Ok(Recorder { subscribers, tx, writer: thread, stats })
    }

    /// Counts as of the last flush.
    pub fn stats(&self) -> RecordStats {
        self.stats.lock().expect("stats lock").clone()
    }

    /// True if the writer thread stopped on its own (a write error).
    pub fn failed(&self) -> bool {
        self.writer.is_finished()
    }

    /// Unsubscribes, writes what is queued, and finishes the file with its summary.
    pub async fn finish(self) -> Result<RecordStats, RecordError> {
        for sub in self.subscribers {
            let _ = sub.undeclare().await;
        }
        let _ = self.tx.send(Event::Stop);
        let writer = self.writer;
        tokio::task::spawn_blocking(move || writer.join())
            .await
            .map_err(|_| RecordError::WriterPanicked)?
            .map_err(|_| RecordError::WriterPanicked)?
    }
}

/// Records until `stop` resolves (or the writer fails), then finishes the file.
pub async fn record(
    session: &Session,
    opts: &RecordOptions,
    stop: impl Future<Output = ()>,
) -> Result<RecordStats, RecordError> {
    let recorder = Recorder::start(session, opts).await?;
    tokio::pin!(stop);
    let mut poll = tokio::time::interval(Duration::from_millis(100));
    loop {
        tokio::select! {
            _ = &mut stop => break,
            _ = poll.tick() => if recorder.failed() { break },
        }
    }
    recorder.finish().await
}

struct Channels {
    ids: HashMap<String, u16>,
    schemas: HashMap<Topic, u16>,
    sequence: HashMap<u16, u32>,
    foxglove: HashMap<String, u16>,
    foxglove_schemas: HashMap<String, u16>,
}

impl Channels {
    fn id<W: std::io::Write + std::io::Seek>(
        &mut self,
        w: &mut mcap::Writer<W>,
        r: &Received,
    ) -> Result<u16, mcap::McapError> {
        if let Some(&id) = self.ids.get(&r.key) {
            return Ok(id);
        }
        let topic = Topic::parse_key(&r.key).map(|(_, t)| t);
        let schema_id = match topic {
            Some(t) => match self.schemas.get(&t) {
                Some(&id) => id,
                None => {
                    let id = w.add_schema(t.schema_name(), SCHEMA_ENCODING, t.schema_text().as_bytes())?;
                    self.schemas.insert(t, id);
                    id
                }
            },
            None => 0,
        };
        let is_json =
            r.encoding == Encoding::APPLICATION_JSON.to_string() || r.encoding == Encoding::TEXT_JSON.to_string();
        let message_encoding = if topic.is_some() || is_json { MESSAGE_ENCODING } else { r.encoding.as_str() };
        let metadata = BTreeMap::from([(ZENOH_ENCODING_KEY.to_string(), r.encoding.clone())]);
        let id = w.add_channel(schema_id, &r.key, message_encoding, &metadata)?;
        self.ids.insert(r.key.clone(), id);
        Ok(id)
    }

    fn foxglove_id<W: std::io::Write + std::io::Seek>(
        &mut self,
        w: &mut mcap::Writer<W>,
        out: &Output,
    ) -> Result<u16, mcap::McapError> {
        if let Some(&id) = self.foxglove.get(&out.topic) {
            return Ok(id);
        }
        let schema = out.message.schema();
        let schema_id = match self.foxglove_schemas.get(&schema.name) {
            Some(&id) => id,
            None => {
                let id = w.add_schema(&schema.name, &schema.encoding, &schema.data)?;
                self.foxglove_schemas.insert(schema.name.clone(), id);
                id
            }
        };
        let encoding = crate::scene::Foxglove::message_encoding();
        let id = w.add_channel(schema_id, &out.topic, &encoding, &BTreeMap::new())?;
        self.foxglove.insert(out.topic.clone(), id);
        Ok(id)
    }

    fn next_sequence(&mut self, id: u16) -> u32 {
        let seq = self.sequence.entry(id).or_insert(0);
        *seq = seq.wrapping_add(1);
        *seq
    }
}

fn write_loop(
    mut w: mcap::Writer<BufWriter<File>>,
    rx: mpsc::Receiver<Event>,
    opts: &RecordOptions,
    shared: &Mutex<RecordStats>,
) -> Result<RecordStats, RecordError> {
    let mut channels = Channels {
        ids: HashMap::new(),
        schemas: HashMap::new(),
        sequence: HashMap::new(),
        foxglove: HashMap::new(),
        foxglove_schemas: HashMap::new(),
    };
    let mut scene = opts.scene.clone().map(SceneBuilder::new);
    let mut stats = RecordStats::default();
    let (mut first, mut last) = (None::<u64>, 0u64);
    let start = Instant::now();
    let mut next_flush = start + opts.flush_interval;
    let mut next_progress = opts.progress_interval.map(|p| start + p);
    let mut dirty = false;
    loop {
        let wait = next_flush.saturating_duration_since(Instant::now());
        match rx.recv_timeout(wait) {
            Ok(Event::Sample(r)) => {
                let id = channels.id(&mut w, &r)?;
                let sequence = channels.next_sequence(id);
                let header =
                    MessageHeader { channel_id: id, sequence, log_time: r.log_time, publish_time: r.publish_time };
                w.write_to_known_channel(&header, &r.payload)?;
                dirty = true;
                let decoded = (opts.validate || scene.is_some())
                    .then(|| Topic::parse_key(&r.key))
                    .flatten()
                    .map(|(robot, t)| (robot, footfall_link::decode_any(t, &r.payload)));
                let invalid = opts.validate && matches!(decoded, Some((_, Err(_))));
                if let (Some(scene), Some((robot, Ok(msg)))) = (scene.as_mut(), &decoded) {
                    for out in scene.on_message(robot, msg, r.log_time) {
                        let id = channels.foxglove_id(&mut w, &out)?;
                        let sequence = channels.next_sequence(id);
                        let header =
                            MessageHeader { channel_id: id, sequence, log_time: r.log_time, publish_time: r.log_time };
                        let data = out.message.encode();
                        w.write_to_known_channel(&header, &data)?;
                        let c = stats.foxglove.entry(out.topic).or_default();
                        c.messages += 1;
                        c.bytes += data.len() as u64;
                    }
                }
                let c = stats.channels.entry(r.key).or_default();
                c.messages += 1;
                c.bytes += r.payload.len() as u64;
                c.invalid += u64::from(invalid);
                stats.messages += 1;
                stats.bytes += r.payload.len() as u64;
                first.get_or_insert(r.log_time);
                last = last.max(r.log_time);
            }
            Ok(Event::Stop) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
        let now = Instant::now();
        if now >= next_flush {
            if dirty {
                w.flush()?;
                stats.flushes += 1;
                dirty = false;
            }
            next_flush = now + opts.flush_interval;
            stats.duration_s = first.map_or(0.0, |f| (last - f) as f64 * 1e-9);
            *shared.lock().expect("stats lock") = stats.clone();
        }
        if let (Some(at), Some(every)) = (next_progress, opts.progress_interval) {
            if now >= at {
                eprint!("[record {:.0} s] {stats}", start.elapsed().as_secs_f64());
                next_progress = Some(now + every);
            }
        }
    }
    w.finish()?;
    stats.duration_s = first.map_or(0.0, |f| (last - f) as f64 * 1e-9);
    *shared.lock().expect("stats lock") = stats.clone();
    Ok(stats)
}
