//! An OpenIGTLink client that survives its server: every failure drops the connection, the
//! next call reconnects after an exponential backoff (reset by a good message).

use crate::igtl::{Header, IgtlError, Image, Message, read_message};
use std::net::TcpStream;
use std::time::Duration;

/// Exponential backoff between `min` and `max`.
#[derive(Debug, Clone)]
pub struct Backoff {
    pub min: Duration,
    pub max: Duration,
    next: Duration,
}

impl Backoff {
    pub fn new(min: Duration, max: Duration) -> Backoff {
        Backoff { min, max, next: min }
    }
    /// The wait before the next try; doubles up to `max`.
    pub fn fail(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(self.max);
        d
    }
    pub fn reset(&mut self) {
        self.next = self.min;
    }
}

pub struct Client {
    addr: String,
    stream: Option<TcpStream>,
    pub backoff: Backoff,
    /// Read timeout: a server silent for longer counts as dead.
    pub read_timeout: Duration,
    wait: Option<Duration>,
}

impl Client {
    pub fn new(addr: &str) -> Client {
        Client {
            addr: addr.into(),
            stream: None,
            backoff: Backoff::new(Duration::from_millis(200), Duration::from_secs(5)),
            read_timeout: Duration::from_secs(2),
            wait: None,
        }
    }

    pub fn connected(&self) -> bool {
        self.stream.is_some()
    }

    /// The next IMAGE message (other types are skipped). On any error the connection is
    /// dropped and the error returned; the following call waits out the backoff and reconnects.
    pub fn next_image(&mut self) -> Result<(Header, Image), IgtlError> {
        loop {
            if self.stream.is_none() {
                if let Some(w) = self.wait.take() {
                    std::thread::sleep(w);
                }
                match TcpStream::connect(&self.addr) {
                    Ok(s) => {
                        s.set_read_timeout(Some(self.read_timeout))?;
                        s.set_nodelay(true)?;
                        self.stream = Some(s);
                    }
                    Err(e) => {
                        self.wait = Some(self.backoff.fail());
                        return Err(IgtlError::Io(e));
                    }
                }
            }
            let s = self.stream.as_mut().expect("connected");
            match read_message(s) {
                Ok(Message::Image(h, img)) => {
                    self.backoff.reset();
                    return Ok((h, img));
                }
                Ok(Message::Other(..)) => continue,
                // A bad message is skipped; the stream stays in step (the body was read whole).
                Err(e @ (IgtlError::Crc { .. } | IgtlError::Malformed { .. })) => return Err(e),
                Err(e) => {
                    self.stream = None;
                    self.wait = Some(self.backoff.fail());
                    return Err(e);
                }
            }
        }
    }
}
