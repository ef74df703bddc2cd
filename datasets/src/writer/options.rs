//! Where and how files are written: compression and the writer's options.

use super::*;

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

pub(super) fn validate_level(compression: Compression) -> Result<()> {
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
pub(super) enum Destination {
    File(PathBuf),
    Shards { dir: PathBuf, stem: String },
}

/// Options of a [`RolloutWriter`], a consuming builder:
/// `WriterOptions::new().compression(Compression::Lz4).create("run.mcap")`.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    pub(super) compression: Compression,
    pub(super) chunk_size_bytes: u64,
    pub(super) queue_capacity: usize,
    pub(super) shard_max_bytes: Option<u64>,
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
        self.validate()?;
        RolloutWriter::start(self, Destination::File(path.as_ref().to_path_buf()))
    }

    /// Creates `dir/{stem}-00000.mcap` and the shards after it (see
    /// [`WriterOptions::shard_max_bytes`] and [`RolloutWriter::rotate`]). Makes `dir`.
    pub fn create_shards(self, dir: impl AsRef<Path>, stem: &str) -> Result<RolloutWriter> {
        self.validate()?; // before the directory is made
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

    pub(super) fn validate(&self) -> Result<()> {
        validate_level(self.compression)?;
        if self.shard_max_bytes == Some(0) {
            // Zero would start a new shard at every message.
            return Err(Error::Invalid {
                name: "shard_max_bytes",
                value: "0".into(),
                reason: "must be >= 1 (absent: no size limit)".into(),
            });
        }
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
