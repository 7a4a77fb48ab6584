//! The serial bridge: a vehicle's frames over a byte stream (COBS frames
//! ending in 0x00, as on a UART), here a TCP connection such as QEMU's
//! `-serial tcp:HOST:PORT,server=on,wait=off` or a serial-to-TCP adapter.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use super::transport::Error;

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
    pub fn connect(address: &str, timeout: Duration) -> Result<Self, Error> {
        let targets: Vec<SocketAddr> = address
            .to_socket_addrs()
            .map_err(|e| format!("serial link `{address}` is not HOST:PORT: {e}"))?
            .collect();
        if targets.is_empty() {
            return Err(format!("serial link `{address}`: no address to connect to"));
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
                Err(e) if started.elapsed() > timeout => {
                    return Err(format!("serial link {address}: {e}"));
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    }

    /// Sends one COBS frame.
    pub fn send(&mut self, frame: &[u8]) -> Result<(), Error> {
        self.stream
            .write_all(frame)
            .map_err(|e| format!("serial send: {e}"))
    }

    /// The next whole frame received (with its 0x00), copied into `out`.
    pub fn receive(&mut self, out: &mut [u8]) -> Result<Option<usize>, Error> {
        self.fill(None)?;
        Ok(self.take(out))
    }

    /// Waits for bytes, at most `timeout`.
    pub fn wait(&mut self, timeout: Duration) -> Result<(), Error> {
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
    fn fill(&mut self, timeout: Option<Duration>) -> Result<(), Error> {
        let mut chunk = [0u8; 4096];
        match timeout {
            None => self.stream.set_nonblocking(true),
            Some(t) => self
                .stream
                .set_nonblocking(false)
                .and_then(|()| self.stream.set_read_timeout(Some(t))),
        }
        .map_err(|e| format!("serial link: {e}"))?;
        loop {
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err("serial link closed".to_string()),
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
                Err(e) => return Err(format!("serial link: {e}")),
            }
        }
    }
}
