//! Sending replies: protobuf with its schema in the encoding, errors as `egomap.v1.Error`.

use prost::{Message, Name};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::query::Query;

use super::handlers::{Encoded, error_message};
use super::params::RequestError;
use super::run::Shared;
use super::stats::Counters;

/// `application/protobuf;egomap.v1.<Type>`.
pub fn encoding_of<M: Name>() -> Encoding {
    Encoding::APPLICATION_PROTOBUF.with_schema(M::full_name())
}

/// Replies `answer` (or its error) on `key`, and counts it.
pub(crate) fn send(
    query: &Query,
    key: &str,
    shared: &Shared,
    answer: Result<Encoded, RequestError>,
) {
    Counters::bump(&shared.counters.queries_answered);
    let sent = match answer {
        Ok(encoded) => query
            .reply(key, encoded.bytes)
            .encoding(Encoding::APPLICATION_PROTOBUF.with_schema(encoded.type_name))
            .wait(),
        Err(error) => {
            Counters::bump(&shared.counters.queries_failed);
            let message = error_message(&error);
            query
                .reply_err(message.encode_to_vec())
                .encoding(encoding_of::<crate::wire::proto::Error>())
                .wait()
        }
    };
    if let Err(e) = sent {
        tracing::warn!("cannot reply on {key}: {e}");
    }
}
