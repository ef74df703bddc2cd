//! Rebuilding a file whose writer was killed: every complete record up to the first
//! unreadable one (in practice, the chunk being written) is kept, and a proper summary and
//! index are written.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use mcap::records::Record;

use crate::error::{Error, Result};

/// What [`recover`] kept.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecoverReport {
    /// Messages copied.
    pub messages: u64,
    /// Complete chunks read.
    pub chunks: u64,
    /// Metadata records and attachments copied.
    pub metadata_and_attachments: u64,
    /// The input ended properly (nothing was lost).
    pub input_was_complete: bool,
    /// Why reading stopped early, when it did.
    pub stopped_at: Option<String>,
}

/// Copies the readable part of `input` into a complete MCAP file at `output`.
pub fn recover(input: impl AsRef<Path>, output: impl AsRef<Path>) -> Result<RecoverReport> {
    let (input, output) = (input.as_ref(), output.as_ref());
    let bytes = std::fs::read(input).map_err(|e| Error::io(input, "reading", e))?;
    let reader = mcap::read::LinearReader::new_with_options(
        &bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .map_err(|e| Error::mcap(input, e))?;
    let file = File::create(output).map_err(|e| Error::io(output, "creating file", e))?;
    let out_err = Error::mcap_write(output);
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        // The writer's default level (see `Compression::ZSTD_DEFAULT_LEVEL` on the cast).
        .compression_level(crate::Compression::ZSTD_DEFAULT_LEVEL as u32)
        .create(BufWriter::new(file))
        .map_err(out_err)?;
    let mut report = RecoverReport::default();
    let mut schemas: HashMap<u16, u16> = HashMap::new();
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let mut stopped = None;

    // Records come either at top level or inside chunks; both go through `copy`.
    let mut copy = |record: Record<'_>,
                    w: &mut mcap::Writer<BufWriter<File>>,
                    report: &mut RecoverReport|
     -> Result<()> {
        match record {
            Record::Schema { header, data } => {
                let id = w
                    .add_schema(&header.name, &header.encoding, &data)
                    .map_err(out_err)?;
                schemas.insert(header.id, id);
            }
            Record::Channel(c) => {
                let schema_id = if c.schema_id == 0 {
                    0
                } else {
                    *schemas.get(&c.schema_id).ok_or_else(|| {
                        Error::mcap(input, format!("channel {} before its schema", c.topic))
                    })?
                };
                let id = w
                    .add_channel(schema_id, &c.topic, &c.message_encoding, &c.metadata)
                    .map_err(out_err)?;
                channels.insert(c.id, id);
            }
            Record::Message { header, data } => {
                let channel_id = *channels.get(&header.channel_id).ok_or_else(|| {
                    Error::mcap(
                        input,
                        format!("message on unknown channel {}", header.channel_id),
                    )
                })?;
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id,
                        ..header
                    },
                    &data,
                )
                .map_err(out_err)?;
                report.messages += 1;
            }
            Record::Metadata(m) => {
                w.write_metadata(&m).map_err(out_err)?;
                report.metadata_and_attachments += 1;
            }
            Record::Attachment { header, data, .. } => {
                w.attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })
                .map_err(out_err)?;
                report.metadata_and_attachments += 1;
            }
            Record::DataEnd(_) => report.input_was_complete = true,
            _ => {}
        }
        Ok(())
    };

    'outer: for record in reader {
        match record {
            Err(e) => {
                stopped = Some(e.to_string());
                break;
            }
            Ok(Record::Chunk { header, data }) => {
                // Decode the whole chunk before copying any of it: a chunk is kept or lost whole.
                let records: Vec<_> = match mcap::read::ChunkReader::new(header, &data)
                    .and_then(|r| r.collect::<mcap::McapResult<Vec<_>>>())
                {
                    Ok(r) => r,
                    Err(e) => {
                        stopped = Some(e.to_string());
                        break 'outer;
                    }
                };
                report.chunks += 1;
                for r in records {
                    copy(r, &mut w, &mut report)?;
                }
            }
            Ok(r) => copy(r, &mut w, &mut report)?,
        }
    }
    if stopped.is_some() {
        report.input_was_complete = false;
    }
    report.stopped_at = stopped;
    w.finish().map_err(out_err)?;
    Ok(report)
}
