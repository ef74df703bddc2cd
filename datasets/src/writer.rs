//! [`RolloutWriter`]: MCAP files written on their own thread behind a bounded queue.
//!
//! The caller (the simulation) encodes messages and hands them over; a dedicated thread
//! compresses and writes them. Physics never waits on I/O until the queue is full; then
//! [`RolloutWriter::write`] blocks (nothing is dropped) and the time it blocked is counted in
//! [`WriteStats::stall_secs`].

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Instant;

use crate::error::{Error, Result};

/// Chunk compression.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// Uncompressed chunks.
    None,
    /// LZ4 frames.
    Lz4,
    /// Zstandard at `level`, single-threaded: 1..=19 (higher compresses more, slower), or
    /// zstd's fast levels -7..=-1 (faster still, a few percent larger).
    Zstd {
        /// Compression level.
        level: i32,
    },
}

impl Compression {
    /// The default zstd level, -1: on our RL data (float arrays, which compress to ~0.79 of
    /// their size at -1 and ~0.75 at 1) it compresses 1.4x and decompresses 2x faster than
    /// level 1 (measured: 590 vs 420 MB/s, 1610 vs 790 MB/s), and decompression is the
    /// largest part of reading a recording back.
    pub const ZSTD_DEFAULT_LEVEL: i32 = -1;

    /// Zstandard at the default level.
    pub const fn zstd() -> Self {
        Self::Zstd {
            level: Self::ZSTD_DEFAULT_LEVEL,
        }
    }
}

impl std::str::FromStr for Compression {
    type Err = Error;

    /// `zstd` (the default level), `zstd:LEVEL`, `lz4` or `none`.
    fn from_str(name: &str) -> Result<Self> {
        let invalid = |reason: &str| Error::Invalid {
            name: "compression",
            value: name.to_string(),
            reason: reason.into(),
        };
        match name {
            "zstd" => Ok(Self::zstd()),
            "lz4" => Ok(Self::Lz4),
            "none" => Ok(Self::None),
            _ => match name.strip_prefix("zstd:") {
                Some(level) => {
                    let level = level
                        .parse()
                        .map_err(|_| invalid("the zstd level must be an integer"))?;
                    let c = Self::Zstd { level };
                    validate_level(c)?;
                    Ok(c)
                }
                None => Err(invalid("must be zstd, zstd:LEVEL, lz4 or none")),
            },
        }
    }
}

fn validate_level(compression: Compression) -> Result<()> {
    if let Compression::Zstd { level } = compression {
        if !(-7..=-1).contains(&level) && !(1..=19).contains(&level) {
            return Err(Error::Invalid {
                name: "compression level",
                value: level.to_string(),
                reason: "zstd levels are -7..=-1 (fast) and 1..=19".into(),
            });
        }
    }
    Ok(())
}

/// How files are named and split.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Destination {
    File(PathBuf),
    Shards { dir: PathBuf, stem: String },
}

/// Options of a [`RolloutWriter`], a consuming builder:
/// `WriterOptions::new().compression(Compression::Lz4).create("run.mcap")`.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    compression: Compression,
    chunk_size_bytes: u64,
    queue_capacity: usize,
    shard_max_bytes: Option<u64>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::zstd(),
            chunk_size_bytes: 4 << 20,
            queue_capacity: 256,
            shard_max_bytes: None,
        }
    }
}

impl WriterOptions {
    /// The defaults: zstd level -1 single-threaded (measured faster than multi-threaded on 2
    /// cores), 4 MiB chunks, a queue of 256 messages, one file.
    pub fn new() -> Self {
        Self::default()
    }

    /// Chunk compression (default: [`Compression::zstd`], level -1).
    pub fn compression(mut self, compression: Compression) -> Self {
        self.compression = compression;
        self
    }

    /// Uncompressed size at which a chunk is closed, bytes (default: 4 MiB). A hard kill loses
    /// at most the chunk being filled.
    pub fn chunk_size_bytes(mut self, bytes: u64) -> Self {
        self.chunk_size_bytes = bytes;
        self
    }

    /// Messages the queue to the writer thread holds before `write` blocks (default: 256).
    pub fn queue_capacity(mut self, messages: usize) -> Self {
        self.queue_capacity = messages;
        self
    }

    /// With [`WriterOptions::create_shards`]: start a new file once a file's uncompressed
    /// message bytes exceed this (default: no limit).
    pub fn shard_max_bytes(mut self, bytes: Option<u64>) -> Self {
        self.shard_max_bytes = bytes;
        self
    }

    /// Creates one file at `path`. The file is created and its header written here, so an
    /// unwritable path or a full disk is an error before any simulation work.
    pub fn create(self, path: impl AsRef<Path>) -> Result<RolloutWriter> {
        RolloutWriter::start(self, Destination::File(path.as_ref().to_path_buf()))
    }

    /// Creates `dir/{stem}-00000.mcap` and the shards after it (see
    /// [`WriterOptions::shard_max_bytes`] and [`RolloutWriter::rotate`]). Makes `dir`.
    pub fn create_shards(self, dir: impl AsRef<Path>, stem: &str) -> Result<RolloutWriter> {
        let dir = dir.as_ref().to_path_buf();
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, "creating directory", e))?;
        RolloutWriter::start(
            self,
            Destination::Shards {
                dir,
                stem: stem.to_string(),
            },
        )
    }

    fn validate(&self) -> Result<()> {
        validate_level(self.compression)?;
        if self.queue_capacity == 0 {
            return Err(Error::Invalid {
                name: "queue_capacity",
                value: "0".into(),
                reason: "must be >= 1".into(),
            });
        }
        Ok(())
    }
}

/// A channel registered with [`RolloutWriter::add_channel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ChannelId(usize);

/// A schema: name, encoding (`protobuf`) and data (a serialized `FileDescriptorSet`).
#[derive(Clone, Debug)]
pub struct SchemaDef {
    /// Fully qualified name, e.g. `foxglove.FrameTransforms`.
    pub name: String,
    /// Schema encoding.
    pub encoding: String,
    /// Schema data.
    pub data: Arc<[u8]>,
}

impl SchemaDef {
    /// A protobuf schema.
    pub fn protobuf(name: impl Into<String>, descriptor_set: &[u8]) -> Self {
        Self {
            name: name.into(),
            encoding: "protobuf".into(),
            data: descriptor_set.into(),
        }
    }

    /// The schema of a well-known Foxglove message type.
    pub fn foxglove<T: foxglove::Encode>() -> Self {
        let s = T::get_schema().expect("foxglove's well-known types have schemas");
        Self {
            name: s.name,
            encoding: s.encoding,
            data: s.data.as_ref().into(),
        }
    }
}

/// Counters of a writer, live while it runs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WriteStats {
    /// Messages written.
    pub messages: u64,
    /// Their total size before compression, bytes.
    pub message_bytes: u64,
    /// Time `write` spent blocked on a full queue, s.
    pub stall_secs: f64,
}

/// What a finished writer produced.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WriteSummary {
    /// The files, in order.
    pub files: Vec<PathBuf>,
    /// Counters.
    pub stats: WriteStats,
    /// Total size of the files on disk, bytes.
    pub file_bytes: u64,
}

enum Command {
    Channel {
        topic: String,
        schema: SchemaDef,
        side: bool,
    },
    Message {
        channel: ChannelId,
        log_time_ns: u64,
        data: Vec<u8>,
    },
    Metadata(String, BTreeMap<String, String>),
    Attachment {
        name: String,
        media_type: String,
        data: Vec<u8>,
    },
    Rotate,
    Finish,
}

#[derive(Default)]
struct Shared {
    messages: AtomicU64,
    message_bytes: AtomicU64,
}

/// Writes MCAP files on a background thread. Register channels, write messages, then
/// [`RolloutWriter::finish`] (dropping an unfinished writer also finishes it, ignoring
/// errors).
pub struct RolloutWriter {
    tx: Option<SyncSender<Command>>,
    thread: Option<JoinHandle<Result<WriteSummary>>>,
    shared: Arc<Shared>,
    stall_secs: f64,
    num_channels: usize,
    first_path: PathBuf,
}

impl RolloutWriter {
    fn start(options: WriterOptions, destination: Destination) -> Result<Self> {
        options.validate()?;
        let mut state = WriterThread {
            options: options.clone(),
            destination,
            files: Vec::new(),
            current: None,
            channels: Vec::new(),
            side: Vec::new(),
            sequences: Vec::new(),
            pending: Vec::new(),
            pending_bytes: 0,
            metadata: Vec::new(),
            attachments: Vec::new(),
            bytes_in_file: 0,
            shared: Arc::new(Shared::default()),
        };
        // The first file is opened and its header flushed on the caller's thread: a bad path
        // or a full disk fails here, before simulation work is spent.
        state.open_next()?;
        let first_path = state.files[0].clone();
        let shared = state.shared.clone();
        let (tx, rx) = mpsc::sync_channel(options.queue_capacity);
        let thread = std::thread::Builder::new()
            .name("tripod-mcap-writer".into())
            .spawn(move || state.run(rx))
            .map_err(|e| Error::io(first_path.clone(), "starting the writer thread", e))?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
            shared,
            stall_secs: 0.0,
            num_channels: 0,
            first_path,
        })
    }

    /// The first file written.
    pub fn path(&self) -> &Path {
        &self.first_path
    }

    fn send(&mut self, command: Command) -> Result<()> {
        let Some(tx) = &self.tx else {
            return Err(Error::WriterStopped {
                message: "the writer is finished".into(),
            });
        };
        match tx.try_send(command) {
            Ok(()) => return Ok(()),
            Err(TrySendError::Full(command)) => {
                let t0 = Instant::now();
                let sent = tx.send(command).is_ok();
                self.stall_secs += t0.elapsed().as_secs_f64();
                if sent {
                    return Ok(());
                }
            }
            Err(TrySendError::Disconnected(_)) => {}
        }
        // The thread ended early: it failed. Report its error.
        Err(self.join().err().unwrap_or(Error::WriterStopped {
            message: "the writer thread ended before finish".into(),
        }))
    }

    fn join(&mut self) -> Result<WriteSummary> {
        self.tx = None;
        match self.thread.take() {
            None => Err(Error::WriterStopped {
                message: "the writer is finished".into(),
            }),
            Some(t) => match t.join() {
                Ok(r) => r,
                Err(_) => Err(Error::WriterStopped {
                    message: "the writer thread panicked".into(),
                }),
            },
        }
    }

    /// Registers a channel; it appears in every shard.
    pub fn add_channel(&mut self, topic: &str, schema: SchemaDef) -> Result<ChannelId> {
        self.register(topic, schema, false)
    }

    /// Registers a side channel: its messages are gathered into chunks of their own, apart
    /// from the other channels', so a reader of the other channels never decompresses or
    /// parses them (MCAP readers skip chunks whose index lists none of the topics asked
    /// for). For bulky visualisation data next to compact RL data.
    pub fn add_side_channel(&mut self, topic: &str, schema: SchemaDef) -> Result<ChannelId> {
        self.register(topic, schema, true)
    }

    fn register(&mut self, topic: &str, schema: SchemaDef, side: bool) -> Result<ChannelId> {
        self.send(Command::Channel {
            topic: topic.to_string(),
            schema,
            side,
        })?;
        self.num_channels += 1;
        Ok(ChannelId(self.num_channels - 1))
    }

    /// Queues one message (protobuf-encoded `data`) at `log_time_ns`. Blocks while the queue is
    /// full.
    pub fn write(&mut self, channel: ChannelId, log_time_ns: u64, data: Vec<u8>) -> Result<()> {
        if channel.0 >= self.num_channels {
            return Err(Error::Invalid {
                name: "channel",
                value: channel.0.to_string(),
                reason: format!("only {} channels are registered", self.num_channels),
            });
        }
        self.send(Command::Message {
            channel,
            log_time_ns,
            data,
        })
    }

    /// Adds a metadata record (repeated in every shard).
    pub fn write_metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        self.send(Command::Metadata(name.to_string(), entries))
    }

    /// Adds an attachment (repeated in every shard).
    pub fn attach(&mut self, name: &str, media_type: &str, data: Vec<u8>) -> Result<()> {
        self.send(Command::Attachment {
            name: name.to_string(),
            media_type: media_type.to_string(),
            data,
        })
    }

    /// Closes the current shard and starts the next one (only with `create_shards`).
    pub fn rotate(&mut self) -> Result<()> {
        self.send(Command::Rotate)
    }

    /// Counters so far.
    pub fn stats(&self) -> WriteStats {
        WriteStats {
            messages: self.shared.messages.load(Ordering::Relaxed),
            message_bytes: self.shared.message_bytes.load(Ordering::Relaxed),
            stall_secs: self.stall_secs,
        }
    }

    /// Writes what is queued, the summary and the index, and closes the files.
    pub fn finish(mut self) -> Result<WriteSummary> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<WriteSummary> {
        self.send(Command::Finish)?;
        let stall = self.stall_secs;
        let mut summary = self.join()?;
        summary.stats.stall_secs = stall;
        Ok(summary)
    }
}

impl Drop for RolloutWriter {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.finish_inner();
        }
    }
}

type McapWriter = mcap::Writer<BufWriter<File>>;

struct WriterThread {
    options: WriterOptions,
    destination: Destination,
    files: Vec<PathBuf>,
    current: Option<(McapWriter, Vec<u16>)>,
    channels: Vec<(String, SchemaDef)>,
    side: Vec<bool>,
    sequences: Vec<u32>,
    /// Side-channel messages waiting for a chunk of their own.
    pending: Vec<(usize, u64, u32, Vec<u8>)>,
    pending_bytes: u64,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    attachments: Vec<(String, String, Vec<u8>)>,
    bytes_in_file: u64,
    shared: Arc<Shared>,
}

impl WriterThread {
    fn path(&self) -> &Path {
        self.files
            .last()
            .map(|p| p.as_path())
            .unwrap_or(Path::new(""))
    }

    fn open_next(&mut self) -> Result<()> {
        let path = match &self.destination {
            Destination::File(p) => {
                if !self.files.is_empty() {
                    return Err(Error::Invalid {
                        name: "rotate",
                        value: p.display().to_string(),
                        reason: "a single-file writer cannot rotate; use create_shards".into(),
                    });
                }
                p.clone()
            }
            Destination::Shards { dir, stem } => {
                dir.join(format!("{stem}-{:05}.mcap", self.files.len()))
            }
        };
        let file = File::create(&path).map_err(|e| Error::io(&path, "creating file", e))?;
        let compression = match self.options.compression {
            Compression::None => None,
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::Zstd { .. } => Some(mcap::Compression::Zstd),
        };
        let mut opts = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(self.options.chunk_size_bytes))
            .profile("")
            .library(format!("tripod-gym {}", env!("CARGO_PKG_VERSION")))
            .compression_threads(0);
        if let Compression::Zstd { level } = self.options.compression {
            // The mcap crate takes the level as u32 and hands it to zstd `as i32`: the
            // two's-complement round trip carries the fast (negative) levels through.
            opts = opts.compression_level(level as u32);
        }
        let mcap_err = Error::mcap_write(&path);
        let mut w = opts.create(BufWriter::new(file)).map_err(mcap_err)?;
        // Flushing the header now surfaces a full disk before any simulation.
        w.flush().map_err(mcap_err)?;
        self.files.push(path.clone());
        self.bytes_in_file = 0;
        let mut ids = Vec::with_capacity(self.channels.len());
        for (topic, schema) in &self.channels {
            ids.push(add_channel(&mut w, topic, schema).map_err(mcap_err)?);
        }
        for (name, entries) in &self.metadata {
            write_metadata(&mut w, name, entries).map_err(mcap_err)?;
        }
        for (name, media, data) in &self.attachments {
            attach(&mut w, name, media, data).map_err(mcap_err)?;
        }
        self.current = Some((w, ids));
        Ok(())
    }

    /// Writes the waiting side-channel messages as chunks of their own.
    fn write_pending(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let path = self.path().to_path_buf();
        let mcap_err = Error::mcap_write(&path);
        let (w, ids) = self.current.as_mut().expect("a file is open while running");
        // Close the chunk of main-channel messages, write the side ones, close theirs.
        w.flush().map_err(mcap_err)?;
        for (channel, log_time, sequence, data) in self.pending.drain(..) {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ids[channel],
                    sequence,
                    log_time,
                    publish_time: log_time,
                },
                &data,
            )
            .map_err(mcap_err)?;
        }
        w.flush().map_err(mcap_err)?;
        self.pending_bytes = 0;
        Ok(())
    }

    fn close_current(&mut self) -> Result<()> {
        if self.current.is_some() {
            self.write_pending()?;
        }
        if let Some((mut w, _)) = self.current.take() {
            let path = self.path().to_path_buf();
            w.finish().map_err(Error::mcap_write(&path))?;
            let mut buf = w.into_inner();
            use std::io::Write;
            buf.flush().map_err(|e| Error::io(&path, "writing", e))?;
        }
        Ok(())
    }

    fn run(mut self, rx: Receiver<Command>) -> Result<WriteSummary> {
        let result = self.run_loop(&rx);
        // Whatever happened, leave a finished (summarised, indexed) file where possible.
        let closed = self.close_current();
        result?;
        closed?;
        let mut file_bytes = 0;
        for f in &self.files {
            file_bytes += std::fs::metadata(f).map(|m| m.len()).unwrap_or(0);
        }
        Ok(WriteSummary {
            files: self.files.clone(),
            stats: WriteStats {
                messages: self.shared.messages.load(Ordering::Relaxed),
                message_bytes: self.shared.message_bytes.load(Ordering::Relaxed),
                stall_secs: 0.0,
            },
            file_bytes,
        })
    }

    fn run_loop(&mut self, rx: &Receiver<Command>) -> Result<()> {
        // A closed queue without Finish means the writer was dropped mid-way: finish anyway.
        while let Ok(command) = rx.recv() {
            let path = self.path().to_path_buf();
            let mcap_err = Error::mcap_write(&path);
            let (w, ids) = self.current.as_mut().expect("a file is open while running");
            match command {
                Command::Channel {
                    topic,
                    schema,
                    side,
                } => {
                    ids.push(add_channel(w, &topic, &schema).map_err(mcap_err)?);
                    self.channels.push((topic, schema));
                    self.side.push(side);
                    self.sequences.push(0);
                }
                Command::Message {
                    channel,
                    log_time_ns,
                    data,
                } => {
                    let seq = &mut self.sequences[channel.0];
                    if self.side[channel.0] {
                        self.pending_bytes += data.len() as u64;
                        self.bytes_in_file += data.len() as u64;
                        self.shared.messages.fetch_add(1, Ordering::Relaxed);
                        self.shared
                            .message_bytes
                            .fetch_add(data.len() as u64, Ordering::Relaxed);
                        self.pending.push((channel.0, log_time_ns, *seq, data));
                        *seq = seq.wrapping_add(1);
                        if self.pending_bytes >= self.options.chunk_size_bytes {
                            self.write_pending()?;
                        }
                        continue;
                    }
                    w.write_to_known_channel(
                        &mcap::records::MessageHeader {
                            channel_id: ids[channel.0],
                            sequence: *seq,
                            log_time: log_time_ns,
                            publish_time: log_time_ns,
                        },
                        &data,
                    )
                    .map_err(mcap_err)?;
                    *seq = seq.wrapping_add(1);
                    self.bytes_in_file += data.len() as u64;
                    self.shared.messages.fetch_add(1, Ordering::Relaxed);
                    self.shared
                        .message_bytes
                        .fetch_add(data.len() as u64, Ordering::Relaxed);
                    if self
                        .options
                        .shard_max_bytes
                        .is_some_and(|max| self.bytes_in_file >= max)
                        && matches!(self.destination, Destination::Shards { .. })
                    {
                        self.close_current()?;
                        self.open_next()?;
                    }
                }
                Command::Metadata(name, entries) => {
                    write_metadata(w, &name, &entries).map_err(mcap_err)?;
                    self.metadata.push((name, entries));
                }
                Command::Attachment {
                    name,
                    media_type,
                    data,
                } => {
                    attach(w, &name, &media_type, &data).map_err(mcap_err)?;
                    self.attachments.push((name, media_type, data));
                }
                Command::Rotate => {
                    if matches!(self.destination, Destination::File(_)) {
                        return Err(Error::Invalid {
                            name: "rotate",
                            value: path.display().to_string(),
                            reason: "a single-file writer cannot rotate; use create_shards".into(),
                        });
                    }
                    self.close_current()?;
                    self.open_next()?;
                }
                Command::Finish => break,
            }
        }
        Ok(())
    }
}

fn add_channel(w: &mut McapWriter, topic: &str, schema: &SchemaDef) -> mcap::McapResult<u16> {
    let schema_id = w.add_schema(&schema.name, &schema.encoding, &schema.data)?;
    w.add_channel(schema_id, topic, "protobuf", &BTreeMap::new())
}

fn write_metadata(
    w: &mut McapWriter,
    name: &str,
    entries: &BTreeMap<String, String>,
) -> mcap::McapResult<()> {
    w.write_metadata(&mcap::records::Metadata {
        name: name.to_string(),
        metadata: entries.clone(),
    })
}

fn attach(w: &mut McapWriter, name: &str, media_type: &str, data: &[u8]) -> mcap::McapResult<()> {
    w.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: name.to_string(),
        media_type: media_type.to_string(),
        data: std::borrow::Cow::Borrowed(data),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schema() -> SchemaDef {
        SchemaDef::protobuf("tripod_gym.VecStep", crate::schema::file_descriptor_set())
    }

    #[test]
    fn a_full_queue_blocks_counts_the_stall_and_drops_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.mcap");
        // One slot, and messages the thread needs a while to compress: the queue fills.
        let mut w = WriterOptions::new()
            .queue_capacity(1)
            .compression(Compression::Zstd { level: 19 })
            .create(&path)
            .unwrap();
        let ch = w.add_channel("/rl/step", schema()).unwrap();
        let payload: Vec<u8> = (0..2_000_000u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
            .collect();
        for t in 0..6 {
            w.write(ch, t, payload.clone()).unwrap();
        }
        let summary = w.finish().unwrap();
        assert_eq!(summary.stats.messages, 6);
        assert!(summary.stats.stall_secs > 0.0, "{:?}", summary.stats);
        let bytes = std::fs::read(&path).unwrap();
        let n = mcap::MessageStream::new(&bytes).unwrap().count();
        assert_eq!(n, 6);
    }

    #[test]
    fn bad_options_and_misuse_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        assert!(WriterOptions::new()
            .compression(Compression::Zstd { level: 40 })
            .create(dir.path().join("a.mcap"))
            .is_err());
        assert!(WriterOptions::new()
            .compression(Compression::Zstd { level: 0 })
            .create(dir.path().join("a0.mcap"))
            .is_err());
        assert!("zstd:-9".parse::<Compression>().is_err());
        assert!("zstd:x".parse::<Compression>().is_err());
        assert!("gzip".parse::<Compression>().is_err());
        assert_eq!("zstd".parse::<Compression>().unwrap(), Compression::zstd());
        assert_eq!(
            "zstd:3".parse::<Compression>().unwrap(),
            Compression::Zstd { level: 3 }
        );
        assert!(WriterOptions::new()
            .queue_capacity(0)
            .create(dir.path().join("b.mcap"))
            .is_err());
        let mut w = WriterOptions::new()
            .create(dir.path().join("c.mcap"))
            .unwrap();
        assert!(
            w.write(ChannelId(3), 0, vec![]).is_err(),
            "unregistered channel"
        );
        // A single file cannot rotate; the error surfaces on a later call or at finish.
        w.rotate().unwrap();
        assert!(w.finish().is_err());
    }
}
