//! `assert_well_formed`: the map's invariants, checked by the tests.

use super::MultiResMap;
use super::cell::compute_surfel;
use super::level::{EMPTY, Level};

impl MultiResMap {
    /// Panics with a description unless every invariant holds: windows nested and aligned,
    /// every index entry names a live cell whose key maps to that slot and lies in the window,
    /// the slab's live and free cells add up, every buffered point lies in its cell, the
    /// statistics equal a recomputation from the buffer, the cached surfel equals a fresh one,
    /// and log-odds are NaN or within the clamp.
    pub fn assert_well_formed(&self) {
        for (i, l) in self.levels.iter().enumerate() {
            self.check_level(i, l);
        }
        for i in 1..self.levels.len() {
            self.check_nesting(i);
        }
    }

    fn check_level(&self, i: usize, l: &Level) {
        let cap = self.config.points_per_cell;
        let (min_points, min_eig) = (
            self.config.surfel_min_points,
            self.config.surfel_min_eigenvalue_m2,
        );
        let mut live = 0;
        for (slot, &ci) in l.index.iter().enumerate() {
            if ci == EMPTY {
                continue;
            }
            live += 1;
            let c = &l.cells[ci as usize];
            assert!(
                l.contains(c.key),
                "level {i}: cell {:?} outside the window",
                c.key
            );
            assert_eq!(
                l.slot(c.key),
                slot,
                "level {i}: cell {:?} in the wrong slot",
                c.key
            );
            assert!(
                (c.centre - l.centre(c.key)).norm() < 1e-9,
                "level {i}: centre"
            );
            assert!(
                !c.ring.is_empty() && c.ring.len() <= cap,
                "level {i}: ring size"
            );
            assert!(!c.dirty, "level {i}: cell {:?} left dirty", c.key);
            for r in &c.ring {
                assert_eq!(
                    l.key(&r.position()),
                    c.key,
                    "level {i}: point in wrong cell"
                );
            }
            let exact = c.recomputed_stats();
            assert_eq!(exact.count, c.stats.count, "level {i}: count");
            let scale = 1.0 + exact.sum_sq.norm();
            assert!(
                (exact.sum - c.stats.sum).norm() < 1e-6 * scale,
                "level {i}: sum"
            );
            assert!(
                (exact.sum_sq - c.stats.sum_sq).norm() < 1e-6 * scale,
                "level {i}: sum_sq"
            );
            let fresh = compute_surfel(&c.stats, &c.centre, &c.mean_view(), min_points, min_eig);
            assert_eq!(fresh, c.surfel, "level {i}: stale surfel at {:?}", c.key);
        }
        assert_eq!(live, l.live_cells(), "level {i}: live count vs free list");
        let mut free = l.free.clone();
        free.sort_unstable();
        free.dedup();
        assert_eq!(
            free.len(),
            l.free.len(),
            "level {i}: free list has duplicates"
        );
        let occ = &self.config.occupancy;
        for v in &l.log_odds {
            assert!(
                v.is_nan() || (*v >= occ.clamp_min && *v <= occ.clamp_max),
                "level {i}: log-odds {v} outside the clamp"
            );
        }
    }

    /// Level `i - 1` lies inside level `i` and its window is aligned to level `i`'s cells.
    fn check_nesting(&self, i: usize) {
        let (f, c) = (&self.levels[i - 1], &self.levels[i]);
        let n = f.n as i32;
        for a in 0..3 {
            assert_eq!(f.min_key[a] & 1, 0, "level {}: window not aligned", i - 1);
            let lo = f.min_key[a] >> 1;
            let hi = lo + n / 2;
            assert!(
                lo >= c.min_key[a] && hi <= c.min_key[a] + n,
                "level {} not nested in level {i}",
                i - 1
            );
        }
    }
}
