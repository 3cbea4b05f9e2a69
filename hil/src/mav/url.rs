//! MAVLink connection strings, in rust-mavlink's grammar (`mavlink::connect`):
//! `udpin:ADDR:PORT`, `udpout:ADDR:PORT`, `tcpin:ADDR:PORT`, `tcpout:ADDR:PORT` and
//! `serial:DEV:BAUD`, parsed; opening them is [`super::socket`] (`std::net`) and
//! [`super::serial`] (a tty through rustix's termios).
//!
//! Why not rust-mavlink's own connection code: it is compiled only with the crate's `std`
//! feature, and the workspace builds mavlink with `embedded` (the firmware is `no_std`); the two
//! features do not compile together and cargo unifies features across the workspace. The
//! grammar here is the crate's, so a string that works with `mavlink::connect`, MAVProxy or
//! pymavlink's `udpin:`/`udpout:` works here too.
//!
//! This module never opens, sends or receives anything.

use std::net::{SocketAddr, ToSocketAddrs};

/// A parsed connection string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkUrl {
    /// Listen for datagrams on this address; answer the last sender.
    UdpIn(SocketAddr),
    /// Send datagrams to this address (and read the answers).
    UdpOut(SocketAddr),
    /// Listen for one TCP client on this address.
    TcpIn(SocketAddr),
    /// Connect to a TCP server at this address.
    TcpOut(SocketAddr),
    /// A serial device at a baud rate (8N1, raw, no flow control).
    Serial {
        /// Device path.
        device: String,
        /// Baud rate.
        baud: u32,
    },
}

/// A connection string that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UrlError {
    /// No `KIND:` prefix, or an unknown one.
    #[error(
        "{0:?}: not a MAVLink connection string (udpin:ADDR:PORT, udpout:ADDR:PORT, tcpin:ADDR:PORT, tcpout:ADDR:PORT, serial:DEV:BAUD)"
    )]
    Kind(String),
    /// The address part is not `ADDR:PORT` or does not resolve.
    #[error("{url:?}: {detail}")]
    Address {
        /// The whole string.
        url: String,
        /// Why.
        detail: String,
    },
}

impl LinkUrl {
    /// Parses a connection string (rust-mavlink's grammar).
    pub fn parse(url: &str) -> Result<Self, UrlError> {
        let (kind, rest) = url
            .split_once(':')
            .ok_or_else(|| UrlError::Kind(url.to_owned()))?;
        if kind == "serial" {
            let (device, baud) = rest.rsplit_once(':').ok_or_else(|| UrlError::Address {
                url: url.to_owned(),
                detail: "expected serial:DEV:BAUD".into(),
            })?;
            let baud: u32 = baud.parse().map_err(|_| UrlError::Address {
                url: url.to_owned(),
                detail: format!("baud rate {baud:?} is not a number"),
            })?;
            if device.is_empty() || baud == 0 {
                return Err(UrlError::Address {
                    url: url.to_owned(),
                    detail: "expected serial:DEV:BAUD with a device and a positive baud rate"
                        .into(),
                });
            }
            return Ok(Self::Serial {
                device: device.to_owned(),
                baud,
            });
        }
        let make: fn(SocketAddr) -> Self = match kind {
            "udpin" => Self::UdpIn,
            "udpout" => Self::UdpOut,
            "tcpin" => Self::TcpIn,
            "tcpout" => Self::TcpOut,
            _ => return Err(UrlError::Kind(url.to_owned())),
        };
        Ok(make(resolve(url, rest)?))
    }

    /// The string again (what logs and errors name).
    pub fn describe(&self) -> String {
        match self {
            Self::UdpIn(a) => format!("udpin:{a}"),
            Self::UdpOut(a) => format!("udpout:{a}"),
            Self::TcpIn(a) => format!("tcpin:{a}"),
            Self::TcpOut(a) => format!("tcpout:{a}"),
            Self::Serial { device, baud } => format!("serial:{device}:{baud}"),
        }
    }
}

/// `ADDR:PORT` (a literal address or a host name) to its first socket address.
fn resolve(url: &str, addr: &str) -> Result<SocketAddr, UrlError> {
    let bad = |detail: String| UrlError::Address {
        url: url.to_owned(),
        detail,
    };
    let (host, port) = addr
        .rsplit_once(':')
        .ok_or_else(|| bad("expected ADDR:PORT".into()))?;
    let port: u16 = port
        .parse()
        .map_err(|_| bad(format!("port {port:?} is not a number from 0 to 65535")))?;
    if host.is_empty() {
        return Err(bad("expected ADDR:PORT (the address is empty)".into()));
    }
    let host = host.trim_start_matches('[').trim_end_matches(']');
    (host, port)
        .to_socket_addrs()
        .map_err(|e| bad(format!("address {host:?} does not resolve: {e}")))?
        .next()
        .ok_or_else(|| bad(format!("address {host:?} does not resolve")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grammar_of_rust_mavlink_parses_and_bad_strings_are_named() {
        let a: SocketAddr = "127.0.0.1:14550".parse().unwrap();
        assert_eq!(
            LinkUrl::parse("udpin:127.0.0.1:14550"),
            Ok(LinkUrl::UdpIn(a))
        );
        assert_eq!(
            LinkUrl::parse("udpout:127.0.0.1:14550"),
            Ok(LinkUrl::UdpOut(a))
        );
        assert_eq!(
            LinkUrl::parse("tcpin:127.0.0.1:14550"),
            Ok(LinkUrl::TcpIn(a))
        );
        assert_eq!(
            LinkUrl::parse("tcpout:127.0.0.1:14550"),
            Ok(LinkUrl::TcpOut(a))
        );
        assert_eq!(
            LinkUrl::parse("serial:/dev/ttyUSB0:57600"),
            Ok(LinkUrl::Serial {
                device: "/dev/ttyUSB0".into(),
                baud: 57600
            })
        );
        assert_eq!(
            LinkUrl::parse("udpin:127.0.0.1:14550").unwrap().describe(),
            "udpin:127.0.0.1:14550"
        );
        for bad in [
            "",
            "udp:127.0.0.1:1",
            "127.0.0.1:14550",
            "udpin:127.0.0.1",
            "udpin:127.0.0.1:99999",
            "udpin::14550",
            "udpin:127.0.0.1:port",
            "serial:/dev/ttyUSB0",
            "serial:/dev/ttyUSB0:fast",
            "serial::57600",
        ] {
            assert!(LinkUrl::parse(bad).is_err(), "{bad:?} parsed");
        }
        let e = LinkUrl::parse("udp:1.2.3.4:5").unwrap_err().to_string();
        assert!(e.contains("udpin:ADDR:PORT"), "{e}");
    }
}
