//! The multi-resolution map: configuration, insertion, wrap-around, occupancy, queries.

mod config_files;
mod insert;
mod occupancy;
mod queries;
mod real_data;
mod wraparound;

use egomap::map::{MapConfig, MultiResMap, ScanUpdate};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A small map: 3 levels of 16³ cells, 0.5 m finest.
pub fn small_config() -> MapConfig {
    MapConfig {
        cells_per_axis: 16,
        ..MapConfig::default()
    }
}

/// Seeded random points uniformly in a cube of half-edge `half` around `centre`.
pub fn random_points(
    rng: &mut ChaCha8Rng,
    centre: Vector3<f64>,
    half: f64,
    n: usize,
) -> Vec<Vector3<f32>> {
    (0..n)
        .map(|_| {
            let d = Vector3::new(
                rng.random_range(-half..half),
                rng.random_range(-half..half),
                rng.random_range(-half..half),
            );
            (centre + d).cast::<f32>()
        })
        .collect()
}

/// A scan update of `points` from `origin` with ray casting on.
pub fn scan<'a>(origin: Vector3<f64>, points: &'a [Vector3<f32>], id: u32) -> ScanUpdate<'a> {
    ScanUpdate {
        origin,
        points,
        no_return_dirs: &[],
        scan_id: id,
        stamp_secs: f64::from(id),
        ray_cast: true,
    }
}

/// A room of four walls, floor and ceiling (edge `2·half`, centred on `centre`), sampled at
/// `n` random points: a closed scene in which every ray hits something.
pub fn room_points(
    rng: &mut ChaCha8Rng,
    centre: Vector3<f64>,
    half: f64,
    n: usize,
) -> Vec<Vector3<f32>> {
    (0..n)
        .map(|_| {
            let face = rng.random_range(0..6usize);
            let mut p = Vector3::new(
                rng.random_range(-half..half),
                rng.random_range(-half..half),
                rng.random_range(-half..half),
            );
            p[face / 2] = if face % 2 == 0 { -half } else { half };
            (centre + p).cast::<f32>()
        })
        .collect()
}

/// Every key of `level`'s window.
pub fn window_keys(map: &MultiResMap, level: usize) -> Vec<[i32; 3]> {
    let m = map.level_min_key(level);
    let n = map.config().cells_per_axis as i32;
    let mut keys = Vec::new();
    for x in m[0]..m[0] + n {
        for y in m[1]..m[1] + n {
            for z in m[2]..m[2] + n {
                keys.push([x, y, z]);
            }
        }
    }
    keys
}

/// A seeded RNG.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
