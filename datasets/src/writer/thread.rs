//! The writer thread: encodes, compresses and writes the MCAP files, shards them and finishes them.

use super::*;

pub(super) type McapWriter = mcap::Writer<BufWriter<File>>;

pub(super) struct WriterThread {
    pub(super) options: WriterOptions,
    pub(super) destination: Destination,
    pub(super) files: Vec<PathBuf>,
    pub(super) current: Option<(McapWriter, Vec<u16>)>,
    pub(super) channels: Vec<(String, SchemaDef)>,
    pub(super) side: Vec<bool>,
    pub(super) sequences: Vec<u32>,
    /// Side-channel messages waiting for a chunk of their own.
    pub(super) pending: Vec<(usize, u64, u32, Vec<u8>)>,
    pub(super) pending_bytes: u64,
    pub(super) metadata: Vec<(String, BTreeMap<String, String>)>,
    pub(super) attachments: Vec<(String, String, Vec<u8>)>,
    pub(super) bytes_in_file: u64,
    pub(super) shared: Arc<Shared>,
}

impl WriterThread {
    pub(super) fn path(&self) -> &Path {
        self.files
            .last()
            .map(|p| p.as_path())
            .unwrap_or(Path::new(""))
    }

    pub(super) fn open_next(&mut self) -> Result<()> {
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
    pub(super) fn write_pending(&mut self) -> Result<()> {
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

    pub(super) fn close_current(&mut self) -> Result<()> {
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

    pub(super) fn run(mut self, rx: Receiver<Command>) -> Result<WriteSummary> {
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

    pub(super) fn run_loop(&mut self, rx: &Receiver<Command>) -> Result<()> {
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

pub(super) fn add_channel(
    w: &mut McapWriter,
    topic: &str,
    schema: &SchemaDef,
) -> mcap::McapResult<u16> {
    let schema_id = w.add_schema(&schema.name, &schema.encoding, &schema.data)?;
    w.add_channel(schema_id, topic, "protobuf", &BTreeMap::new())
}

pub(super) fn write_metadata(
    w: &mut McapWriter,
    name: &str,
    entries: &BTreeMap<String, String>,
) -> mcap::McapResult<()> {
    w.write_metadata(&mcap::records::Metadata {
        name: name.to_string(),
        metadata: entries.clone(),
    })
}

pub(super) fn attach(
    w: &mut McapWriter,
    name: &str,
    media_type: &str,
    data: &[u8],
) -> mcap::McapResult<()> {
    w.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: name.to_string(),
        media_type: media_type.to_string(),
        data: std::borrow::Cow::Borrowed(data),
    })
}
