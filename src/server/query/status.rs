//! `status`: the latest status on demand (no parameters, no payload).

use super::error::RequestError;
use super::request::{Encoded, Request};
use crate::wire::proto;

/// Answers with `status` after checking that the request asks nothing else.
pub fn answer(
    request: &Request,
    status: impl FnOnce() -> proto::Status,
) -> Result<Encoded, RequestError> {
    request.expect_empty("status")?;
    Ok(Encoded::of(&status()))
}
