//! egomap's messages into ROS 2's and back, at the edge: a pose estimate into
//! `nav_msgs/Odometry` and `/tf` (in the base frame of `[frames]`), a ROS odometry (base frame)
//! into the sensor-frame prior, and the occupied cells of the map deltas into one PointCloud2 per
//! level.

use std::collections::HashMap;

use nalgebra::Matrix6;

use super::msgs::{
    Covariance, Header, Odometry, PointCloud2Msg, PoseMsg, PoseWithCovariance, ReceivedOdometry,
    TfMessage, Time, TransformStamped, Twist, TwistWithCovariance, Vector3,
};
use crate::frames::FramesConfig;
use crate::math::{Pose, se3};
use crate::wire::{self, proto};

/// The covariance a ROS consumer reads as "unknown": −1 first (the `sensor_msgs` convention),
/// zeros elsewhere.
fn unknown_covariance() -> Covariance {
    let mut c = [0.0; 36];
    c[0] = -1.0;
    Covariance(c)
}

/// A covariance over egomap's left twist (ρ, φ) of a pose with translation `t`, as ROS reads a
/// pose covariance: translation and rotation about the parent's axes. With `T ← exp(δ)·T` the
/// translation moves by `ρ + φ × t`, so the Jacobian is `[[I, −[t]×], [0, I]]`.
fn ros_covariance(left: &Matrix6<f64>, t: &nalgebra::Vector3<f64>) -> Covariance {
    let mut a = Matrix6::identity();
    a.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-se3::skew(t)));
    let c = a * left * a.transpose();
    let mut out = [0.0; 36];
    for (i, v) in out.iter_mut().enumerate() {
        *v = c[(i / 6, i % 6)];
    }
    Covariance(out)
}

/// The base pose of the previous estimate, for the twist.
#[derive(Clone, Copy, Debug)]
pub struct Previous {
    stamp_secs: f64,
    world_from_base: Pose,
}

/// What one pose estimate becomes.
#[derive(Clone, Debug)]
pub struct PoseOutputs {
    /// `odom → base_link` with the twist in the base frame.
    pub odometry: Odometry,
    /// `odom → base_link` and `base_link → sensor`.
    pub tf: TfMessage,
    /// The base of the next twist.
    pub previous: Previous,
}

/// The Odometry and TF of `estimate`, or why not (an estimate without a valid pose).
pub fn pose_outputs(
    estimate: &proto::PoseEstimate,
    previous: Option<Previous>,
    frames: &FramesConfig,
) -> Result<PoseOutputs, wire::WireError> {
    let world_from_sensor: Pose = estimate
        .world_from_sensor
        .as_ref()
        .ok_or(wire::WireError::Missing("world_from_sensor"))?
        .try_into()?;
    let world_from_base = frames.world_from_base(&world_from_sensor);
    let covariance = match wire::covariance_from_proto(&estimate.covariance)? {
        Some(c) => ros_covariance(&c, &world_from_base.translation.vector),
        None => unknown_covariance(),
    };
    let header = |frame: &str| Header {
        stamp: Time::from_secs(estimate.stamp_secs),
        frame_id: frame.to_string(),
    };
    let twist = previous
        .filter(|p| estimate.stamp_secs > p.stamp_secs)
        .map(|p| twist(&p, &world_from_base, estimate.stamp_secs))
        .unwrap_or_default();
    let odometry = Odometry {
        header: header(&frames.world_frame),
        child_frame_id: frames.base_frame.clone(),
        pose: PoseWithCovariance {
            pose: (&world_from_base).into(),
            covariance,
        },
        twist: TwistWithCovariance {
            twist,
            covariance: unknown_covariance(),
        },
    };
    let tf = TfMessage {
        transforms: vec![
            TransformStamped {
                header: header(&frames.world_frame),
                child_frame_id: frames.base_frame.clone(),
                transform: (&world_from_base).into(),
            },
            TransformStamped {
                header: header(&frames.base_frame),
                child_frame_id: frames.sensor_frame.clone(),
                transform: PoseMsg::from(&frames.base_from_sensor()),
            },
        ],
    };
    Ok(PoseOutputs {
        odometry,
        tf,
        previous: Previous {
            stamp_secs: estimate.stamp_secs,
            world_from_base,
        },
    })
}

/// The base's velocity in its own frame between the previous pose and `world_from_base`.
fn twist(previous: &Previous, world_from_base: &Pose, stamp_secs: f64) -> Twist {
    let dt = stamp_secs - previous.stamp_secs;
    let step = previous.world_from_base.inverse() * world_from_base;
    let v = step.translation.vector / dt;
    let w = step.rotation.scaled_axis() / dt;
    let vec = |v: nalgebra::Vector3<f64>| Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    };
    Twist {
        linear: vec(v),
        angular: vec(w),
    }
}

/// Why a ROS odometry was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("odometry of frame {child} is neither the base frame {base} nor the sensor frame {sensor}")]
pub struct FrameRejected {
    /// The message's `child_frame_id`.
    pub child: String,
    /// `frames.base_frame`.
    pub base: String,
    /// `frames.sensor_frame`.
    pub sensor: String,
}

/// The prior of a ROS odometry: its pose of the base (or of the sensor) in its own odom frame,
/// as `odom_from_sensor`.
pub fn odometry_prior(
    odometry: &ReceivedOdometry,
    frames: &FramesConfig,
) -> Result<proto::OdometrySample, FrameRejected> {
    let odom_from_sensor = if odometry.child_frame_id == frames.base_frame {
        frames.odom_from_sensor(&odometry.parent_from_child)
    } else if odometry.child_frame_id == frames.sensor_frame {
        odometry.parent_from_child
    } else {
        return Err(FrameRejected {
            child: odometry.child_frame_id.clone(),
            base: frames.base_frame.clone(),
            sensor: frames.sensor_frame.clone(),
        });
    };
    Ok(proto::OdometrySample {
        stamp_secs: odometry.stamp_secs,
        odom_from_sensor: Some((&odom_from_sensor).into()),
        frame_id: odometry.frame_id.clone(),
        child_frame_id: frames.sensor_frame.clone(),
    })
}

/// The occupied cells of every level, kept from the map deltas.
#[derive(Debug, Default)]
pub struct OccupiedCells {
    levels: Vec<HashMap<[i64; 3], [f32; 3]>>,
    last: Option<proto::MapState>,
}

impl OccupiedCells {
    /// Applies a delta; a delta that does not follow the last one (a missed message, a reset)
    /// starts from empty, as does a complete one (`previous` empty).
    pub fn apply(&mut self, delta: &proto::MapDelta) {
        let follows = delta.previous.is_some() && delta.previous == self.last;
        let complete = delta
            .previous
            .as_ref()
            .is_none_or(|p| p.scans_integrated == 0);
        if !follows {
            if !complete && self.last.is_some() {
                tracing::warn!("ROS 2 map clouds: a map delta was missed; starting over");
            }
            self.levels.clear();
        }
        self.last = delta.state;
        for level in &delta.levels {
            let l = level.level as usize;
            if self.levels.len() <= l {
                self.levels.resize_with(l + 1, HashMap::new);
            }
            let cells = &mut self.levels[l];
            let size = level.cell_size_m;
            let key = |i: &proto::CellIndex| [i.x, i.y, i.z];
            for removed in &level.removed {
                cells.remove(&key(removed));
            }
            for change in &level.changed {
                let Some(index) = &change.index else { continue };
                if change.state == proto::CellState::Occupied as i32 {
                    let centre = key(index).map(|k| ((k as f64 + 0.5) * size) as f32);
                    cells.insert(key(index), centre);
                } else {
                    cells.remove(&key(index));
                }
            }
        }
    }

    /// Levels known so far.
    pub fn num_levels(&self) -> usize {
        self.levels.len()
    }

    /// The cell centres of `level` as a cloud in the world frame, sorted (so equal maps give
    /// equal messages).
    pub fn cloud(&self, level: usize, header: Header) -> PointCloud2Msg {
        let mut points: Vec<_> = self
            .levels
            .get(level)
            .map(|cells| cells.iter().map(|(k, c)| (*k, *c)).collect())
            .unwrap_or_default();
        points.sort_unstable_by_key(|(k, _)| *k);
        PointCloud2Msg::xyz(header, points.into_iter().map(|(_, c)| c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::Extrinsic;

    fn estimate(x: f64, stamp: f64) -> proto::PoseEstimate {
        proto::PoseEstimate {
            stamp_secs: stamp,
            world_from_sensor: Some((&Pose::translation(x, 0.0, 0.5)).into()),
            ..Default::default()
        }
    }

    fn mounted() -> FramesConfig {
        FramesConfig {
            base_from_sensor: Extrinsic {
                translation: [0.0, 0.0, 0.5],
                rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            },
            ..FramesConfig::default()
        }
    }

    #[test]
    fn odometry_is_the_base_pose_with_the_twist_between_two_estimates() {
        let frames = mounted();
        let first = pose_outputs(&estimate(1.0, 10.0), None, &frames).unwrap();
        assert_eq!(first.odometry.pose.pose.position.z, 0.0);
        assert_eq!(first.odometry.pose.covariance.0[0], -1.0);
        let second = pose_outputs(&estimate(2.0, 10.5), Some(first.previous), &frames).unwrap();
        assert!((second.odometry.twist.twist.linear.x - 2.0).abs() < 1e-12);
        assert_eq!(second.tf.transforms[0].child_frame_id, "base_link");
        assert_eq!(second.tf.transforms[1].transform.position.z, 0.5);
    }

    #[test]
    fn a_pure_rotation_uncertainty_moves_a_distant_translation() {
        let mut left = Matrix6::zeros();
        left[(5, 5)] = 1e-4; // yaw only
        let t = nalgebra::Vector3::new(10.0, 0.0, 0.0);
        let c = ros_covariance(&left, &t);
        // A yaw of σ moves (10, 0, 0) along y by 10 σ.
        assert!((c.0[6 + 1] - 1e-2).abs() < 1e-12, "{:?}", c.0);
    }

    #[test]
    fn an_odometry_of_an_unknown_frame_is_refused_and_a_base_one_converted() {
        let frames = mounted();
        let mut received = ReceivedOdometry {
            stamp_secs: 1.0,
            frame_id: "odom".into(),
            child_frame_id: "base_link".into(),
            parent_from_child: Pose::translation(1.0, 0.0, 0.0),
        };
        let sample = odometry_prior(&received, &frames).unwrap();
        let p: Pose = sample
            .odom_from_sensor
            .as_ref()
            .unwrap()
            .try_into()
            .unwrap();
        assert_eq!(p.translation.vector, nalgebra::Vector3::new(1.0, 0.0, 0.5));
        received.child_frame_id = "camera".into();
        assert!(odometry_prior(&received, &frames).is_err());
    }
}
