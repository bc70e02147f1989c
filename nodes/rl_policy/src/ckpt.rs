//! The byte format of a training checkpoint's state (`state.bin`): little-endian integers,
//! floats by their bits (NaN and −0 survive, so a resumed run is the same run), and
//! length-prefixed byte strings. A reader checks every length against what is left, so a
//! truncated or damaged file is an error, never a panic or a huge allocation.

/// Why a checkpoint could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum CkptError {
    #[error("{0}: the checkpoint ends early (truncated?)")]
    Truncated(&'static str),
    #[error("{what}: {got} where the run needs {want}")]
    Mismatch { what: &'static str, got: u64, want: u64 },
    #[error("{0}: value out of range")]
    Invalid(&'static str),
    #[error("not a sononav training checkpoint (magic {0:?})")]
    Magic(Vec<u8>),
    #[error("{} bytes after the end of the checkpoint's state", .0)]
    Trailing(usize),
}

pub const MAGIC: &[u8; 8] = b"SNVDQN02";

#[derive(Default)]
pub struct Writer {
    pub buf: Vec<u8>,
}

impl Writer {
    pub fn new() -> Writer {
        let mut w = Writer::default();
        w.buf.extend_from_slice(MAGIC);
        w
    }
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn usize(&mut self, v: usize) {
        self.u64(v as u64);
    }
    pub fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }
    pub fn bytes(&mut self, b: &[u8]) {
        self.usize(b.len());
        self.buf.extend_from_slice(b);
    }
}

pub struct Reader<'a> {
    data: &'a [u8],
}

impl<'a> Reader<'a> {
    pub fn new(data: &'a [u8]) -> Result<Reader<'a>, CkptError> {
        match data.split_at_checked(MAGIC.len()) {
            Some((m, rest)) if m == MAGIC => Ok(Reader { data: rest }),
            _ => Err(CkptError::Magic(data[..data.len().min(8)].to_vec())),
        }
    }
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], CkptError> {
        let (head, rest) = self.data.split_at_checked(n).ok_or(CkptError::Truncated(what))?;
        self.data = rest;
        Ok(head)
    }
    pub fn u64(&mut self, what: &'static str) -> Result<u64, CkptError> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().expect("8 bytes")))
    }
    pub fn usize(&mut self, what: &'static str) -> Result<usize, CkptError> {
        usize::try_from(self.u64(what)?).map_err(|_| CkptError::Invalid(what))
    }
    /// A count of items of at least `item_bytes` each: refused where the rest of the file
    /// could not hold them.
    pub fn count(&mut self, item_bytes: usize, what: &'static str) -> Result<usize, CkptError> {
        let n = self.usize(what)?;
        if n.checked_mul(item_bytes.max(1)).is_none_or(|b| b > self.data.len()) {
            return Err(CkptError::Truncated(what));
        }
        Ok(n)
    }
    pub fn f64(&mut self, what: &'static str) -> Result<f64, CkptError> {
        Ok(f64::from_bits(self.u64(what)?))
    }
    pub fn bool(&mut self, what: &'static str) -> Result<bool, CkptError> {
        match self.take(1, what)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(CkptError::Invalid(what)),
        }
    }
    pub fn bytes(&mut self, what: &'static str) -> Result<&'a [u8], CkptError> {
        let n = self.usize(what)?;
        self.take(n, what)
    }
    /// Raw bytes of a known length (no length prefix).
    pub fn bytes_of_raw(&mut self, len: usize, what: &'static str) -> Result<&'a [u8], CkptError> {
        self.take(len, what)
    }
    /// Bytes of a known length.
    pub fn bytes_of(&mut self, len: usize, what: &'static str) -> Result<&'a [u8], CkptError> {
        let b = self.bytes(what)?;
        if b.len() != len {
            return Err(CkptError::Mismatch { what, got: b.len() as u64, want: len as u64 });
        }
        Ok(b)
    }
    pub fn expect(&mut self, want: u64, what: &'static str) -> Result<(), CkptError> {
        let got = self.u64(what)?;
        if got != want {
            return Err(CkptError::Mismatch { what, got, want });
        }
        Ok(())
    }
    pub fn finish(self) -> Result<(), CkptError> {
        if self.data.is_empty() { Ok(()) } else { Err(CkptError::Trailing(self.data.len())) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_round_trip_and_every_cut_is_an_error() {
        let mut w = Writer::new();
        w.u64(7);
        w.f64(f64::NAN);
        w.f64(-0.0);
        w.bool(true);
        w.bytes(b"frames");
        let full = w.buf.clone();
        let read = |d: &[u8]| -> Result<(u64, f64, f64, bool, Vec<u8>), CkptError> {
            let mut r = Reader::new(d)?;
            let v = (r.u64("a")?, r.f64("b")?, r.f64("c")?, r.bool("d")?, r.bytes("e")?.to_vec());
            r.finish()?;
            Ok(v)
        };
        let (a, b, c, d, e) = read(&full).unwrap();
        assert_eq!((a, d, e.as_slice()), (7, true, &b"frames"[..]));
        assert!(b.is_nan() && c.to_bits() == (-0.0f64).to_bits());
        for cut in 0..full.len() {
            assert!(read(&full[..cut]).is_err(), "cut at {cut}");
        }
        let mut longer = full.clone();
        longer.push(0);
        assert!(matches!(read(&longer), Err(CkptError::Trailing(1))));
        // A count that the file cannot hold is refused before anything is allocated.
        let mut w = Writer::new();
        w.u64(u64::MAX / 2);
        assert!(Reader::new(&w.buf).unwrap().count(8, "items").is_err());
    }
}
