//! The attachment rmw_zenoh puts on every message: the publisher's sequence number, the source
//! timestamp (ns since the Unix epoch) and the publisher's 16-byte GID, in zenoh-ext's
//! serialisation (i64 little-endian, i64 little-endian, a varint length 16 and the bytes), as
//! `rmw_zenoh_cpp` (Jazzy) and `hiroz` write it.

/// One message's attachment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's message counter (1 for its first message).
    pub sequence_number: i64,
    /// When it was sent, ns since the Unix epoch.
    pub source_timestamp: i64,
    /// The publisher's id.
    pub source_gid: [u8; 16],
}

/// The encoded length.
pub const LEN: usize = 8 + 8 + 1 + 16;

impl Attachment {
    /// The bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(LEN);
        out.extend_from_slice(&self.sequence_number.to_le_bytes());
        out.extend_from_slice(&self.source_timestamp.to_le_bytes());
        out.push(16);
        out.extend_from_slice(&self.source_gid);
        out
    }

    /// Reads an attachment; `None` unless it has exactly this form.
    pub fn decode(bytes: &[u8]) -> Option<Self> {
        if bytes.len() != LEN || bytes[16] != 16 {
            return None;
        }
        let i64_at = |at: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[at..at + 8]);
            i64::from_le_bytes(b)
        };
        let mut source_gid = [0u8; 16];
        source_gid.copy_from_slice(&bytes[17..]);
        Some(Self {
            sequence_number: i64_at(0),
            source_timestamp: i64_at(8),
            source_gid,
        })
    }
}

/// A publisher's GID: its session id's bytes, its entity id, padded to 16 (unique per session
/// and entity, as rmw_zenoh's are).
pub fn gid(zid: &[u8], entity_id: u32) -> [u8; 16] {
    let mut out = [0u8; 16];
    for (o, b) in out.iter_mut().zip(zid.iter().take(12)) {
        *o = *b;
    }
    out[12..].copy_from_slice(&entity_id.to_le_bytes());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_attachment_round_trips_and_has_zenoh_exts_layout() {
        let a = Attachment {
            sequence_number: 7,
            source_timestamp: 1_700_000_000_123_456_789,
            source_gid: gid(&[1, 2, 3], 9),
        };
        let bytes = a.encode();
        assert_eq!(bytes.len(), LEN);
        assert_eq!(&bytes[..8], &7i64.to_le_bytes());
        assert_eq!(bytes[16], 16);
        assert_eq!(Attachment::decode(&bytes), Some(a));
        assert_eq!(Attachment::decode(&bytes[..20]), None);
    }
}
