//! TEMP
use super::Encoded;
use super::parse::*;
use crate::server::config::QueryLimits;
use crate::server::params::RequestError;
use crate::server::state::{Published, StateId};
use crate::wire::proto;
/// t
pub fn answer_snapshot(_s: &Published, _l: &QueryLimits, _q: &SnapshotQuery) -> Result<Encoded, RequestError> { todo!() }
/// t
pub fn delta(_s: &Published, _id: &StateId) -> proto::MapDelta { todo!() }
