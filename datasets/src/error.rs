//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong writing, reading or replaying a recording.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file system refused (unwritable path, disk full, missing file).
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP layer failed: a truncated or corrupt file, a CRC mismatch, a bad record.
    #[error("{path}: not a readable MCAP file: {message}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the MCAP reader or writer said.
        message: String,
    },
    /// The file is MCAP but not a tripod-gym recording this version can read.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A channel carries a schema this reader does not know.
    #[error("{path}: channel {topic} has unknown schema {schema:?} (encoding {encoding:?})")]
    UnknownSchema {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
        /// The schema's name.
        schema: String,
        /// The schema's encoding.
        encoding: String,
    },
    /// The recording was written in a format version this reader does not read.
    #[error("{path}: format version {found}, this tripod-gym reads version {supported}")]
    Version {
        /// The file.
        path: PathBuf,
        /// The version in the file.
        found: String,
        /// The version this crate reads.
        supported: u32,
    },
    /// A message does not decode, or its arrays have the wrong size.
    #[error("{path}: message {index} on {topic}: {message}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
        /// Index of the message on its channel.
        index: u64,
        /// What is wrong.
        message: String,
    },
    /// The writer thread stopped (after an earlier error, or it panicked).
    #[error("the MCAP writer thread stopped: {message}")]
    WriterStopped {
        /// Why.
        message: String,
    },
    /// An argument is out of range.
    #[error("invalid {name} = {value}: {reason}")]
    Invalid {
        /// Parameter.
        name: &'static str,
        /// Value given.
        value: String,
        /// Constraint.
        reason: String,
    },
    /// A replay asked for an episode the file does not hold.
    #[error(
        "{path}: no complete episode {episode_id} (the file holds {available} complete episodes)"
    )]
    NoSuchEpisode {
        /// The file.
        path: PathBuf,
        /// The episode asked for.
        episode_id: u64,
        /// Complete episodes in the file.
        available: usize,
    },
    /// The simulation refused (bad config, wrong buffer size).
    #[error(transparent)]
    Env(#[from] tripod_env::Error),
}

impl Error {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: &'static str,
        source: std::io::Error,
    ) -> Self {
        Error::Io {
            path: path.into(),
            action,
            source,
        }
    }

    pub(crate) fn mcap(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> Self {
        Error::Mcap {
            path: path.into(),
            message: e.to_string(),
        }
    }

    /// A file that the MCAP reader refused, described for its user: what is wrong in words,
    /// and, where the file may be intact up to a point, how to get that part back.
    pub(crate) fn damaged(path: &std::path::Path, e: &mcap::McapError) -> Self {
        use mcap::McapError as M;
        let what = match e {
            M::BadMagic => "it does not begin or end with MCAP's magic bytes".to_string(),
            M::BadFooter | M::UnexpectedEof => {
                "it ends in the middle of a record (the file was cut short, or its end is damaged)"
                    .to_string()
            }
            M::BadChunkCrc { .. } | M::BadDataCrc { .. } | M::BadSummaryCrc { .. } => {
                format!("a checksum does not match, so bytes were changed ({e})")
            }
            M::RecordTooLarge { opcode, len } => format!(
                "a record (opcode {opcode:#04x}) claims {len} bytes: the bytes around it are damaged"
            ),
            M::Parse(p) => format!("a record does not parse ({})", one_line(&p.to_string())),
            e => format!("a record is malformed ({e})"),
        };
        Error::Mcap {
            path: path.to_path_buf(),
            message: format!("{what}; {}", recover_hint(path)),
        }
    }

    /// Maps an MCAP writer error for `path`: I/O failures (a full disk, a closed file) become
    /// [`Error::Io`], the rest [`Error::Mcap`].
    pub(crate) fn mcap_write(
        path: &std::path::Path,
    ) -> impl Fn(mcap::McapError) -> Self + Copy + '_ {
        move |e| match e {
            mcap::McapError::Io(io) => Error::io(path, "writing", io),
            e => Error::mcap(path, e),
        }
    }

    pub(crate) fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// How to get back the intact part of a damaged recording.
pub(crate) fn recover_hint(path: &std::path::Path) -> String {
    format!(
        "`tripod recover {} FIXED.mcap` keeps every intact chunk",
        path.display()
    )
}

/// binrw's messages span lines (a boxed, coloured backtrace of the fields being read); the
/// first frame says what failed.
fn one_line(s: &str) -> String {
    // Drop ANSI colour sequences (ESC [ ... letter).
    let mut plain = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            plain.push(c);
        }
    }
    plain
        .lines()
        .map(|l| l.trim_matches(|c: char| !c.is_ascii_alphanumeric()))
        .map(|l| l.trim_start_matches(|c: char| c.is_ascii_digit() || c == ':' || c == ' '))
        .map(|l| l.strip_prefix("Error: ").unwrap_or(l))
        .find(|l| !l.is_empty() && !l.starts_with("Backtrace"))
        .unwrap_or("no detail")
        .to_string()
}

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
