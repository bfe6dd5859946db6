//! A request as it arrived (selector parameters, payload, schema), an encoded reply, and the two
//! forms a request comes in (one point in the selector, a batch in the payload).

use prost::{Message, Name};

use super::error::RequestError;
use super::params::Params;

/// A request as it arrived: selector parameters and an optional payload.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Request {
    /// The selector parameters, e.g. `x=1;y=2;z=0.5`.
    pub params: String,
    /// The payload, if any.
    pub payload: Option<Vec<u8>>,
    /// The schema named in the payload's encoding, if any (e.g. `egomap.v1.PathRequest`).
    pub schema: Option<String>,
}

impl Request {
    /// A request of selector parameters only.
    pub fn params(params: impl Into<String>) -> Self {
        Self {
            params: params.into(),
            ..Self::default()
        }
    }

    /// A request with `message` as its payload (and its schema).
    pub fn message<M: Message + Name>(message: &M) -> Self {
        Self {
            params: String::new(),
            payload: Some(message.encode_to_vec()),
            schema: Some(M::full_name()),
        }
    }

    /// `true` when a payload was given (an empty one counts: it is an all-defaults message).
    pub fn has_payload(&self) -> bool {
        self.payload.is_some()
    }

    /// Takes either selector parameters or a payload, never both (one source of truth): the
    /// parameters (checked against `known`), or `None` for the payload form.
    pub(crate) fn params_only(&self, known: &[&str]) -> Result<Option<Params<'_>>, RequestError> {
        let params = Params::parse(&self.params);
        if self.has_payload() {
            if !params.is_empty() {
                return Err(RequestError::invalid(
                    "give either selector parameters or a payload, not both",
                ));
            }
            return Ok(None);
        }
        params.expect_only(known)?;
        Ok(Some(params))
    }

    /// A request that takes neither parameters nor a payload (`status`, `schema`).
    pub(crate) fn expect_empty(&self, endpoint: &str) -> Result<(), RequestError> {
        Params::parse(&self.params).expect_only(&[])?;
        if self.payload.as_ref().is_some_and(|p| !p.is_empty()) {
            return Err(RequestError::invalid(format!(
                "{endpoint} takes no payload"
            )));
        }
        Ok(())
    }

    /// The payload decoded as `M`, checking a schema given in the encoding.
    pub(crate) fn decode<M: Message + Name + Default>(&self) -> Result<M, RequestError> {
        let expected = M::full_name();
        if let Some(schema) = self.schema.as_deref()
            && schema != expected
        {
            return Err(RequestError::malformed(format!(
                "payload schema is `{schema}`, this request takes `{expected}`"
            )));
        }
        let payload = self.payload.as_deref().unwrap_or_default();
        M::decode(payload)
            .map_err(|e| RequestError::malformed(format!("payload is not a valid {expected}: {e}")))
    }
}

/// An encoded reply and the full name of its protobuf type.
#[derive(Clone, Debug, PartialEq)]
pub struct Encoded {
    /// The protobuf bytes.
    pub bytes: Vec<u8>,
    /// E.g. `egomap.v1.NearestReply`.
    pub type_name: String,
}

impl Encoded {
    /// Encodes `message`.
    pub fn of<M: Message + Name>(message: &M) -> Self {
        Self {
            bytes: message.encode_to_vec(),
            type_name: M::full_name(),
        }
    }
}

/// A parsed request and whether it came in the batch (payload) form.
#[derive(Clone, Debug, PartialEq)]
pub struct Parsed<Q> {
    /// The query.
    pub query: Q,
    /// `true` for the payload form: the reply is the batch reply.
    pub batch: bool,
}

impl<Q> Parsed<Q> {
    /// The selector form (one point).
    pub fn single(query: Q) -> Self {
        Self {
            query,
            batch: false,
        }
    }

    /// The payload form (a batch).
    pub fn batch(query: Q) -> Self {
        Self { query, batch: true }
    }
}
