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

mod handle;
mod options;
mod thread;

pub use handle::{ChannelId, RolloutWriter, SchemaDef, WriteStats, WriteSummary};
pub use options::{Compression, WriterOptions};

// The parts see each other through `use super::*`.
#[allow(unused_imports)]
use handle::*;
#[allow(unused_imports)]
use options::*;
#[allow(unused_imports)]
use thread::*;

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
