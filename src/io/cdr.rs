//! A bounds-checked reader of CDR (XCDR1), the encoding of ROS 2 messages: every decoder of a
//! ROS 2 message here (PointCloud2, Odometry, LaserScan, MultiEchoLaserScan, JointState) reads
//! through it.
//!
//! A message is a 4-byte encapsulation header (`00 01` little endian, `00 00` big endian,
//! options) and the body. Each primitive is aligned to its size, counted from the first byte of
//! the body; strings are a u32 length (including the NUL) and the bytes; sequences a u32 count
//! and the elements. Every length is checked against the bytes left before anything is
//! allocated, so a hostile count cannot make the reader allocate more than the message's size.

/// Why a CDR message could not be read.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CdrError {
    /// The message ends before `what` (at byte `offset` of the message).
    #[error("truncated at byte {offset}, reading `{what}`")]
    Truncated {
        /// The field being read.
        what: &'static str,
        /// Its byte offset in the message, the header included.
        offset: usize,
    },
    /// The encapsulation is none of the two plain CDR ones.
    #[error("unsupported CDR encapsulation {0:#06x} (expected 0x0000 or 0x0001)")]
    Encapsulation(u16),
    /// A string without its NUL, or not UTF-8.
    #[error("`{0}` is not a NUL-terminated UTF-8 string")]
    BadString(&'static str),
}

/// A cursor over the body of a CDR message.
pub struct CdrReader<'a> {
    body: &'a [u8],
    pos: usize,
    little_endian: bool,
}

impl<'a> CdrReader<'a> {
    /// A reader of `message` after its encapsulation header.
    pub fn new(message: &'a [u8]) -> Result<Self, CdrError> {
        let header = message.get(..4).ok_or(CdrError::Truncated {
            what: "encapsulation header",
            offset: 0,
        })?;
        let little_endian = match u16::from_be_bytes([header[0], header[1]]) {
            0x0001 => true,
            0x0000 => false,
            other => return Err(CdrError::Encapsulation(other)),
        };
        Ok(Self {
            body: &message[4..],
            pos: 0,
            little_endian,
        })
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.body.len());
        let end = end.ok_or(CdrError::Truncated {
            what,
            offset: self.pos + 4,
        })?;
        let out = &self.body[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    /// Skips the padding up to a multiple of `n`.
    pub fn align(&mut self, n: usize, what: &'static str) -> Result<(), CdrError> {
        let pad = (n - self.pos % n) % n;
        self.take(pad, what).map(|_| ())
    }

    /// `N` aligned bytes in little-endian order.
    fn aligned<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], CdrError> {
        self.align(N, what)?;
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, what)?);
        if !self.little_endian {
            out.reverse();
        }
        Ok(out)
    }

    /// A `uint8`, `bool` or `char`.
    pub fn u8(&mut self, what: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(1, what)?[0])
    }

    /// A `uint32`.
    pub fn u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        self.aligned::<4>(what).map(u32::from_le_bytes)
    }

    /// An `int32`.
    pub fn i32(&mut self, what: &'static str) -> Result<i32, CdrError> {
        self.aligned::<4>(what).map(i32::from_le_bytes)
    }

    /// A `float32` (any value, NaN included: the caller judges).
    pub fn f32(&mut self, what: &'static str) -> Result<f32, CdrError> {
        self.aligned::<4>(what).map(f32::from_le_bytes)
    }

    /// A `float64` (any value, NaN included: the caller judges).
    pub fn f64(&mut self, what: &'static str) -> Result<f64, CdrError> {
        self.aligned::<8>(what).map(f64::from_le_bytes)
    }

    /// A `string`.
    pub fn string(&mut self, what: &'static str) -> Result<String, CdrError> {
        let len = self.u32(what)? as usize;
        match self.take(len, what)?.split_last() {
            Some((0, text)) => std::str::from_utf8(text)
                .map(str::to_owned)
                .map_err(|_| CdrError::BadString(what)),
            // Some writers omit the NUL of an empty string (length 0).
            None => Ok(String::new()),
            Some(_) => Err(CdrError::BadString(what)),
        }
    }

    /// A sequence's length, bounded by the bytes left (each element takes at least
    /// `min_size` bytes).
    pub fn count(&mut self, min_size: usize, what: &'static str) -> Result<usize, CdrError> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(min_size) > self.body.len() - self.pos {
            return Err(CdrError::Truncated {
                what,
                offset: self.pos + 4,
            });
        }
        Ok(n)
    }

    /// A `float32[]`.
    pub fn f32_sequence(&mut self, what: &'static str) -> Result<Vec<f32>, CdrError> {
        let n = self.count(4, what)?;
        (0..n).map(|_| self.f32(what)).collect()
    }

    /// A `float64[]`.
    pub fn f64_sequence(&mut self, what: &'static str) -> Result<Vec<f64>, CdrError> {
        let n = self.count(8, what)?;
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// A ROS 2 `builtin_interfaces/Time` (`int32 sec`, `uint32 nanosec`) in seconds.
    pub fn time_secs(&mut self, what: &'static str) -> Result<f64, CdrError> {
        let sec = self.i32(what)?;
        let nanosec = self.u32(what)?;
        Ok(f64::from(sec) + f64::from(nanosec) * 1e-9)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_byte_orders_read_the_same_values_with_alignment() {
        // u8 1, pad to 4, u32 7, f64 0.5 (aligned to 8 from the body's start).
        let mut le = vec![0, 1, 0, 0, 1, 0, 0, 0];
        le.extend(7u32.to_le_bytes());
        le.extend(0.5f64.to_le_bytes());
        let mut be = vec![0, 0, 0, 0, 1, 0, 0, 0];
        be.extend(7u32.to_be_bytes());
        be.extend(0.5f64.to_be_bytes());
        for bytes in [le, be] {
            let mut r = CdrReader::new(&bytes).unwrap();
            assert_eq!(r.u8("a").unwrap(), 1);
            assert_eq!(r.u32("b").unwrap(), 7);
            assert_eq!(r.f64("c").unwrap(), 0.5);
            assert!(matches!(r.u8("d"), Err(CdrError::Truncated { .. })));
        }
    }

    #[test]
    fn a_huge_count_is_refused_before_allocating() {
        let mut bytes = vec![0, 1, 0, 0];
        bytes.extend(u32::MAX.to_le_bytes());
        let mut r = CdrReader::new(&bytes).unwrap();
        assert!(matches!(
            r.f32_sequence("ranges"),
            Err(CdrError::Truncated { what: "ranges", .. })
        ));
        assert_eq!(
            CdrReader::new(&[0, 7, 0, 0]).err(),
            Some(CdrError::Encapsulation(7))
        );
    }
}
