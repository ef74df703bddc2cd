//! The handle the simulation holds: channels, schemas, the bounded queue and its statistics.

use super::*;

/// A channel registered with [`RolloutWriter::add_channel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ChannelId(pub(super) usize);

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

pub(super) enum Command {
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
pub(super) struct Shared {
    pub(super) messages: AtomicU64,
    pub(super) message_bytes: AtomicU64,
}

/// Writes MCAP files on a background thread. Register channels, write messages, then
/// [`RolloutWriter::finish`] (dropping an unfinished writer also finishes it, ignoring
/// errors).
pub struct RolloutWriter {
    pub(super) tx: Option<SyncSender<Command>>,
    pub(super) thread: Option<JoinHandle<Result<WriteSummary>>>,
    pub(super) shared: Arc<Shared>,
    pub(super) stall_secs: f64,
    pub(super) num_channels: usize,
    pub(super) first_path: PathBuf,
}

impl RolloutWriter {
    pub(super) fn start(options: WriterOptions, destination: Destination) -> Result<Self> {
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

    pub(super) fn send(&mut self, command: Command) -> Result<()> {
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

    pub(super) fn join(&mut self) -> Result<WriteSummary> {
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

    pub(super) fn register(
        &mut self,
        topic: &str,
        schema: SchemaDef,
        side: bool,
    ) -> Result<ChannelId> {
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

    pub(super) fn finish_inner(&mut self) -> Result<WriteSummary> {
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
