//! `schema`: the encoded `FileDescriptorSet` of `egomap.v1` (clients build their types from it).

use super::error::RequestError;
use super::request::{Encoded, Request};

/// Answers with the descriptor set after checking that the request asks nothing else.
pub fn answer(request: &Request) -> Result<Encoded, RequestError> {
    request.expect_empty("schema")?;
    Ok(Encoded {
        bytes: crate::wire::FILE_DESCRIPTOR_SET.to_vec(),
        type_name: "google.protobuf.FileDescriptorSet".into(),
    })
}
