//! The HIL robot on a pseudo-terminal: the loop that reads instructions, answers them with
//! wire timing, and keeps the simulation on the wall clock.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serial2::SerialPort;

use super::HilRobot;
use crate::bus::Transport;
use crate::clock::sleep_until;
use crate::error::{Error, Result};
use crate::protocol::Decoder;

/// A pseudo-terminal: the HIL robot's end, and the path a client opens as a serial port.
pub struct HilPty {
    /// The HIL's end (the pty master).
    pub device: SerialPort,
    /// The client's end, kept open so the pty outlives a client that disconnects and
    /// reconnects (and so its settings persist).
    pub client_end: SerialPort,
    /// Path of the client's end (`/dev/pts/N`).
    pub path: PathBuf,
}

/// Opens a pseudo-terminal in raw mode.
pub fn open_pty() -> Result<HilPty> {
    use std::os::unix::io::AsRawFd;
    let (device, client_end) = SerialPort::pair()?;
    let mut settings = client_end.get_configuration()?;
    settings.set_raw();
    client_end.set_configuration(&settings)?;
    let path = std::fs::read_link(format!("/proc/self/fd/{}", client_end.as_raw_fd()))?;
    Ok(HilPty {
        device,
        client_end,
        path,
    })
}

/// Serves `robot` on `port` (the pty's device end) until `stop` is set. Returns the number
/// of instructions answered.
pub fn serve(port: &mut impl Transport, robot: &mut HilRobot, stop: &AtomicBool) -> Result<u64> {
    let t0 = Instant::now();
    let mut decoder = Decoder::new();
    let mut buf = vec![0u8; 4096];
    let mut answered = 0;
    while !stop.load(Ordering::Relaxed) {
        let now = t0.elapsed().as_secs_f64();
        robot.advance(now);
        let n = match port.receive(&mut buf, Instant::now() + Duration::from_millis(1)) {
            Ok(n) => n,
            // The client closed its end (EIO on the master until it reopens): keep serving.
            Err(e) if e.raw_os_error() == Some(5) => {
                std::thread::sleep(Duration::from_millis(1));
                0
            }
            Err(e) => return Err(Error::Io(e)),
        };
        if n == 0 {
            continue;
        }
        decoder.push(&buf[..n]);
        while let Some(r) = decoder.next() {
            let Ok(p) = r else { continue };
            if p.instruction == crate::protocol::instruction::STATUS {
                continue;
            }
            let received = t0.elapsed().as_secs_f64();
            let mut at = Instant::now();
            for (delay, bytes) in robot.handle(&p, received) {
                at += Duration::from_secs_f64(delay);
                sleep_until(at);
                port.send(&bytes)?;
            }
            answered += 1;
        }
    }
    Ok(answered)
}
