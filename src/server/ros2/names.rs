//! rmw_zenoh's names: the type hashes of a ROS 2 distribution, the key of a topic's data and
//! the liveliness tokens of a node and its endpoints, as `rmw_zenoh_cpp` writes them.
//!
//! - data: `<domain>/<topic without the leading slash>/<pkg>::msg::dds_::<Type>_/<type hash>`;
//! - liveliness: `@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS>/<enclave>/<namespace>/
//!   <node>[/<topic>/<type>/<hash>/<qos>]`, every `/` inside a name replaced by `%`, `%` for an
//!   empty enclave or namespace.

use serde::{Deserialize, Serialize};

/// The ROS 2 distribution whose type hashes go into the keys.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Distro {
    /// Jazzy (and later): `RIHS01_<sha256 of the type description>`.
    #[default]
    Jazzy,
    /// Humble: no type hashes (`TypeHashNotSupported`).
    Humble,
}

/// A ROS 2 message type egomap reads or writes, with its Jazzy type hash (RIHS01, as `rosidl`
/// computes it over the type description; the same in `hiroz-msgs` 0.2.1 and in `rosbags`'
/// `hash_rihs01`, which `tests/python/ros2_client.py` checks).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MsgType {
    /// `pkg/msg/Type`.
    pub name: &'static str,
    jazzy_hash: &'static str,
}

/// `sensor_msgs/msg/PointCloud2`.
pub const POINT_CLOUD2: MsgType = MsgType {
    name: "sensor_msgs/msg/PointCloud2",
    jazzy_hash: "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5",
};

/// `nav_msgs/msg/Odometry`.
pub const ODOMETRY: MsgType = MsgType {
    name: "nav_msgs/msg/Odometry",
    jazzy_hash: "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
};

/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: MsgType = MsgType {
    name: "tf2_msgs/msg/TFMessage",
    jazzy_hash: "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
};

/// `sensor_msgs/msg/Imu` (the IMU prior, `[ros2] imu_topic`).
pub const IMU: MsgType = MsgType {
    name: "sensor_msgs/msg/Imu",
    jazzy_hash: "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
};

/// `sensor_msgs/msg/LaserScan` (a rotating 2D laser's lines).
pub const LASER_SCAN: MsgType = MsgType {
    name: "sensor_msgs/msg/LaserScan",
    jazzy_hash: "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
};

/// `sensor_msgs/msg/MultiEchoLaserScan` (lines with several echoes a beam).
pub const MULTI_ECHO_LASER_SCAN: MsgType = MsgType {
    name: "sensor_msgs/msg/MultiEchoLaserScan",
    jazzy_hash: "RIHS01_ba5eac341cd5bbb2701527aa4568e8baec172b69cadb9a1945d6f149d087ee48",
};

/// `sensor_msgs/msg/JointState` (the rotator's angle, by joint name).
pub const JOINT_STATE: MsgType = MsgType {
    name: "sensor_msgs/msg/JointState",
    jazzy_hash: "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
};

/// Every type egomap knows, for the tests that check the hashes.
pub const ALL_TYPES: [MsgType; 7] = [
    POINT_CLOUD2,
    ODOMETRY,
    TF_MESSAGE,
    IMU,
    LASER_SCAN,
    MULTI_ECHO_LASER_SCAN,
    JOINT_STATE,
];

impl MsgType {
    /// The DDS name rmw_zenoh puts in keys: `sensor_msgs::msg::dds_::PointCloud2_`.
    pub fn dds_name(&self) -> String {
        let mut parts = self.name.rsplitn(2, '/');
        let ty = parts.next().unwrap_or_default();
        let package = parts.next().unwrap_or_default().replace('/', "::");
        format!("{package}::dds_::{ty}_")
    }

    /// The type hash of `distro` as it appears in keys.
    pub fn hash(&self, distro: Distro) -> &'static str {
        match distro {
            Distro::Jazzy => self.jazzy_hash,
            Distro::Humble => "TypeHashNotSupported",
        }
    }

    /// The key of `topic`'s data (`topic` absolute, like `/odom`).
    pub fn data_key(&self, domain: u32, topic: &str, distro: Distro) -> String {
        let topic = topic.trim_matches('/');
        format!("{domain}/{topic}/{}/{}", self.dds_name(), self.hash(distro))
    }

    /// The key a subscriber declares: any type hash, so that a wrong one is seen, counted and
    /// refused instead of silently never arriving.
    pub fn any_hash_key(&self, domain: u32, topic: &str) -> String {
        let topic = topic.trim_matches('/');
        format!("{domain}/{topic}/{}/*", self.dds_name())
    }

    /// Whether the last chunk of a received `key` is this type's hash under `distro`.
    pub fn hash_matches(&self, key: &str, distro: Distro) -> bool {
        key.rsplit('/').next() == Some(self.hash(distro))
    }
}

/// rmw_zenoh's QoS field of a liveliness token for reliable, volatile, keep-last 10 (the ROS 2
/// default profile): every default sub-field left empty.
pub const DEFAULT_QOS: &str = "::,10:,:,:,,";

/// An endpoint's kind in a liveliness token.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndpointKind {
    /// `MP`.
    Publisher,
    /// `MS`.
    Subscription,
}

/// Who declares the tokens: one node of one session.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeName {
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The Zenoh session id (hex, as Zenoh prints it).
    pub zid: String,
    /// The node's id within the session.
    pub node_id: u32,
    /// The node's namespace (`""` or `/ns`).
    pub namespace: String,
    /// The node's name.
    pub name: String,
}

fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

impl NodeName {
    fn prefix(&self, entity_id: u32, kind: &str) -> String {
        let namespace = if self.namespace.is_empty() || self.namespace == "/" {
            "%".to_string()
        } else {
            mangle(&self.namespace)
        };
        format!(
            "@ros2_lv/{}/{}/{}/{entity_id}/{kind}/%/{namespace}/{}",
            self.domain,
            self.zid,
            self.node_id,
            mangle(&self.name)
        )
    }

    /// The node's own token (`NN`; its entity id is the node id).
    pub fn node_token(&self) -> String {
        self.prefix(self.node_id, "NN")
    }

    /// The token of a publisher or subscription of `ty` on `topic`.
    pub fn endpoint_token(
        &self,
        entity_id: u32,
        kind: EndpointKind,
        topic: &str,
        ty: &MsgType,
        distro: Distro,
    ) -> String {
        let kind = match kind {
            EndpointKind::Publisher => "MP",
            EndpointKind::Subscription => "MS",
        };
        format!(
            "{}/{}/{}/{}/{DEFAULT_QOS}",
            self.prefix(entity_id, kind),
            mangle(topic),
            ty.dds_name(),
            ty.hash(distro)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pointcloud2_key_carries_the_real_jazzy_hash() {
        assert_eq!(
            POINT_CLOUD2.data_key(0, "/ouster/points", Distro::Jazzy),
            "0/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/\
             RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"
        );
        assert_eq!(
            ODOMETRY.data_key(3, "/odom", Distro::Humble),
            "3/odom/nav_msgs::msg::dds_::Odometry_/TypeHashNotSupported"
        );
        assert!(POINT_CLOUD2.hash_matches(
            &POINT_CLOUD2.data_key(0, "/a", Distro::Jazzy),
            Distro::Jazzy
        ));
        assert!(!POINT_CLOUD2.hash_matches(
            "0/a/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_9a",
            Distro::Jazzy
        ));
    }

    #[test]
    fn liveliness_tokens_have_rmw_zenohs_form() {
        let node = NodeName {
            domain: 0,
            zid: "1234567890abcdef".into(),
            node_id: 0,
            namespace: String::new(),
            name: "egomap".into(),
        };
        assert_eq!(
            node.node_token(),
            "@ros2_lv/0/1234567890abcdef/0/0/NN/%/%/egomap"
        );
        assert_eq!(
            node.endpoint_token(
                2,
                EndpointKind::Publisher,
                "/tf",
                &TF_MESSAGE,
                Distro::Jazzy
            ),
            "@ros2_lv/0/1234567890abcdef/0/2/MP/%/%/egomap/%tf/tf2_msgs::msg::dds_::TFMessage_/\
             RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087/::,10:,:,:,,"
        );
    }
}
