//! Dynamixel Protocol 2.0 packets: encoding (CRC-16, byte stuffing) and a streaming decoder
//! that resynchronises after noise, truncation or a bad checksum.
//!
//! A packet is `FF FF FD 00 | ID | LEN_L LEN_H | INST | params | CRC_L CRC_H`, where
//! `LEN = stuffed params + 3` and the CRC (polynomial 0x8005, initial 0, not reflected) covers
//! everything before it. Between INST and the CRC each `FF FF FD` is sent as `FF FF FD FD`.
//! A status packet is instruction 0x55 whose first parameter is the error byte.

use crate::error::{Error, Result};

/// The four header bytes of every packet.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The broadcast ID: every device executes; none replies (except Ping and the sync reads).
pub const BROADCAST_ID: u8 = 0xFE;
/// The largest ID a device may have.
pub const MAX_DEVICE_ID: u8 = 252;
/// The longest LEN the decoder accepts. Longer lengths are noise: no X-series reply comes
/// near it, and accepting them would make one bad byte stall the stream for seconds.
pub const MAX_LENGTH: usize = 1024;
/// Bytes of a packet besides its (stuffed) parameters: header, ID, LEN, INST, CRC.
pub const OVERHEAD_BYTES: usize = 10;

/// Instruction codes (the status packet's is [`instruction::STATUS`]).
pub mod instruction {
    /// Ping: the device answers with its model number and firmware version.
    pub const PING: u8 = 0x01;
    /// Read `length` bytes from `address`.
    pub const READ: u8 = 0x02;
    /// Write bytes at `address`.
    pub const WRITE: u8 = 0x03;
    /// Reboot (clears the hardware-error latch).
    pub const REBOOT: u8 = 0x08;
    /// The reply of a device.
    pub const STATUS: u8 = 0x55;
    /// One instruction, many devices read the same block; each replies in turn.
    pub const SYNC_READ: u8 = 0x82;
    /// One instruction, each device gets its own data for the same block.
    pub const SYNC_WRITE: u8 = 0x83;
}

/// Bits of a status packet's error byte.
pub mod status_error {
    /// Bit 7: the device has a hardware error (read Hardware Error Status, address 70).
    pub const ALERT: u8 = 0x80;
    /// Low 7 bits: the error number.
    pub const NUMBER_MASK: u8 = 0x7F;
    /// 1: the instruction failed.
    pub const RESULT_FAIL: u8 = 1;
    /// 2: undefined instruction.
    pub const INSTRUCTION: u8 = 2;
    /// 3: the instruction's CRC did not match.
    pub const CRC: u8 = 3;
    /// 4: data outside the item's range (also: a goal write after the bus watchdog fired).
    pub const DATA_RANGE: u8 = 4;
    /// 5: data shorter than the item.
    pub const DATA_LENGTH: u8 = 5;
    /// 6: data outside the configured limit.
    pub const DATA_LIMIT: u8 = 6;
    /// 7: the item is read-only, or EEPROM while torque is on.
    pub const ACCESS: u8 = 7;

    /// A name for an error number, for messages.
    pub use crate::error::status_error_name as name;
}

const fn crc_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x8005
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

static CRC_TABLE: [u16; 256] = crc_table();

/// CRC-16 of Protocol 2.0 (CRC-16/BUYPASS: polynomial 0x8005, initial 0, not reflected).
pub fn crc16(bytes: &[u8]) -> u16 {
    bytes.iter().fold(0u16, |crc, &b| {
        (crc << 8) ^ CRC_TABLE[(((crc >> 8) as u8) ^ b) as usize]
    })
}

/// One packet, its parameters unstuffed. For a status packet `params[0]` is the error byte.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Packet {
    /// Device ID (the sender of a status, the addressee of an instruction).
    pub id: u8,
    /// Instruction code ([`instruction`]).
    pub instruction: u8,
    /// Parameters, unstuffed.
    pub params: Vec<u8>,
}

impl Packet {
    /// An instruction packet.
    pub fn new(id: u8, instruction: u8, params: Vec<u8>) -> Self {
        Self {
            id,
            instruction,
            params,
        }
    }

    /// A status packet from device `id` with `error` and `data`.
    pub fn status(id: u8, error: u8, data: &[u8]) -> Self {
        let mut params = Vec::with_capacity(data.len() + 1);
        params.push(error);
        params.extend_from_slice(data);
        Self::new(id, instruction::STATUS, params)
    }

    /// Ping `id`.
    pub fn ping(id: u8) -> Self {
        Self::new(id, instruction::PING, Vec::new())
    }

    /// Read `length` bytes at `address` of device `id`.
    pub fn read(id: u8, address: u16, length: u16) -> Self {
        let mut p = address.to_le_bytes().to_vec();
        p.extend_from_slice(&length.to_le_bytes());
        Self::new(id, instruction::READ, p)
    }

    /// Write `data` at `address` of device `id`.
    pub fn write(id: u8, address: u16, data: &[u8]) -> Self {
        let mut p = address.to_le_bytes().to_vec();
        p.extend_from_slice(data);
        Self::new(id, instruction::WRITE, p)
    }

    /// Reboot device `id`.
    pub fn reboot(id: u8) -> Self {
        Self::new(id, instruction::REBOOT, Vec::new())
    }

    /// Sync Read of `length` bytes at `address` from `ids` (each replies in turn).
    pub fn sync_read(address: u16, length: u16, ids: &[u8]) -> Self {
        let mut p = address.to_le_bytes().to_vec();
        p.extend_from_slice(&length.to_le_bytes());
        p.extend_from_slice(ids);
        Self::new(BROADCAST_ID, instruction::SYNC_READ, p)
    }

    /// Sync Write at `address`: each `(id, data)`; every `data` must have the same length.
    pub fn sync_write(address: u16, writes: &[(u8, &[u8])]) -> Result<Self> {
        let length = writes.first().map_or(0, |(_, d)| d.len());
        if let Some((id, d)) = writes.iter().find(|(_, d)| d.len() != length) {
            return Err(Error::Invalid(format!(
                "sync write: device {id} has {} bytes, the first has {length}",
                d.len()
            )));
        }
        let mut p = address.to_le_bytes().to_vec();
        p.extend_from_slice(&(length as u16).to_le_bytes());
        for (id, d) in writes {
            p.push(*id);
            p.extend_from_slice(d);
        }
        Ok(Self::new(BROADCAST_ID, instruction::SYNC_WRITE, p))
    }

    /// A status packet's error byte (0 for an instruction or an empty status).
    pub fn error(&self) -> u8 {
        if self.instruction == instruction::STATUS {
            self.params.first().copied().unwrap_or(0)
        } else {
            0
        }
    }

    /// A status packet's data (the parameters after the error byte).
    pub fn data(&self) -> &[u8] {
        if self.instruction == instruction::STATUS && !self.params.is_empty() {
            &self.params[1..]
        } else {
            &self.params
        }
    }

    /// Appends the packet's wire bytes (stuffed, with LEN and CRC) to `out`.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let start = out.len();
        out.extend_from_slice(&HEADER);
        out.push(self.id);
        out.extend_from_slice(&[0, 0]);
        let body = out.len();
        out.push(self.instruction);
        let mut stuff = Stuffing::default();
        for &b in &self.params {
            out.push(b);
            if stuff.feed(b) {
                out.push(0xFD);
            }
        }
        let len = (out.len() - body + 2) as u16;
        out[body - 2..body].copy_from_slice(&len.to_le_bytes());
        let crc = crc16(&out[start..]);
        out.extend_from_slice(&crc.to_le_bytes());
    }

    /// The packet's wire bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(OVERHEAD_BYTES + self.params.len() + 4);
        self.encode_into(&mut out);
        out
    }
}

/// Tracks the `FF FF FD` pattern over a byte stream (stuffing and unstuffing agree on it).
#[derive(Default)]
struct Stuffing {
    /// Bytes of `FF FF FD` matched so far.
    matched: u8,
}

impl Stuffing {
    /// Feeds one byte; `true` when it completes `FF FF FD` (the next byte on the wire is
    /// the stuffing `FD`).
    fn feed(&mut self, b: u8) -> bool {
        self.matched = match (self.matched, b) {
            (0 | 1, 0xFF) => self.matched + 1,
            (2, 0xFF) => 2,
            (2, 0xFD) => 3,
            _ => 0,
        };
        if self.matched == 3 {
            self.matched = 0;
            return true;
        }
        false
    }
}

/// Removes byte stuffing: each `FF FF FD FD` becomes `FF FF FD`.
pub fn unstuff(stuffed: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(stuffed.len());
    let mut stuff = Stuffing::default();
    let mut skip_next_fd = false;
    for &b in stuffed {
        if skip_next_fd {
            skip_next_fd = false;
            if b == 0xFD {
                continue;
            }
            // A sender that did not stuff: keep the byte as data.
        }
        out.push(b);
        skip_next_fd = stuff.feed(b);
    }
    out
}

/// Why bytes on the wire were not a packet. The decoder has already skipped past them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// Bytes before a header (noise, or the tail of a damaged packet).
    Garbage {
        /// How many bytes were skipped.
        skipped: usize,
    },
    /// A LEN below 3 or above [`MAX_LENGTH`].
    BadLength {
        /// The length read.
        length: usize,
    },
    /// The CRC did not match.
    Crc {
        /// Device ID the packet claimed.
        id: u8,
        /// CRC in the packet.
        received: u16,
        /// CRC of its bytes.
        computed: u16,
    },
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DecodeError::Garbage { skipped } => write!(f, "{skipped} bytes before a header"),
            DecodeError::BadLength { length } => {
                write!(f, "packet length {length} outside 3..={MAX_LENGTH}")
            }
            DecodeError::Crc {
                id,
                received,
                computed,
            } => write!(
                f,
                "CRC mismatch in a packet from ID {id}: {received:#06x} received, {computed:#06x} computed"
            ),
        }
    }
}

/// A streaming decoder: push bytes as they arrive, take packets (or the errors between them)
/// out. It never panics and always finds the next header after damage.
#[derive(Debug, Default)]
pub struct Decoder {
    buf: Vec<u8>,
}

impl Decoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes held, not yet decoded.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Drops everything held (a new transaction starts).
    pub fn clear(&mut self) {
        self.buf.clear();
    }

    /// The next packet or error; `None` when more bytes are needed.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<std::result::Result<Packet, DecodeError>> {
        let start = find_header(&self.buf);
        if start > 0 {
            self.buf.drain(..start);
            return Some(Err(DecodeError::Garbage { skipped: start }));
        }
        if self.buf.len() < 7 {
            return None;
        }
        let length = u16::from_le_bytes([self.buf[5], self.buf[6]]) as usize;
        if !(3..=MAX_LENGTH).contains(&length) {
            // Skip this header's first byte; the search resumes inside it.
            self.buf.drain(..1);
            return Some(Err(DecodeError::BadLength { length }));
        }
        let total = 7 + length;
        if self.buf.len() < total {
            return None;
        }
        let received = u16::from_le_bytes([self.buf[total - 2], self.buf[total - 1]]);
        let computed = crc16(&self.buf[..total - 2]);
        if received != computed {
            let id = self.buf[4];
            self.buf.drain(..1);
            return Some(Err(DecodeError::Crc {
                id,
                received,
                computed,
            }));
        }
        let packet = Packet {
            id: self.buf[4],
            instruction: self.buf[7],
            params: unstuff(&self.buf[8..total - 2]),
        };
        self.buf.drain(..total);
        Some(Ok(packet))
    }
}

/// Index of the first possible header start: a full header, or a prefix of one at the end.
fn find_header(buf: &[u8]) -> usize {
    (0..buf.len())
        .find(|&i| {
            let n = (buf.len() - i).min(HEADER.len());
            buf[i..i + n] == HEADER[..n]
        })
        .unwrap_or(buf.len())
}

/// Time to send `bytes` at `baud` (8N1: 10 bits a byte), s.
pub fn wire_time_secs(bytes: usize, baud: u32) -> f64 {
    bytes as f64 * 10.0 / baud as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|b| u8::from_str_radix(b, 16).unwrap())
            .collect()
    }

    fn decode_one(bytes: &[u8]) -> Packet {
        let mut d = Decoder::new();
        d.push(bytes);
        let p = d.next().expect("a packet").expect("no error");
        assert_eq!(d.pending(), 0);
        p
    }

    #[test]
    fn crc_table_starts_as_the_manual_prints_it() {
        assert_eq!(&CRC_TABLE[..4], &[0x0000, 0x8005, 0x800F, 0x000A]);
    }

    // The ROBOTIS e-Manual's worked packets (Protocol 2.0, "Instruction Details").
    #[test]
    fn manual_ping() {
        let wire = hex("FF FF FD 00 01 03 00 01 19 4E");
        assert_eq!(Packet::ping(1).encode(), wire);
        assert_eq!(decode_one(&wire), Packet::ping(1));
        // Its reply: model 1030 (XM430-W350 in the manual's example), firmware 38.
        let reply = hex("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D");
        assert_eq!(Packet::status(1, 0, &[0x06, 0x04, 0x26]).encode(), reply);
    }

    #[test]
    fn manual_read() {
        // Read Present Position (132, 4 bytes) of ID 1.
        let wire = hex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15");
        assert_eq!(Packet::read(1, 132, 4).encode(), wire);
        assert_eq!(decode_one(&wire), Packet::read(1, 132, 4));
        let reply = hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0");
        let status = decode_one(&reply);
        assert_eq!(status.error(), 0);
        assert_eq!(status.data(), &[0xA6, 0, 0, 0]);
        assert_eq!(status.encode(), reply);
    }

    #[test]
    fn manual_write() {
        // Write Goal Position 512 (116, 4 bytes) to ID 1.
        let wire = hex("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89");
        assert_eq!(Packet::write(1, 116, &512u32.to_le_bytes()).encode(), wire);
        let ack = hex("FF FF FD 00 01 04 00 55 00 A1 0C");
        assert_eq!(Packet::status(1, 0, &[]).encode(), ack);
    }

    #[test]
    fn manual_sync_read_and_write() {
        let read = hex("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA");
        assert_eq!(Packet::sync_read(132, 4, &[1, 2]).encode(), read);
        assert_eq!(decode_one(&read), Packet::sync_read(132, 4, &[1, 2]));
        // Goal Position 150 to ID 1 and 170 to ID 2.
        let write = hex("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87");
        let p = Packet::sync_write(
            116,
            &[
                (1, &150u32.to_le_bytes()[..]),
                (2, &170u32.to_le_bytes()[..]),
            ],
        )
        .unwrap();
        assert_eq!(p.encode(), write);
        assert!(Packet::sync_write(116, &[(1, &[0u8; 4][..]), (2, &[0u8; 2][..])]).is_err());
    }

    #[test]
    fn status_with_an_error_and_the_alert_bit() {
        // The manual's status with error: ID 1, Data Limit error (6) after a bad write.
        let s = Packet::status(1, status_error::DATA_LIMIT, &[]);
        let back = decode_one(&s.encode());
        assert_eq!(
            back.error() & status_error::NUMBER_MASK,
            status_error::DATA_LIMIT
        );
        let alert = Packet::status(3, status_error::ALERT, &[1, 2]);
        let back = decode_one(&alert.encode());
        assert_ne!(back.error() & status_error::ALERT, 0);
        assert_eq!(back.data(), &[1, 2]);
    }

    #[test]
    fn stuffing_round_trips_and_counts_in_length() {
        let p = Packet::write(1, 116, &[0xFF, 0xFF, 0xFD, 0x00, 0xFF, 0xFF, 0xFD]);
        let wire = p.encode();
        // Two patterns, two stuffing bytes.
        assert_eq!(wire.len(), OVERHEAD_BYTES + p.params.len() + 2);
        assert_eq!(
            u16::from_le_bytes([wire[5], wire[6]]) as usize,
            p.params.len() + 3 + 2
        );
        assert_eq!(decode_one(&wire), p);
        // A literal FF FF FD FD in the data is sent as FF FF FD FD FD.
        let p = Packet::write(1, 0, &[0xFF, 0xFF, 0xFD, 0xFD]);
        assert_eq!(decode_one(&p.encode()), p);
    }

    #[test]
    fn decoder_resynchronises_after_noise_and_bad_crc() {
        let good = Packet::ping(7).encode();
        let mut bad = Packet::read(1, 132, 10).encode();
        let n = bad.len();
        bad[n - 1] ^= 0x55;
        let mut d = Decoder::new();
        d.push(&[0x00, 0xFF, 0x12]);
        d.push(&bad);
        d.push(&good[..5]);
        let mut packets = Vec::new();
        let mut errors = 0;
        while let Some(r) = d.next() {
            match r {
                Ok(p) => packets.push(p),
                Err(_) => errors += 1,
            }
        }
        assert!(packets.is_empty() && errors >= 2);
        d.push(&good[5..]);
        loop {
            match d.next() {
                Some(Ok(p)) => {
                    packets.push(p);
                    break;
                }
                Some(Err(_)) => continue,
                None => break,
            }
        }
        assert_eq!(packets, vec![Packet::ping(7)]);
    }

    #[test]
    fn wire_time_of_a_nine_servo_cycle() {
        // Sync write of 4 bytes to 9 servos + sync read of 10 bytes from 9: about 2.7 ms
        // at 1 Mbaud (deployment notes).
        let write = OVERHEAD_BYTES + 4 + 9 * 5;
        let read = OVERHEAD_BYTES + 4 + 9 + 9 * (OVERHEAD_BYTES + 1 + 10);
        let t = wire_time_secs(write + read, 1_000_000);
        assert!((2.5e-3..3.2e-3).contains(&t), "{t}");
    }
}
