//! Every decoder reachable from the network or a file, as a fuzz target: bytes in, an outcome
//! (`ok ...` or the error) out. Each runs the whole path a real input takes: decode, validate,
//! convert (and for requests: parse, check the limits, answer from a map).

use std::sync::OnceLock;

use egomap::io::kitti;
use egomap::io::pcd::{self, lzf};
use egomap::io::pointcloud2::{self, ScanConversion};
use egomap::map::MultiResMap;
use egomap::server::handlers::{self, Request, requests};
use egomap::server::{Endpoint, Mapper, PipelineMapper, Published, QueryLimits, StateId};
use egomap::wire::{self, ScanLimits, proto};
use egomap::{OdomSample, Scan};
use prost::Message;

use super::engine::Target;
use super::seeds;

/// Every target.
pub fn targets() -> Vec<Target> {
    let mut all = vec![
        Target {
            name: "wire_scan",
            run: wire_scan,
            seeds: seeds::scans,
        },
        Target {
            name: "wire_odom",
            run: wire_odom,
            seeds: seeds::odometry,
        },
        Target {
            name: "wire_imu",
            run: wire_imu,
            seeds: seeds::imu,
        },
        Target {
            name: "wire_pose",
            run: wire_pose,
            seeds: seeds::poses,
        },
        Target {
            name: "server_request",
            run: server_request,
            seeds: seeds::requests,
        },
        Target {
            name: "server_control",
            run: server_control,
            seeds: seeds::controls,
        },
        Target {
            name: "pointcloud2_cdr",
            run: pointcloud2_cdr,
            seeds: seeds::pointcloud2,
        },
        Target {
            name: "pcd",
            run: pcd_file,
            seeds: seeds::pcd,
        },
        Target {
            name: "lzf",
            run: lzf_stream,
            seeds: seeds::lzf,
        },
        Target {
            name: "kitti_bin",
            run: kitti_bin,
            seeds: seeds::kitti,
        },
    ];
    #[cfg(feature = "mcap")]
    all.push(Target {
        name: "mcap",
        run: mcap_file,
        seeds: seeds::mcap,
    });
    all
}

fn outcome<T, E: std::fmt::Display>(result: Result<T, E>, ok: impl FnOnce(T) -> String) -> String {
    match result {
        Ok(value) => ok(value),
        Err(e) => format!("err {e}"),
    }
}

fn wire_scan(input: &[u8]) -> String {
    let limits = ScanLimits {
        max_points: 1 << 16,
    };
    let scan = proto::Scan::decode(input)
        .map_err(|e| e.to_string())
        .and_then(|m| wire::scan_from_proto(&m, &limits).map_err(|e| e.to_string()));
    outcome(scan, |s| format!("ok {} points", s.points.len()))
}

fn wire_odom(input: &[u8]) -> String {
    let odom = handlers::decode_odom(input);
    outcome(odom, |o: OdomSample| {
        format!("ok {}", o.stamp_secs.is_finite())
    })
}

fn wire_imu(input: &[u8]) -> String {
    outcome(wire::decode_imu(input), |s| {
        format!("ok {}", s.angular_velocity.norm().is_finite())
    })
}

fn wire_pose(input: &[u8]) -> String {
    let pose = proto::PoseEstimate::decode(input)
        .map_err(|e| e.to_string())
        .and_then(|p| {
            wire::covariance_from_proto(&p.covariance).map_err(|e| e.to_string())?;
            p.world_from_sensor
                .as_ref()
                .map(egomap::math::Pose::try_from)
                .transpose()
                .map_err(|e| e.to_string())
        });
    outcome(pose, |p| format!("ok {}", p.is_some()))
}

/// The endpoints a request input may address (first byte, modulo).
const REQUEST_ENDPOINTS: [Endpoint; 6] = [
    Endpoint::Nearest,
    Endpoint::Occupancy,
    Endpoint::Box,
    Endpoint::Ray,
    Endpoint::Path,
    Endpoint::Snapshot,
];

/// Limits small enough that a fuzzed request stays fast, as a deployment would set them.
pub fn limits() -> QueryLimits {
    QueryLimits {
        max_batch_points: 2_000,
        max_path_waypoints: 200,
        max_box_results: 1_000,
        max_snapshot_bytes: 1 << 20,
        ..QueryLimits::default()
    }
}

/// A request from bytes: `[endpoint][params length][params][has payload][payload]`.
pub fn request_from_bytes(input: &[u8]) -> (u8, Request) {
    let endpoint = input.first().copied().unwrap_or(0);
    let params_len = input.get(1).copied().unwrap_or(0) as usize;
    let rest = input.get(2..).unwrap_or_default();
    let (params, rest) = rest.split_at(params_len.min(rest.len()));
    let payload = match rest.split_first() {
        Some((flag, payload)) if flag & 1 == 1 => Some(payload.to_vec()),
        _ => None,
    };
    let request = Request {
        params: String::from_utf8_lossy(params).into_owned(),
        payload,
        schema: None,
    };
    (endpoint, request)
}

/// The inverse of [`request_from_bytes`].
pub fn request_to_bytes(endpoint: u8, request: &Request) -> Vec<u8> {
    let params = request.params.as_bytes();
    let mut out = vec![endpoint, params.len() as u8];
    out.extend_from_slice(params);
    if let Some(payload) = &request.payload {
        out.push(1);
        out.extend_from_slice(payload);
    }
    out
}

/// A mapper holding a small room, mapped once.
fn mapped() -> PipelineMapper {
    let mut mapper =
        PipelineMapper::odometry_only(egomap::pipeline::MapperConfig::default()).expect("config");
    mapper
        .process(&seeds::room_scan(0), &[])
        .expect("room scan");
    mapper
}

fn map_state() -> &'static (MultiResMap, Published) {
    static STATE: OnceLock<(MultiResMap, Published)> = OnceLock::new();
    STATE.get_or_init(|| {
        let mapper = mapped();
        let map = mapper.map().clone();
        let published = Published {
            id: StateId::default(),
            view: map.view(),
            world_from_sensor: mapper.world_from_sensor(),
            cell_sizes: (0..map.num_levels()).map(|l| map.cell_size(l)).collect(),
        };
        (map, published)
    })
}

/// The map state of a mapped room, as queries see it.
pub fn published_room() -> &'static Published {
    &map_state().1
}

fn server_request(input: &[u8]) -> String {
    let (selector, request) = request_from_bytes(input);
    let endpoint = REQUEST_ENDPOINTS[selector as usize % REQUEST_ENDPOINTS.len()];
    let (map, state) = map_state();
    let limits = limits();
    let answer = match endpoint {
        Endpoint::Snapshot => requests::snapshot(&request, &limits).and_then(|q| {
            handlers::answer_snapshot(map, state.id, &state.world_from_sensor, &limits, &q.query)
        }),
        _ => handlers::answer(endpoint, state, &limits, &request),
    };
    outcome(answer, |a| format!("ok {}", a.type_name))
}

fn server_control(input: &[u8]) -> String {
    thread_local! {
        static MAPPER: std::cell::RefCell<PipelineMapper> = std::cell::RefCell::new(mapped());
    }
    let (selector, request) = request_from_bytes(input);
    let endpoint = [Endpoint::Reset, Endpoint::Clear][selector as usize % 2];
    let done = MAPPER.with(|m| {
        let mut m = m.borrow_mut();
        let done = handlers::control(&mut *m, endpoint, &limits(), &request);
        if m.map()
            .view()
            .obstacles_in_box(&[-1e3; 3].into(), &[1e3; 3].into(), 1)
            .is_empty()
        {
            // Keep something to clear: map the room again after a reset or a big clear.
            *m = mapped();
        }
        done
    });
    outcome(done, |d| {
        format!("ok reset={} cleared>0={}", d.reset, d.cells_cleared > 0)
    })
}

fn pointcloud2_cdr(input: &[u8]) -> String {
    let conversion = ScanConversion {
        max_points: 1 << 16,
        ..ScanConversion::default()
    };
    let scan = pointcloud2::scan_from_cdr(input, 0, &conversion);
    outcome(scan, |s: Scan| format!("ok {}", s.points.is_empty()))
}

fn pcd_file(input: &[u8]) -> String {
    let cloud = pcd::parse_pcd(input);
    outcome(cloud, |c| {
        let (scan, dropped) = c.into_scan_counted(0, 0.0);
        format!("ok {} {}", scan.points.is_empty(), dropped > 0)
    })
}

/// `[expected length: u16 LE][stream]`, as a PCD header would declare it.
fn lzf_stream(input: &[u8]) -> String {
    let Some((len, stream)) = input.split_at_checked(2) else {
        return "short".into();
    };
    let expected = u16::from_le_bytes([len[0], len[1]]) as usize;
    outcome(lzf::decompress(stream, expected), |out| {
        format!("ok {}", out.len() == expected)
    })
}

fn kitti_bin(input: &[u8]) -> String {
    let cloud = kitti::detect_layout(input)
        .map_err(|e| e.to_string())
        .and_then(|layout| kitti::parse_bin(input, layout).map_err(|e| e.to_string()));
    outcome(cloud, |c| format!("ok {}", c.is_empty()))
}

#[cfg(feature = "mcap")]
fn mcap_file(input: &[u8]) -> String {
    use egomap::io::mcap::ground_truth_from;
    use egomap::io::mcap::read::{ReadOptions, RecordingReader, list_topics_from};
    // Every MCAP read path, as each reads a file: knowing its length.
    let (source, name, len) = (
        || std::io::Cursor::new(input),
        std::path::Path::new("<fuzz>"),
        input.len() as u64,
    );
    let mut reader = RecordingReader::with_source_len(source(), name, ReadOptions::default(), len);
    let (mut ok, mut bad) = (0, 0);
    for record in reader.by_ref().take(10_000) {
        match record {
            Ok(_) => ok += 1,
            Err(_) => bad += 1,
        }
    }
    let scans = match reader.warning() {
        Some(w) => format!("damaged after {ok} ok {bad} bad: {w}"),
        None => format!("ok {} {}", ok > 0, bad > 0),
    };
    // The ground-truth pre-pass of `egomap run` and the topic listing of a run without scans.
    let truth = ground_truth_from(source(), name, len);
    let (topics, warning) = list_topics_from(source(), name, len);
    format!(
        "{scans}; ground truth {} {} {}; topics {} {}",
        truth.poses.is_empty(),
        truth.malformed > 0,
        truth.warning.is_some(),
        topics.len(),
        warning.is_some()
    )
}
