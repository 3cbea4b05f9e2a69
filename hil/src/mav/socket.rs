//! An open MAVLink link: UDP in or out, TCP in or out (`std::net`), or a serial device
//! ([`super::serial`]), as [`super::url::LinkUrl`] names it. Bytes in and out, with a read
//! timeout so a caller's loop can check for a termination request; nothing here parses MAVLink
//! or decides anything.
//!
//! `udpin` answers the last address it heard from (as rust-mavlink and MAVProxy do); until it
//! has heard anyone, what it is asked to send is dropped and counted. `tcpin` accepts one client
//! at a time and takes the next one when it hangs up. A serial link is a byte stream, as TCP,
//! with its peer always there: what the device does not take within its write timeout is
//! dropped and counted.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::time::Duration;

use super::serial::{SerialError, SerialPort};
use super::url::LinkUrl;

/// Largest datagram read at once (bytes): UDP's maximum payload.
pub const MAX_DATAGRAM_BYTES: usize = 65_507;

/// Why a link could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The address is taken by another program.
    #[error("{url}: address in use (another program is bound to it): {source}")]
    InUse {
        /// The link.
        url: String,
        /// The error.
        source: std::io::Error,
    },
    /// Anything else (no such address, refused, permission).
    #[error("{url}: cannot open the link: {source}")]
    Other {
        /// The link.
        url: String,
        /// The error.
        source: std::io::Error,
    },
    /// A serial device that cannot be used (missing, not a tty, in use, baud refused).
    #[error("{url}: {source}")]
    Serial {
        /// The link.
        url: String,
        /// The error.
        source: SerialError,
    },
}

#[derive(Debug)]
enum Kind {
    Udp {
        socket: UdpSocket,
        peer: Option<SocketAddr>,
        fixed_peer: bool,
    },
    TcpIn {
        listener: TcpListener,
        stream: Option<TcpStream>,
    },
    TcpOut {
        stream: TcpStream,
    },
    Serial(SerialPort),
}

/// One open link.
#[derive(Debug)]
pub struct MavSocket {
    kind: Kind,
    url: String,
    /// Sends dropped because no peer was known yet (`udpin`, `tcpin` before a client), or
    /// because a serial device did not take them within its write timeout.
    pub dropped_sends: u64,
}

fn open_err(url: &LinkUrl) -> impl Fn(std::io::Error) -> OpenError + '_ {
    move |source| {
        let url = url.describe();
        if source.kind() == ErrorKind::AddrInUse {
            OpenError::InUse { url, source }
        } else {
            OpenError::Other { url, source }
        }
    }
}

impl MavSocket {
    /// Opens the link: binds (`udpin`, `tcpin`: a port in use is [`OpenError::InUse`]), or
    /// binds an ephemeral port and aims at the peer (`udpout`), or connects (`tcpout`), or
    /// opens the serial device raw at its baud (`serial`: [`OpenError::Serial`] names the
    /// device and the problem).
    pub fn open(url: &LinkUrl) -> Result<Self, OpenError> {
        let err = open_err(url);
        let kind = match url {
            LinkUrl::UdpIn(addr) => Kind::Udp {
                socket: UdpSocket::bind(addr).map_err(&err)?,
                peer: None,
                fixed_peer: false,
            },
            LinkUrl::UdpOut(addr) => {
                // An ephemeral port, on loopback for a loopback peer.
                let local: SocketAddr = match addr {
                    SocketAddr::V4(a) if a.ip().is_loopback() => ([127, 0, 0, 1], 0).into(),
                    SocketAddr::V4(_) => ([0, 0, 0, 0], 0).into(),
                    SocketAddr::V6(_) => (std::net::Ipv6Addr::UNSPECIFIED, 0).into(),
                };
                Kind::Udp {
                    socket: UdpSocket::bind(local).map_err(&err)?,
                    peer: Some(*addr),
                    fixed_peer: true,
                }
            }
            LinkUrl::TcpIn(addr) => {
                let listener = TcpListener::bind(addr).map_err(&err)?;
                listener.set_nonblocking(true).map_err(&err)?;
                Kind::TcpIn {
                    listener,
                    stream: None,
                }
            }
            LinkUrl::TcpOut(addr) => {
                let stream =
                    TcpStream::connect_timeout(addr, Duration::from_secs(5)).map_err(&err)?;
                let _ = stream.set_nodelay(true);
                Kind::TcpOut { stream }
            }
            LinkUrl::Serial { device, baud } => {
                Kind::Serial(SerialPort::open(device, *baud).map_err(|source| {
                    OpenError::Serial {
                        url: url.describe(),
                        source,
                    }
                })?)
            }
        };
        Ok(Self {
            kind,
            url: url.describe(),
            dropped_sends: 0,
        })
    }

    /// The connection string this link was opened with.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The local address (what a peer sends to); `None` for a serial device.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.kind {
            Kind::Udp { socket, .. } => socket.local_addr().ok(),
            Kind::TcpIn { listener, .. } => listener.local_addr().ok(),
            Kind::TcpOut { stream } => stream.local_addr().ok(),
            Kind::Serial(_) => None,
        }
    }

    /// Where this end of the link is, for a log line: the local address or the device.
    pub fn local_name(&self) -> String {
        match &self.kind {
            Kind::Serial(port) => port.device().to_owned(),
            _ => self
                .local_addr()
                .map_or_else(|| "?".to_owned(), |a| a.to_string()),
        }
    }

    /// True for UDP (each read is one whole datagram), false for a stream (TCP, serial).
    pub fn is_datagram(&self) -> bool {
        matches!(self.kind, Kind::Udp { .. })
    }

    /// True once there is someone to send to.
    pub fn has_peer(&self) -> bool {
        match &self.kind {
            Kind::Udp { peer, .. } => peer.is_some(),
            Kind::TcpIn { stream, .. } => stream.is_some(),
            Kind::TcpOut { .. } | Kind::Serial(_) => true,
        }
    }

    /// Reads what arrives within `timeout` into `buf` (a datagram, or what a stream has);
    /// `Ok(0)` when nothing came.
    pub fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        let timeout = timeout.max(Duration::from_micros(1));
        let quiet = |e: &std::io::Error| {
            matches!(
                e.kind(),
                ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
            )
        };
        match &mut self.kind {
            Kind::Udp {
                socket,
                peer,
                fixed_peer,
            } => {
                socket.set_read_timeout(Some(timeout))?;
                match socket.recv_from(buf) {
                    Ok((n, from)) => {
                        if !*fixed_peer {
                            *peer = Some(from);
                        }
                        Ok(n)
                    }
                    // A port nobody listens on yet (udpout before the peer is up).
                    Err(e) if quiet(&e) || e.kind() == ErrorKind::ConnectionRefused => Ok(0),
                    Err(e) => Err(e),
                }
            }
            Kind::TcpIn { listener, stream } => {
                if stream.is_none() {
                    match listener.accept() {
                        Ok((s, _)) => {
                            let _ = s.set_nodelay(true);
                            s.set_nonblocking(false)?;
                            *stream = Some(s);
                        }
                        Err(e) if quiet(&e) => {
                            std::thread::sleep(timeout.min(Duration::from_millis(20)));
                            return Ok(0);
                        }
                        Err(e) => return Err(e),
                    }
                }
                let Some(s) = stream.as_mut() else {
                    return Ok(0);
                };
                s.set_read_timeout(Some(timeout))?;
                match s.read(buf) {
                    // The client hung up: wait for the next one.
                    Ok(0) => {
                        *stream = None;
                        Ok(0)
                    }
                    Ok(n) => Ok(n),
                    Err(e) if quiet(&e) => Ok(0),
                    Err(_) => {
                        *stream = None;
                        Ok(0)
                    }
                }
            }
            Kind::TcpOut { stream } => {
                stream.set_read_timeout(Some(timeout))?;
                match stream.read(buf) {
                    Ok(0) => Err(std::io::Error::new(
                        ErrorKind::UnexpectedEof,
                        "the TCP peer closed the link",
                    )),
                    Ok(n) => Ok(n),
                    Err(e) if quiet(&e) => Ok(0),
                    Err(e) => Err(e),
                }
            }
            Kind::Serial(port) => port.recv(buf, timeout),
        }
    }

    /// Sends one datagram (or writes the bytes to the stream). Without a peer yet the bytes
    /// are dropped and counted in [`MavSocket::dropped_sends`]; a peer that is not listening
    /// (UDP) is not an error.
    pub fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        match &mut self.kind {
            Kind::Udp { socket, peer, .. } => match peer {
                Some(p) => match socket.send_to(bytes, *p) {
                    Ok(_) => Ok(()),
                    Err(e) if e.kind() == ErrorKind::ConnectionRefused => Ok(()),
                    Err(e) => Err(e),
                },
                None => {
                    self.dropped_sends += 1;
                    Ok(())
                }
            },
            Kind::TcpIn { stream, .. } => match stream {
                Some(s) => {
                    if s.write_all(bytes).is_err() {
                        *stream = None;
                        self.dropped_sends += 1;
                    }
                    Ok(())
                }
                None => {
                    self.dropped_sends += 1;
                    Ok(())
                }
            },
            Kind::TcpOut { stream } => stream.write_all(bytes),
            Kind::Serial(port) => {
                if !port.send(bytes)? {
                    self.dropped_sends += 1;
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_port_in_use_is_named_and_udp_round_trips_on_loopback() {
        let first = MavSocket::open(&LinkUrl::parse("udpin:127.0.0.1:0").unwrap()).unwrap();
        let addr = first.local_addr().unwrap();
        let again = MavSocket::open(&LinkUrl::UdpIn(addr)).unwrap_err();
        assert!(matches!(again, OpenError::InUse { .. }), "{again}");
        let mut server = first;
        let mut client = MavSocket::open(&LinkUrl::UdpOut(addr)).unwrap();
        assert!(!server.has_peer());
        server.send(b"x").unwrap();
        assert_eq!(server.dropped_sends, 1);
        client.send(b"ping").unwrap();
        let mut buf = [0u8; 64];
        let n = server.recv(&mut buf, Duration::from_secs(2)).unwrap();
        assert_eq!(&buf[..n], b"ping");
        server.send(b"pong").unwrap();
        let n = client.recv(&mut buf, Duration::from_secs(2)).unwrap();
        assert_eq!(&buf[..n], b"pong");
        // nothing more: a timeout is Ok(0), not an error
        assert_eq!(client.recv(&mut buf, Duration::from_millis(5)).unwrap(), 0);
        let serial = MavSocket::open(&LinkUrl::parse("serial:/dev/null:57600").unwrap());
        assert!(
            matches!(
                serial,
                Err(OpenError::Serial {
                    source: SerialError::NotATty { .. },
                    ..
                })
            ),
            "{serial:?}"
        );
    }
}
