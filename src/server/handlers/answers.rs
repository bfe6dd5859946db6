//! TEMP
use super::Encoded;
use super::requests::Parsed;
use super::parse::*;
use crate::server::config::QueryLimits;
use crate::server::params::RequestError;
use crate::server::state::Published;
/// t
pub fn answer_nearest(_s: &Published, _q: &Parsed<NearestQuery>) -> Result<Encoded, RequestError> { todo!() }
/// t
pub fn answer_occupancy(_s: &Published, _q: &Parsed<OccupancyQuery>) -> Result<Encoded, RequestError> { todo!() }
/// t
pub fn answer_box(_s: &Published, _l: &QueryLimits, _q: &BoxQuery) -> Result<Encoded, RequestError> { todo!() }
/// t
pub fn answer_ray(_s: &Published, _q: &Parsed<RayQuery>) -> Result<Encoded, RequestError> { todo!() }
/// t
pub fn answer_path(_s: &Published, _q: &PathQuery) -> Result<Encoded, RequestError> { todo!() }
