//! MAVLink connection strings, as PX4, MAVProxy, pymavlink and the `mavlink` crate write them:
//! `udpin:HOST:PORT` (listen; reply to the latest sender), `udpout:HOST:PORT` (send to),
//! `tcpin:HOST:PORT` (accept one client), `tcpout:HOST:PORT` (connect to a server).

use crate::error::EndpointError;
use std::fmt;
use std::net::{SocketAddr, ToSocketAddrs};
use std::str::FromStr;

/// Transport and direction of a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    /// Bind the address, learn the peer from what arrives.
    UdpIn,
    /// Send to the address from an ephemeral port.
    UdpOut,
    /// Listen on the address, accept one client.
    TcpIn,
    /// Connect to the address.
    TcpOut,
}

impl Scheme {
    /// The prefix as written in a connection string.
    pub fn prefix(self) -> &'static str {
        match self {
            Scheme::UdpIn => "udpin",
            Scheme::UdpOut => "udpout",
            Scheme::TcpIn => "tcpin",
            Scheme::TcpOut => "tcpout",
        }
    }
}

/// A parsed, resolved connection string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    /// Transport and direction.
    pub scheme: Scheme,
    /// The address (resolved; the first IPv4 address when a name resolves to several).
    pub addr: SocketAddr,
    /// The string as given, for messages.
    pub url: String,
}

impl Endpoint {
    /// Parses `scheme:HOST:PORT`. `HOST` may be a name (`localhost`) or an IPv4/IPv6 literal
    /// (`[::1]`); port 0 asks the OS for a free port (for `udpin`/`tcpin`).
    pub fn parse(url: &str) -> Result<Self, EndpointError> {
        let invalid = |reason: &str| EndpointError::Invalid {
            url: url.to_string(),
            reason: reason.to_string(),
        };
        let (prefix, address) = url.split_once(':').ok_or_else(|| {
            invalid("expected `udpin:`, `udpout:`, `tcpin:` or `tcpout:` then HOST:PORT")
        })?;
        let scheme = match prefix {
            "udpin" => Scheme::UdpIn,
            "udpout" => Scheme::UdpOut,
            // pymavlink reads `udp:` as listening, MAVSDK's `udp://` listens too, and older
            // tools send: no reading is safe, so the user says which.
            "udp" => {
                return Err(invalid(
                    "`udp:` is ambiguous (pymavlink listens, other tools send): write `udpin:` \
                     to listen on HOST:PORT or `udpout:` to send to it",
                ));
            }
            "tcpin" => Scheme::TcpIn,
            "tcpout" | "tcp" => Scheme::TcpOut,
            _ => {
                return Err(invalid(
                    "unknown scheme; expected udpin, udpout, tcpin or tcpout",
                ));
            }
        };
        if !address.contains(':') {
            return Err(invalid("missing `:PORT`"));
        }
        let mut addrs = address
            .to_socket_addrs()
            .map_err(|source| EndpointError::Resolve {
                url: url.to_string(),
                address: address.to_string(),
                source,
            })?;
        let all: Vec<SocketAddr> = addrs.by_ref().collect();
        let addr = all
            .iter()
            .find(|a| a.is_ipv4())
            .or_else(|| all.first())
            .copied()
            .ok_or_else(|| invalid("the host resolves to no address"))?;
        if matches!(scheme, Scheme::UdpOut | Scheme::TcpOut) && addr.port() == 0 {
            return Err(invalid("port 0 is only meaningful for udpin/tcpin"));
        }
        Ok(Self {
            scheme,
            addr,
            url: url.to_string(),
        })
    }
}

impl FromStr for Endpoint {
    type Err = EndpointError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.scheme.prefix(), self.addr)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_four_schemes_and_names() {
        let e = Endpoint::parse("udpin:127.0.0.1:4560").unwrap();
        assert_eq!(e.scheme, Scheme::UdpIn);
        assert_eq!(e.addr, "127.0.0.1:4560".parse().unwrap());
        assert_eq!(
            Endpoint::parse("udpout:localhost:14550")
                .unwrap()
                .addr
                .port(),
            14550
        );
        assert_eq!(
            Endpoint::parse("tcpin:0.0.0.0:0").unwrap().scheme,
            Scheme::TcpIn
        );
        assert_eq!(
            Endpoint::parse("tcpout:127.0.0.1:4560").unwrap().scheme,
            Scheme::TcpOut
        );
        assert_eq!(
            Endpoint::parse("udpin:127.0.0.1:0").unwrap().to_string(),
            "udpin:127.0.0.1:0"
        );
    }

    #[test]
    fn refuses_bad_strings_with_a_reason() {
        for bad in [
            "127.0.0.1:4560",
            "serial:/dev/ttyS0:57600",
            "udpin:127.0.0.1",
            "udpout:127.0.0.1:0",
        ] {
            let err = Endpoint::parse(bad).unwrap_err().to_string();
            assert!(err.contains(bad), "{err}");
        }
    }

    #[test]
    fn ambiguous_udp_is_refused_with_both_spellings_named() {
        let err = Endpoint::parse("udp:127.0.0.1:14550")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("udp:127.0.0.1:14550")
                && err.contains("udpin:")
                && err.contains("udpout:"),
            "{err}"
        );
    }
}
