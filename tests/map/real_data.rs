//! The real KITTI-class scans through a car-profile map.

use egomap::Config;
use egomap::map::{MultiResMap, ScanUpdate};
use nalgebra::Vector3;

use crate::support::test_data;

/// Raw little-endian float32 x, y, z triples (12 bytes a point).
fn read_xyz_bin(path: &std::path::Path) -> Vec<Vector3<f32>> {
    let bytes = std::fs::read(path).expect("readable scan");
    let f = |c: &[u8]| f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    bytes
        .chunks_exact(12)
        .map(|c| Vector3::new(f(&c[0..4]), f(&c[4..8]), f(&c[8..12])))
        .collect()
}

#[test]
fn kitti_scans_build_a_well_formed_map_with_a_ground_surfel() {
    let Some(dir) = test_data("kitti_labelled_pair") else {
        return;
    };
    let car = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/car.toml"));
    let config = Config::from_toml_str(&car.expect("car.toml")).expect("valid");
    let mut map = MultiResMap::new(config.map);
    for (i, name) in ["000000.bin", "000001.bin"].iter().enumerate() {
        let points = read_xyz_bin(&dir.join(name));
        assert!(points.len() > 120_000);
        // The pair is about 0.69 m apart along x (see the data README); good enough for a map.
        let shift = Vector3::new(0.69 * i as f32, 0.0, 0.0);
        let world: Vec<Vector3<f32>> = points.iter().map(|p| p + shift).collect();
        let origin = shift.cast::<f64>();
        map.recentre(&origin);
        let report = map.integrate(&ScanUpdate {
            origin,
            points: &world,
            no_return_dirs: &[],
            scan_id: i as u32,
            stamp_secs: i as f64 * 0.1,
            ray_cast: true,
        });
        assert_eq!(report.rejected, None);
        assert_eq!(report.inserted + report.dropped(), points.len());
        assert!(report.inserted > 100_000, "{report:?}");
    }
    map.assert_well_formed();
    let ground = map.cell_key(0, &Vector3::new(5.0, 0.0, -1.7));
    let s = map.surfel(0, ground).expect("a ground surfel 5 m ahead");
    assert!(s.normal.z.abs() > 0.9, "ground normal {:?}", s.normal);
    assert!(map.log_odds(0, ground).expect("observed") > 0.0);
}
