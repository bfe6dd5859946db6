//! Why a request could not be answered, and its wire form (`egomap.v1.Error`).

use crate::wire::proto;

/// What kind of error a request met (mirrors `egomap.v1.ErrorCode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// The payload is not a valid protobuf message of the expected type.
    Malformed,
    /// A parameter is missing, not a number, NaN or out of range.
    InvalidArgument,
    /// The request exceeds a configured limit.
    TooLarge,
    /// The map is not ready to answer.
    NotReady,
    /// An unexpected failure inside the server.
    Internal,
    /// The key below the prefix names no endpoint.
    UnknownRequest,
    /// The job queue (snapshots, control) is full: retry later.
    Busy,
    /// The server's configuration does not allow this request.
    PermissionDenied,
}

/// Why a request could not be answered, for the error reply.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct RequestError {
    /// The kind of error.
    pub kind: ErrorKind,
    /// What is wrong, naming the parameter and the allowed range.
    pub message: String,
}

impl RequestError {
    /// A [`ErrorKind::Malformed`] error.
    pub fn malformed(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Malformed, message)
    }

    /// A [`ErrorKind::InvalidArgument`] error.
    pub fn invalid(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidArgument, message)
    }

    /// A [`ErrorKind::TooLarge`] error.
    pub fn too_large(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::TooLarge, message)
    }

    /// An error of `kind`.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Self {
            kind,
            message: message.into(),
        }
    }
}

impl RequestError {
    /// The wire form (`egomap.v1.Error`).
    pub fn to_proto(&self) -> proto::Error {
        let code = match self.kind {
            ErrorKind::Malformed => proto::ErrorCode::Malformed,
            ErrorKind::InvalidArgument => proto::ErrorCode::InvalidArgument,
            ErrorKind::TooLarge => proto::ErrorCode::TooLarge,
            ErrorKind::NotReady => proto::ErrorCode::NotReady,
            ErrorKind::Internal => proto::ErrorCode::Internal,
            ErrorKind::UnknownRequest => proto::ErrorCode::UnknownRequest,
            ErrorKind::Busy => proto::ErrorCode::Busy,
            ErrorKind::PermissionDenied => proto::ErrorCode::PermissionDenied,
        };
        proto::Error {
            code: code as i32,
            message: self.message.clone(),
        }
    }
}
