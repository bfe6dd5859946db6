//! LZF (Marc Lehmann's liblzf format), as used by PCD `binary_compressed`.
//!
//! A stream is a sequence of chunks, each starting with a control byte `c`:
//! - `c < 32`: a literal run, the next `c + 1` bytes are copied;
//! - otherwise a back reference: length `c >> 5` (7 means "7 + next byte"), plus 2, copied
//!   from `((c & 31) << 8) + next byte + 1` bytes back in the output (the copy may overlap).

/// Why an LZF stream cannot be decompressed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LzfError {
    /// The stream ends inside a chunk.
    #[error("LZF stream ends inside a chunk at byte {0}")]
    Truncated(usize),
    /// A back reference points before the start of the output.
    #[error("LZF back reference before the output start at byte {0}")]
    BadReference(usize),
    /// The output would exceed the expected size.
    #[error("LZF output exceeds the expected {0} bytes")]
    TooLong(usize),
    /// The stream ends before the expected size is reached.
    #[error("LZF output is {have} bytes, expected {expected}")]
    TooShort {
        /// Bytes produced.
        have: usize,
        /// Bytes expected.
        expected: usize,
    },
}

/// Decompresses `input`, which must produce exactly `expected_len` bytes.
pub fn decompress(input: &[u8], expected_len: usize) -> Result<Vec<u8>, LzfError> {
    let mut out = Vec::with_capacity(expected_len);
    let mut ip = 0;
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            let run = ctrl + 1;
            let literal = input.get(ip..ip + run).ok_or(LzfError::Truncated(ip))?;
            if out.len() + run > expected_len {
                return Err(LzfError::TooLong(expected_len));
            }
            out.extend_from_slice(literal);
            ip += run;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += *input.get(ip).ok_or(LzfError::Truncated(ip))? as usize;
                ip += 1;
            }
            let low = *input.get(ip).ok_or(LzfError::Truncated(ip))? as usize;
            ip += 1;
            let back = ((ctrl & 31) << 8) + low + 1;
            let start = out
                .len()
                .checked_sub(back)
                .ok_or(LzfError::BadReference(ip))?;
            if out.len() + len + 2 > expected_len {
                return Err(LzfError::TooLong(expected_len));
            }
            if back >= len + 2 {
                out.extend_from_within(start..start + len + 2);
            } else {
                for k in 0..len + 2 {
                    out.push(out[start + k]);
                }
            }
        }
    }
    if out.len() != expected_len {
        return Err(LzfError::TooShort {
            have: out.len(),
            expected: expected_len,
        });
    }
    Ok(out)
}

/// Compresses `input` (greedy, one hash probe per position; any valid LZF decoder reads it).
pub fn compress(input: &[u8]) -> Vec<u8> {
    const MAX_OFF: usize = 1 << 13;
    const MAX_REF: usize = 255 + 7 + 2;
    let mut table = vec![usize::MAX; 1 << 14];
    let mut out = Vec::with_capacity(input.len() + input.len() / 32 + 1);
    let mut literal_start = 0;
    let mut ip = 0;
    while ip + 2 < input.len() {
        let key = u32::from_le_bytes([input[ip], input[ip + 1], input[ip + 2], 0]);
        let slot = (key.wrapping_mul(2654435761) >> 18) as usize;
        let candidate = std::mem::replace(&mut table[slot], ip);
        let is_match = candidate != usize::MAX
            && ip - candidate <= MAX_OFF
            && input[candidate..candidate + 3] == input[ip..ip + 3];
        if !is_match {
            ip += 1;
            continue;
        }
        let max_len = MAX_REF.min(input.len() - ip);
        let len = (3..max_len)
            .find(|&k| input[candidate + k] != input[ip + k])
            .unwrap_or(max_len);
        push_literals(&mut out, &input[literal_start..ip]);
        push_reference(&mut out, ip - candidate - 1, len);
        ip += len;
        literal_start = ip;
    }
    push_literals(&mut out, &input[literal_start..]);
    out
}

fn push_literals(out: &mut Vec<u8>, literals: &[u8]) {
    for run in literals.chunks(32) {
        out.push((run.len() - 1) as u8);
        out.extend_from_slice(run);
    }
}

fn push_reference(out: &mut Vec<u8>, offset: usize, len: usize) {
    let l = len - 2;
    let high = (offset >> 8) as u8;
    if l < 7 {
        out.push(((l as u8) << 5) | high);
    } else {
        out.push((7 << 5) | high);
        out.push((l - 7) as u8);
    }
    out.push((offset & 0xff) as u8);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_made_stream_decodes() {
        // "abc" literal, then a reference of length 6 one byte back... "abcccccc" needs offset 0.
        let stream = [2, b'a', b'b', b'c', (4 << 5), 0];
        assert_eq!(decompress(&stream, 9).unwrap(), b"abcccccccc"[..9].to_vec());
    }

    #[test]
    fn round_trip_of_repetitive_data() {
        let data: Vec<u8> = (0..10_000u32)
            .flat_map(|i| (i % 97).to_le_bytes())
            .collect();
        let packed = compress(&data);
        assert!(packed.len() < data.len() / 2, "{} bytes", packed.len());
        assert_eq!(decompress(&packed, data.len()).unwrap(), data);
    }

    #[test]
    fn bad_streams_are_errors() {
        assert_eq!(decompress(&[5, 1, 2], 6), Err(LzfError::Truncated(1)));
        assert_eq!(decompress(&[1 << 5, 9], 6), Err(LzfError::BadReference(2)));
        assert!(matches!(
            decompress(&[0, 7], 3),
            Err(LzfError::TooShort { .. })
        ));
        assert_eq!(decompress(&[1, 7, 8], 1), Err(LzfError::TooLong(1)));
    }
}
