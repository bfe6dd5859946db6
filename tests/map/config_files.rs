//! The shipped profiles and the rejection of nonsense.

use egomap::{Config, ConfigError};

fn shipped(name: &str) -> String {
    let path = format!("{}/config/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn default_file_equals_config_default() {
    let parsed = Config::from_toml_str(&shipped("egomap.toml")).expect("egomap.toml parses");
    assert_eq!(parsed, Config::default());
}

#[test]
fn mav_profile_is_the_default() {
    let parsed = Config::from_toml_str(&shipped("mav.toml")).expect("mav.toml parses");
    assert_eq!(parsed, Config::default());
}

#[test]
fn car_profile_has_four_levels_and_decay() {
    let car = Config::from_toml_str(&shipped("car.toml")).expect("car.toml parses");
    assert_eq!(car.map.levels, 4);
    assert_eq!(car.map.cell_size(3), 4.0);
    assert_eq!(car.map.occupancy.decay_half_life_secs, Some(10.0));
}

#[test]
fn nonsense_values_are_rejected_with_their_key() {
    let cases = [
        ("[map]\nlevels = 0", "map.levels"),
        ("[slam]\nkeyframe_voxel_m = 0.0", "slam.keyframe_voxel_m"),
        (
            "[slam]\nloop_min_inlier_fraction = 1.5",
            "slam.loop_min_inlier_fraction",
        ),
        ("[slam]\nmax_points_total = 10", "slam.max_points_total"),
        ("[slam]\nloop_kernel_scale = nan", "slam.loop_kernel_scale"),
        ("[map]\nlevels = 12", "map.levels"),
        ("[map]\ncells_per_axis = 30", "map.cells_per_axis"),
        ("[map]\ncells_per_axis = 8", "map.cells_per_axis"),
        ("[map]\nfinest_cell_m = -0.5", "map.finest_cell_m"),
        ("[map]\nfinest_cell_m = nan", "map.finest_cell_m"),
        ("[map]\npoints_per_cell = 0", "map.points_per_cell"),
        (
            "[map]\nscan_points_per_cell = 0",
            "map.scan_points_per_cell",
        ),
        (
            "[pipeline]\nmax_seen_through_fraction = 1.5",
            "pipeline.max_seen_through_fraction",
        ),
        ("[map]\nsurfel_min_points = 1", "map.surfel_min_points"),
        ("[map]\nmax_range_m = inf", "map.max_range_m"),
        ("[map]\nmax_range_m = 0.0", "map.max_range_m"),
        ("[map.occupancy]\nhit = -0.85", "map.occupancy.hit"),
        ("[map.occupancy]\nmiss = 0.4", "map.occupancy.miss"),
        (
            "[map.occupancy]\nclamp_max = -1.0",
            "map.occupancy.clamp_max",
        ),
        (
            "[map.occupancy]\nfree_below = 1.0",
            "map.occupancy.free_below",
        ),
        (
            "[map.occupancy]\noccupied_above = 9.0",
            "map.occupancy.occupied_above",
        ),
        (
            "[map.occupancy]\nno_return_clear_m = 50.0",
            "map.occupancy.no_return_clear_m",
        ),
        (
            "[map.occupancy]\ndecay_half_life_secs = 0.0",
            "map.occupancy.decay_half_life_secs",
        ),
    ];
    for (text, key) in cases {
        match Config::from_toml_str(text) {
            Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key, "{text}"),
            other => panic!("{text}: expected Invalid({key}), got {other:?}"),
        }
    }
}

#[test]
fn unknown_keys_and_wrong_types_are_parse_errors() {
    for text in ["[map]\nlevles = 3", "[map]\nlevels = \"three\""] {
        assert!(
            matches!(Config::from_toml_str(text), Err(ConfigError::Parse(_))),
            "{text}"
        );
    }
}

#[test]
fn old_files_keep_loading_zero_gates_as_off_and_the_old_candidates_key() {
    let text = "[pipeline]\nodometry_gate_m = 0\nodometry_gate_deg = 0.0\n\
                [registration]\nmin_scan_features = 30";
    let old = Config::from_toml_str(text).expect("an old file loads (with warnings)");
    assert_eq!(old.pipeline.odometry_gate_m, None);
    assert_eq!(old.pipeline.odometry_gate_deg, None);
    assert_eq!(old.registration.min_scan_candidates, 30);
}

#[test]
fn optional_keys_are_a_number_or_off() {
    let off =
        Config::from_toml_str("[pipeline]\nodometry_gate_m = \"off\"\nstamp_window_secs = \"off\"")
            .expect("off parses");
    assert_eq!(off.pipeline.odometry_gate_m, None);
    assert_eq!(off.pipeline.stamp_window_secs, None);
    let set =
        Config::from_toml_str("[pipeline]\nstamp_window_secs = 5").expect("an integer parses");
    assert_eq!(set.pipeline.stamp_window_secs, Some(5.0));
    assert!(matches!(
        Config::from_toml_str("[pipeline]\nstamp_window_secs = \"never\""),
        Err(ConfigError::Parse(_))
    ));
    for text in [
        "[pipeline]\nstamp_window_secs = 0",
        "[pipeline]\nodometry_gate_deg = -1.0",
    ] {
        assert!(
            matches!(
                Config::from_toml_str(text),
                Err(ConfigError::Invalid { .. })
            ),
            "{text}"
        );
    }
}
