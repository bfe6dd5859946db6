//! Why a wire message was rejected.

/// A wire message that cannot become a domain value. Every variant names the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// The bytes are not a valid protobuf message of the expected type.
    #[error("malformed protobuf: {0}")]
    Decode(#[from] prost::DecodeError),
    /// A required field is absent.
    #[error("missing field `{0}`")]
    Missing(&'static str),
    /// A number is NaN or infinite.
    #[error("non-finite value in `{field}` at index {index}")]
    NonFinite {
        /// The field.
        field: &'static str,
        /// Index of the first offending value within the field.
        index: usize,
    },
    /// A packed array's length does not fit the others.
    #[error("`{field}` has {len} values, expected {expected}")]
    Length {
        /// The field.
        field: &'static str,
        /// Its length.
        len: usize,
        /// The length it must have (derived from the other fields).
        expected: String,
    },
    /// More points than the configured limit.
    #[error("`{field}` has {count} entries, more than the limit of {max}")]
    TooMany {
        /// The field.
        field: &'static str,
        /// The number of entries sent.
        count: usize,
        /// The configured maximum.
        max: usize,
    },
    /// A value outside its allowed range.
    #[error("`{field}` at index {index} is out of range: {reason}")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// Index of the first offending value within the field (0 for scalars).
        index: usize,
        /// The allowed range.
        reason: &'static str,
    },
    /// The payload is empty (a scan without any field set).
    #[error("empty payload")]
    Empty,
    /// A payload over the size its limits allow, refused before decoding.
    #[error("`{field}` payload of {bytes} bytes is over the limit of {max} bytes")]
    TooLarge {
        /// The message.
        field: &'static str,
        /// Its size.
        bytes: usize,
        /// The largest size accepted.
        max: usize,
    },
}
