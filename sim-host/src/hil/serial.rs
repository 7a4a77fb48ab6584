//! The serial bridge: a vehicle's frames over a byte stream (COBS frames
//! ending in 0x00, as on a UART), here a TCP connection such as QEMU's
//! `-serial tcp:HOST:PORT,server=on,wait=off` or a serial-to-TCP adapter.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use super::HilError;

/// One vehicle's byte stream.
pub struct SerialLink {
    stream: TcpStream,
    pending: Vec<u8>,
}

impl SerialLink {
    /// Connects to `address` (`HOST:PORT`), retrying until `timeout` while
    /// nothing listens there yet (an emulator may still be starting). An
    /// address that is not `HOST:PORT`, or whose host does not resolve, is
    /// refused at once.
    pub fn connect(address: &str, timeout: Duration) -> Result<Self, HilError> {
        let targets: Vec<SocketAddr> = address
            .to_socket_addrs()
            .map_err(|source| HilError::SerialAddress {
                address: address.to_string(),
                source,
            })?
            .collect();
        if targets.is_empty() {
            return Err(HilError::NoAddress {
                address: address.to_string(),
            });
        }
        let started = Instant::now();
        loop {
            match TcpStream::connect(&targets[..]) {
                Ok(stream) => {
                    let _ = stream.set_nodelay(true);
                    return Ok(Self {
                        stream,
                        pending: Vec::new(),
                    });
                }
                Err(source) if started.elapsed() > timeout => {
                    return Err(HilError::Connect {
                        address: address.to_string(),
                        source,
                    });
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    }

    /// Sends one COBS frame.
    pub fn send(&mut self, frame: &[u8]) -> Result<(), HilError> {
        self.stream
            .write_all(frame)
            .map_err(|source| HilError::Serial {
                what: "send",
                source,
            })
    }

    /// The next whole frame received (with its 0x00), copied into `out`.
    pub fn receive(&mut self, out: &mut [u8]) -> Result<Option<usize>, HilError> {
        self.fill(None)?;
        Ok(self.take(out))
    }

    /// Waits for bytes, at most `timeout`.
    pub fn wait(&mut self, timeout: Duration) -> Result<(), HilError> {
        if self.pending.contains(&0) {
            return Ok(());
        }
        self.fill(Some(timeout.max(Duration::from_micros(100))))
    }

    fn take(&mut self, out: &mut [u8]) -> Option<usize> {
        let end = self.pending.iter().position(|b| *b == 0)? + 1;
        let frame: Vec<u8> = self.pending.drain(..end).collect();
        let n = frame.len().min(out.len());
        out[..n].copy_from_slice(&frame[..n]);
        Some(n)
    }

    /// Reads what is there (`None`: without waiting), or waits up to the
    /// timeout for the first bytes.
    fn fill(&mut self, timeout: Option<Duration>) -> Result<(), HilError> {
        let mut chunk = [0u8; 4096];
        match timeout {
            None => self.stream.set_nonblocking(true),
            Some(t) => self
                .stream
                .set_nonblocking(false)
                .and_then(|()| self.stream.set_read_timeout(Some(t))),
        }
        .map_err(|source| HilError::Serial {
            what: "link",
            source,
        })?;
        loop {
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err(HilError::SerialClosed),
                Ok(n) => {
                    self.pending.extend_from_slice(&chunk[..n]);
                    if timeout.is_some() {
                        return Ok(());
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) =>
                {
                    return Ok(());
                }
                Err(source) => {
                    return Err(HilError::Serial {
                        what: "link",
                        source,
                    });
                }
            }
        }
    }
}
