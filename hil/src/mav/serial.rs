//! A serial MAVLink link (`serial:DEV:BAUD`): a companion computer on an autopilot's TELEM
//! port, a USB autopilot, a telemetry radio. The tty is opened without becoming the process's
//! controlling terminal and without waiting for carrier, locked against a second reader, put in
//! raw mode (8 data bits, no parity, one stop bit, no flow control, no echo, no line editing) at
//! the asked baud, and drained of what was queued before it was opened. Bytes in and out, with a
//! read timeout so the caller's loop can check for a termination request; framing is the
//! caller's (`super::frames::Splitter`, the firmware's decoder, as for TCP). Nothing here parses
//! MAVLink or decides anything.
//!
//! Why rustix's `termios` rather than rust-mavlink's serial connection or the `serialport`
//! crate (2026-12-25):
//! - rust-mavlink 0.21's `transport-direct-serial` is compiled only with the crate's `std`
//!   feature (its `connection` module is `cfg(feature = "std")`), which this workspace cannot
//!   turn on (the firmware builds mavlink with `embedded`; see `super::url`). It also hands out
//!   parsed messages (`MavConnection::recv`), while the supervisor must give the firmware the
//!   raw frame bytes, so it would not fit [`super::socket::MavSocket`]'s bytes in, bytes out.
//! - `serialport` 4.7 (what rust-mavlink uses) needs `libudev` (and `libudev-dev` to build) by
//!   default, and even with `default-features = false` brings `nix` 0.26, `scopeguard` and
//!   `unescaper`: a second Unix system-call crate beside rustix.
//! - rustix 1.1 is already in the tree (flock, prctl); its `termios` and `event` features add no
//!   crate. It sets any integer baud (Linux `termios2`/`BOTHER`) and reads the result back.

use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

use rustix::event::{PollFd, PollFlags, Timespec, poll};
use rustix::fs::{FlockOperation, Mode, OFlags, flock, open};
use rustix::io::Errno;
use rustix::termios::{
    ControlModes, OptionalActions, QueueSelector, SpecialCodeIndex, Termios, ioctl_tiocexcl,
    ioctl_tiocnxcl, tcflush, tcgetattr, tcsetattr,
};

/// Largest relative difference between the baud asked for and the one the device reports
/// after setting it: a UART receiver tolerates about 2 % of clock mismatch, so a driver that
/// rounds further (or falls back to another rate) is refused.
pub const BAUD_TOLERANCE: f64 = 0.02;
/// Longest wait for the device to take bytes (a tty without flow control always drains at its
/// baud; only a stuck device or an unread pseudo-terminal fills up). Past it the rest of the
/// write is dropped and counted, as a UDP datagram the kernel drops.
pub const WRITE_TIMEOUT: Duration = Duration::from_millis(500);

/// Why a serial device could not be opened as a MAVLink link.
#[derive(Debug, thiserror::Error)]
pub enum SerialError {
    /// No such file.
    #[error("serial device {device}: no such device")]
    Missing {
        /// The device path.
        device: String,
    },
    /// It opens but is no terminal (a regular file, `/dev/null`, a pipe).
    #[error("serial device {device}: not a terminal (tty), so not a serial port")]
    NotATty {
        /// The device path.
        device: String,
    },
    /// Another program holds the device's lock (a second perch-sitl, pyserial's
    /// `exclusive=True`, MAVProxy) or its exclusive mode.
    #[error("serial device {device}: in use by another program: {source}")]
    InUse {
        /// The device path.
        device: String,
        /// The error.
        source: std::io::Error,
    },
    /// The device refuses the baud rate, or sets another one.
    #[error("serial device {device}: refuses {baud} baud: {detail}")]
    Baud {
        /// The device path.
        device: String,
        /// The baud asked for.
        baud: u32,
        /// What the device said or did.
        detail: String,
    },
    /// Anything else (permission, a directory, an I/O error).
    #[error("serial device {device}: cannot open it: {source}")]
    Open {
        /// The device path.
        device: String,
        /// The error.
        source: std::io::Error,
    },
}

/// True when `got` baud is within [`BAUD_TOLERANCE`] of `asked`.
pub fn baud_matches(asked: u32, got: u32) -> bool {
    let asked = f64::from(asked);
    asked > 0.0 && (f64::from(got) - asked).abs() <= BAUD_TOLERANCE * asked
}

/// An open serial device.
#[derive(Debug)]
pub struct SerialPort {
    file: File,
    device: String,
    /// Bytes the device did not take within [`WRITE_TIMEOUT`], dropped.
    pub dropped_bytes: u64,
}

fn poll_timeout(timeout: Duration) -> Timespec {
    Timespec::try_from(timeout).unwrap_or(Timespec {
        tv_sec: i64::MAX,
        tv_nsec: 0,
    })
}

impl SerialPort {
    /// Opens `device` at `baud` (see the module header for what is set).
    pub fn open(device: &str, baud: u32) -> Result<Self, SerialError> {
        let owned = || device.to_owned();
        let other = |e: Errno| SerialError::Open {
            device: owned(),
            source: e.into(),
        };
        // No controlling terminal; NONBLOCK: an open of a modem line does not wait for carrier,
        // and reads never block (they are polled with a timeout).
        let flags = OFlags::RDWR | OFlags::NOCTTY | OFlags::NONBLOCK | OFlags::CLOEXEC;
        let fd = open(device, flags, Mode::empty()).map_err(|e| match e {
            Errno::NOENT | Errno::NXIO | Errno::NODEV => SerialError::Missing { device: owned() },
            // Another program put it in exclusive mode (TIOCEXCL).
            Errno::BUSY => SerialError::InUse {
                device: owned(),
                source: e.into(),
            },
            e => other(e),
        })?;
        let mut t: Termios = tcgetattr(&fd).map_err(|e| match e {
            Errno::NOTTY | Errno::INVAL => SerialError::NotATty { device: owned() },
            e => other(e),
        })?;
        let in_use = |e: Errno| SerialError::InUse {
            device: owned(),
            source: e.into(),
        };
        // An advisory lock that pyserial (exclusive=True) and a second perch-sitl honour, and
        // the kernel's exclusive mode (later opens by other non-root programs fail with EBUSY):
        // two readers of one tty would each get half of the stream.
        flock(&fd, FlockOperation::NonBlockingLockExclusive).map_err(|e| match e {
            Errno::WOULDBLOCK => in_use(e),
            e => other(e),
        })?;
        t.make_raw();
        t.control_modes |= ControlModes::CLOCAL | ControlModes::CREAD;
        t.control_modes &= !(ControlModes::CSTOPB | ControlModes::CRTSCTS);
        t.special_codes[SpecialCodeIndex::VMIN] = 0;
        t.special_codes[SpecialCodeIndex::VTIME] = 0;
        let refused = |detail: String| SerialError::Baud {
            device: owned(),
            baud,
            detail,
        };
        t.set_speed(baud)
            .map_err(|e| refused(format!("cannot encode it: {e}")))?;
        tcsetattr(&fd, OptionalActions::Now, &t).map_err(|e| match e {
            Errno::INVAL | Errno::RANGE => refused(format!("the driver says {e}")),
            e => other(e),
        })?;
        // Drivers round or fall back silently: read back what was set.
        let set = tcgetattr(&fd).map_err(other)?;
        let (out, inp) = (set.output_speed(), set.input_speed());
        if !baud_matches(baud, out) || !baud_matches(baud, inp) {
            return Err(refused(format!(
                "the driver set {out} baud out, {inp} baud in"
            )));
        }
        // Bytes queued before this open are stale: a live source's frames are timed at
        // arrival, so they must not be judged as if they were arriving now.
        tcflush(&fd, QueueSelector::IFlush).map_err(other)?;
        // Last, so a device refused above is never left exclusive.
        ioctl_tiocexcl(&fd).map_err(other)?;
        Ok(Self {
            file: File::from(fd),
            device: owned(),
            dropped_bytes: 0,
        })
    }

    /// The device path.
    pub fn device(&self) -> &str {
        &self.device
    }

    /// Waits up to `timeout` for `flags` on the device; true when they came.
    fn wait_for(&self, flags: PollFlags, timeout: Duration) -> std::io::Result<bool> {
        let mut fds = [PollFd::new(&self.file, flags)];
        match poll(&mut fds, Some(&poll_timeout(timeout))) {
            Ok(0) | Err(Errno::INTR) => Ok(false),
            Ok(_) => {
                let r = fds[0].revents();
                if r.intersects(PollFlags::ERR | PollFlags::NVAL) && !r.intersects(flags) {
                    return Err(std::io::Error::other(format!(
                        "serial device {}: error on the device ({r:?})",
                        self.device
                    )));
                }
                Ok(true)
            }
            Err(e) => Err(e.into()),
        }
    }

    /// Reads what arrives within `timeout` into `buf`; `Ok(0)` when nothing came. A device
    /// that hung up (end of file: the far end of a pseudo-terminal closed, a modem hang-up) or
    /// went away (`EIO`: a USB adapter unplugged) is an error, as a TCP peer that closed.
    pub fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        if !self.wait_for(PollFlags::IN, timeout)? {
            return Ok(0);
        }
        match self.file.read(buf) {
            Ok(0) if !buf.is_empty() => Err(std::io::Error::new(
                ErrorKind::UnexpectedEof,
                format!("serial device {}: hung up", self.device),
            )),
            Ok(n) => Ok(n),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => Ok(0),
            Err(e) => Err(std::io::Error::new(
                e.kind(),
                format!("serial device {}: {e}", self.device),
            )),
        }
    }

    /// Writes all of `bytes`, waiting up to [`WRITE_TIMEOUT`] for the device to take them;
    /// what it did not take by then is dropped and counted in [`SerialPort::dropped_bytes`].
    /// Returns false when bytes were dropped.
    pub fn send(&mut self, bytes: &[u8]) -> std::io::Result<bool> {
        let deadline = Instant::now() + WRITE_TIMEOUT;
        let mut rest = bytes;
        while !rest.is_empty() {
            let full = match self.file.write(rest) {
                Ok(0) => true,
                Ok(n) => {
                    rest = rest.get(n..).unwrap_or(&[]);
                    false
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => false,
                Err(e) if e.kind() == ErrorKind::WouldBlock => true,
                Err(e) => {
                    return Err(std::io::Error::new(
                        e.kind(),
                        format!("serial device {}: {e}", self.device),
                    ));
                }
            };
            if full {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() || !self.wait_for(PollFlags::OUT, left)? {
                    self.dropped_bytes += rest.len() as u64;
                    return Ok(false);
                }
            }
        }
        Ok(true)
    }
}

impl Drop for SerialPort {
    /// Leaves the device as other programs expect to find it: not exclusive (the kernel keeps
    /// the flag while any other program still holds the device open). The lock goes with the
    /// descriptor.
    fn drop(&mut self) {
        let _ = ioctl_tiocnxcl(&self.file);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_baud_is_taken_within_the_tolerance_only() {
        assert!(baud_matches(57_600, 57_600));
        assert!(baud_matches(921_600, 923_076)); // an FTDI divisor's rounding: 0.16 %
        assert!(!baud_matches(921_600, 9_600)); // a driver's fallback
        assert!(!baud_matches(115_200, 0));
        assert!(!baud_matches(0, 0));
    }

    #[test]
    fn a_missing_device_and_a_non_tty_are_named() {
        let e = SerialPort::open("/dev/perch-no-such-tty", 57_600).unwrap_err();
        assert!(matches!(e, SerialError::Missing { .. }), "{e}");
        assert!(e.to_string().contains("/dev/perch-no-such-tty"), "{e}");
        let e = SerialPort::open("/dev/null", 57_600).unwrap_err();
        assert!(matches!(e, SerialError::NotATty { .. }), "{e}");
        assert!(e.to_string().contains("not a terminal"), "{e}");
    }

    /// A pseudo-terminal pair as the cable: the slave opened as the link, the master as the
    /// autopilot's end.
    #[test]
    fn bytes_cross_a_pty_raw_and_a_second_reader_is_refused() {
        use rustix::pty::{OpenptFlags, grantpt, openpt, ptsname, unlockpt};
        let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY).unwrap();
        grantpt(&master).unwrap();
        unlockpt(&master).unwrap();
        let slave = ptsname(&master, Vec::new()).unwrap();
        let slave = slave.to_str().unwrap();
        let mut port = SerialPort::open(slave, 57_600).unwrap();
        let mut master = File::from(master);
        let mut buf = [0u8; 64];
        assert_eq!(port.recv(&mut buf, Duration::from_millis(5)).unwrap(), 0);
        // Raw: CR, LF, ^C and ^D arrive as bytes, nothing is echoed back.
        let bytes = [0xFD, b'\r', b'\n', 0x03, 0x04, 0x00, 0xFE];
        master.write_all(&bytes).unwrap();
        let mut got = Vec::new();
        let start = Instant::now();
        while got.len() < bytes.len() && start.elapsed() < Duration::from_secs(2) {
            let n = port.recv(&mut buf, Duration::from_millis(20)).unwrap();
            got.extend_from_slice(&buf[..n]);
        }
        assert_eq!(got, bytes);
        assert!(port.send(&bytes).unwrap());
        let mut back = [0u8; 7];
        master.read_exact(&mut back).unwrap();
        assert_eq!(back, bytes, "the output was processed (OPOST) or padded");
        let t = tcgetattr(&port.file).unwrap();
        assert_eq!((t.output_speed(), t.input_speed()), (57_600, 57_600));
        let again = SerialPort::open(slave, 57_600).unwrap_err();
        assert!(matches!(again, SerialError::InUse { .. }), "{again}");
        assert!(again.to_string().contains(slave), "{again}");
    }
}
