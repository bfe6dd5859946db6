//! The key space of one robot's server, below its prefix (default `egomap/<robot>`).

/// Every key expression the server uses, as full keys.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    /// The prefix, e.g. `egomap/robot`.
    pub prefix: String,
}

/// The queryables, by their key below the prefix.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endpoint {
    /// `map/snapshot`: a level or all, optional box.
    Snapshot,
    /// `query/nearest`: nearest obstacle to a point (or many, in the payload).
    Nearest,
    /// `query/occupancy`: occupancy of the cell at a point (or many).
    Occupancy,
    /// `query/box`: occupied cells in a box.
    Box,
    /// `query/ray`: first obstacle along a ray (or many).
    Ray,
    /// `query/path`: first collision along waypoints with a radius.
    Path,
    /// `control/reset`: empty the map, restart the trajectory.
    Reset,
    /// `control/clear`: empty the cells in a box.
    Clear,
    /// `status`: the latest status, on demand.
    Status,
    /// `schema`: the encoded `FileDescriptorSet` of `egomap.v1` (clients build their types from it).
    Schema,
    /// `global/map`: the allocentric layer's global map (an error when it does not run).
    GlobalMap,
}

impl Endpoint {
    /// Every queryable.
    pub const ALL: [Endpoint; 11] = [
        Endpoint::Snapshot,
        Endpoint::Nearest,
        Endpoint::Occupancy,
        Endpoint::Box,
        Endpoint::Ray,
        Endpoint::Path,
        Endpoint::Reset,
        Endpoint::Clear,
        Endpoint::Status,
        Endpoint::Schema,
        Endpoint::GlobalMap,
    ];

    /// The key below the prefix.
    pub fn suffix(self) -> &'static str {
        match self {
            Endpoint::Snapshot => "map/snapshot",
            Endpoint::Nearest => "query/nearest",
            Endpoint::Occupancy => "query/occupancy",
            Endpoint::Box => "query/box",
            Endpoint::Ray => "query/ray",
            Endpoint::Path => "query/path",
            Endpoint::Reset => "control/reset",
            Endpoint::Clear => "control/clear",
            Endpoint::Status => "status",
            Endpoint::Schema => "schema",
            Endpoint::GlobalMap => "global/map",
        }
    }
}

impl Keys {
    /// The keys below `prefix`.
    pub fn new(prefix: impl Into<String>) -> Self {
        Self {
            prefix: prefix.into(),
        }
    }

    /// `<prefix>/<suffix>`.
    pub fn key(&self, suffix: &str) -> String {
        format!("{}/{suffix}", self.prefix)
    }

    /// The key of a queryable.
    pub fn endpoint(&self, endpoint: Endpoint) -> String {
        self.key(endpoint.suffix())
    }

    /// Scans in (`egomap.v1.Scan`).
    pub fn scan(&self) -> String {
        self.key("scan")
    }

    /// Odometry prior in (`egomap.v1.OdometrySample`).
    pub fn odom(&self) -> String {
        self.key("odom")
    }

    /// IMU samples in (`egomap.v1.ImuSample`), an optional prior.
    pub fn imu(&self) -> String {
        self.key("imu")
    }

    /// A rotating 2D laser's lines in (`egomap.v1.LaserLine`).
    pub fn line(&self) -> String {
        self.key("line")
    }

    /// The rotator's angle readings in (`egomap.v1.RotatorAngle`).
    pub fn rotator(&self) -> String {
        self.key("rotator")
    }

    /// Poses out (`egomap.v1.PoseEstimate`).
    pub fn pose(&self) -> String {
        self.key("pose")
    }

    /// Map changes out (`egomap.v1.MapDelta`).
    pub fn delta(&self) -> String {
        self.key("map/delta")
    }

    /// Status out, published periodically (`egomap.v1.Status`); also a queryable.
    pub fn status(&self) -> String {
        self.key("status")
    }

    /// The optimised keyframe poses out, after each optimisation (`egomap.v1.GlobalTrajectory`).
    pub fn global_trajectory(&self) -> String {
        self.key("global/trajectory")
    }

    /// Each keyframe out as it joins the graph (`egomap.v1.KeyframeAdded`).
    pub fn global_keyframes(&self) -> String {
        self.key("global/keyframes")
    }

    /// The liveliness token while the server runs.
    pub fn alive(&self) -> String {
        self.key("alive")
    }
}
