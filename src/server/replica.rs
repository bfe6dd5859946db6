//! A monitor's copy of one server's occupied cells: a `map/snapshot` (occupied cells), then every
//! later `map/delta` in order. Each delta names the state it follows (`previous`); a delta that
//! follows the copy's state is applied, one the copy already holds (taken before the snapshot) is
//! stale and skipped, and any other is a gap: the copy cannot continue and needs a new snapshot.
//! A payload that is malformed is rejected whole (nothing applied), with what is wrong.
//! Transport-free, so that it is tested without Zenoh.

use std::collections::{BTreeMap, BTreeSet};

use crate::map::CellKey;
use crate::wire::{WireError, proto};

/// Most levels a copy accepts (a map has a handful; a larger number is a malformed payload).
pub const MAX_LEVELS: usize = 32;

/// Why a snapshot or a delta could not be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplicaError {
    /// The payload is not a valid message, or a field is missing or out of range.
    #[error("malformed {what}: {source}")]
    Malformed {
        /// `snapshot` or `delta`.
        what: &'static str,
        /// What is wrong.
        source: WireError,
    },
    /// The delta does not follow the copy's state: deltas were missed (or the map was reset).
    #[error(
        "delta follows scan {previous_seq} ({previous_integrated} integrated), the copy holds scan {held_seq} ({held_integrated} integrated)"
    )]
    Gap {
        /// `previous.scan_seq` of the delta.
        previous_seq: u64,
        /// `previous.scans_integrated` of the delta.
        previous_integrated: u64,
        /// `scan_seq` of the copy.
        held_seq: u64,
        /// `scans_integrated` of the copy.
        held_integrated: u64,
    },
    /// The delta removes a cell the copy does not hold: the copy has diverged.
    #[error("delta removes cell {key:?} of level {level}, which the copy does not hold")]
    Diverged {
        /// The level.
        level: usize,
        /// The cell.
        key: CellKey,
    },
}

/// What [`MapReplica::apply`] did with a delta.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Applied {
    /// Applied: the copy holds the delta's state.
    Applied,
    /// Skipped: the copy already holds a state at or after it.
    Stale,
}

/// One level of the copy.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LevelCopy {
    /// Cell edge (m).
    pub cell_size_m: f64,
    /// Occupied cells and their log-odds.
    pub cells: BTreeMap<CellKey, f32>,
}

/// The copy of a server's occupied cells at one map state.
#[derive(Clone, Debug, PartialEq)]
pub struct MapReplica {
    state: proto::MapState,
    levels: Vec<LevelCopy>,
}

fn malformed(what: &'static str) -> impl Fn(WireError) -> ReplicaError {
    move |source| ReplicaError::Malformed { what, source }
}

fn level_index(level: u32, levels: usize, what: &'static str) -> Result<usize, ReplicaError> {
    let index = level as usize;
    if index >= levels {
        return Err(malformed(what)(WireError::OutOfRange {
            field: "level",
            index,
            reason: "beyond the snapshot's levels",
        }));
    }
    Ok(index)
}

fn key(index: Option<&proto::CellIndex>, what: &'static str) -> Result<CellKey, ReplicaError> {
    let index = index.ok_or_else(|| malformed(what)(WireError::Missing("index")))?;
    CellKey::try_from(index).map_err(malformed(what))
}

/// One level's parsed changes.
type LevelChanges = (usize, Vec<(CellKey, f32)>, Vec<CellKey>);

impl MapReplica {
    /// The copy of a snapshot taken with its occupied cells (`SnapshotContent::OccupiedCells`);
    /// its levels must be numbered 0, 1, … in order.
    pub fn from_snapshot(snapshot: &proto::MapSnapshot) -> Result<Self, ReplicaError> {
        let what = "snapshot";
        let state = snapshot
            .state
            .ok_or_else(|| malformed(what)(WireError::Missing("state")))?;
        if snapshot.levels.len() > MAX_LEVELS {
            return Err(malformed(what)(WireError::TooMany {
                field: "levels",
                count: snapshot.levels.len(),
                max: MAX_LEVELS,
            }));
        }
        let mut levels = Vec::with_capacity(snapshot.levels.len());
        for (i, level) in snapshot.levels.iter().enumerate() {
            if level.level as usize != i {
                return Err(malformed(what)(WireError::OutOfRange {
                    field: "levels",
                    index: i,
                    reason: "levels must be numbered 0, 1, ... in order",
                }));
            }
            let mut cells = BTreeMap::new();
            for cell in &level.occupied {
                cells.insert(key(cell.index.as_ref(), what)?, cell.log_odds);
            }
            levels.push(LevelCopy {
                cell_size_m: level.cell_size_m,
                cells,
            });
        }
        Ok(Self { state, levels })
    }

    /// The map state the copy holds.
    pub fn state(&self) -> proto::MapState {
        self.state
    }

    /// The levels, finest first.
    pub fn levels(&self) -> &[LevelCopy] {
        &self.levels
    }

    /// The occupied cells of `level` with their log-odds, sorted by key (empty beyond the levels).
    pub fn cells(&self, level: usize) -> Vec<(CellKey, f32)> {
        self.levels
            .get(level)
            .map(|l| l.cells.iter().map(|(k, v)| (*k, *v)).collect())
            .unwrap_or_default()
    }

    /// Every occupied cell as (level, key), sorted.
    pub fn occupied(&self) -> BTreeSet<(usize, CellKey)> {
        let mut all = BTreeSet::new();
        for (level, copy) in self.levels.iter().enumerate() {
            all.extend(copy.cells.keys().map(|k| (level, *k)));
        }
        all
    }

    /// Applies `delta` if it follows the copy's state; skips it if the copy holds it already;
    /// else a gap. A malformed or diverging delta changes nothing. Returns the levels it changed
    /// in the `Applied` case through [`MapReplica::apply_listing`].
    pub fn apply(&mut self, delta: &proto::MapDelta) -> Result<Applied, ReplicaError> {
        self.apply_listing(delta).map(|(applied, _)| applied)
    }

    /// [`MapReplica::apply`], also returning the levels the delta changed, ascending.
    pub fn apply_listing(
        &mut self,
        delta: &proto::MapDelta,
    ) -> Result<(Applied, Vec<usize>), ReplicaError> {
        let what = "delta";
        let state = delta
            .state
            .ok_or_else(|| malformed(what)(WireError::Missing("state")))?;
        let previous = delta
            .previous
            .ok_or_else(|| malformed(what)(WireError::Missing("previous")))?;
        if previous != self.state {
            let held = self.state;
            if state.scan_seq <= held.scan_seq && state.scans_integrated <= held.scans_integrated {
                return Ok((Applied::Stale, Vec::new()));
            }
            return Err(ReplicaError::Gap {
                previous_seq: previous.scan_seq,
                previous_integrated: previous.scans_integrated,
                held_seq: held.scan_seq,
                held_integrated: held.scans_integrated,
            });
        }
        let changes = self.parse(delta)?;
        for (level, changed, left) in &changes {
            let cells = &mut self.levels[*level].cells;
            for (key, log_odds) in changed {
                cells.insert(*key, *log_odds);
            }
            for key in left {
                cells.remove(key);
            }
        }
        self.state = state;
        Ok((Applied::Applied, changes.iter().map(|c| c.0).collect()))
    }

    /// The delta's changes per level, checked against the copy before anything is applied.
    fn parse(&self, delta: &proto::MapDelta) -> Result<Vec<LevelChanges>, ReplicaError> {
        let what = "delta";
        let mut changes = Vec::with_capacity(delta.levels.len());
        for level in &delta.levels {
            let index = level_index(level.level, self.levels.len(), what)?;
            let changed = level
                .changed
                .iter()
                .map(|c| Ok((key(c.index.as_ref(), what)?, c.log_odds)))
                .collect::<Result<Vec<_>, ReplicaError>>()?;
            let mut left = Vec::with_capacity(level.freed.len() + level.removed.len());
            for i in level.freed.iter().chain(&level.removed) {
                let key = key(Some(i), what)?;
                if !self.levels[index].cells.contains_key(&key) {
                    return Err(ReplicaError::Diverged { level: index, key });
                }
                left.push(key);
            }
            changes.push((index, changed, left));
        }
        changes.sort_by_key(|c| c.0);
        Ok(changes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(seq: u64) -> proto::MapState {
        proto::MapState {
            scan_seq: seq,
            stamp_secs: seq as f64 * 0.1,
            scans_integrated: seq,
        }
    }

    fn index(k: CellKey) -> proto::CellIndex {
        k.into()
    }

    fn snapshot() -> proto::MapSnapshot {
        let cell = |k: CellKey| proto::OccupiedCell {
            index: Some(index(k)),
            center: None,
            log_odds: 1.0,
        };
        proto::MapSnapshot {
            state: Some(state(2)),
            levels: (0..2)
                .map(|l| proto::MapLevel {
                    level: l,
                    cell_size_m: 0.5 * f64::from(1 << l),
                    occupied: vec![cell([1, 2, 3]), cell([-1, 0, 0])],
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        }
    }

    fn delta(previous: u64, after: u64, level: u32) -> proto::MapDelta {
        proto::MapDelta {
            state: Some(state(after)),
            previous: Some(state(previous)),
            levels: vec![proto::LevelDelta {
                level,
                changed: vec![proto::CellChange {
                    index: Some(index([5, 5, 5])),
                    log_odds: 2.0,
                    ..Default::default()
                }],
                freed: vec![index([1, 2, 3])],
                ..Default::default()
            }],
        }
    }

    #[test]
    fn a_following_delta_is_applied_and_an_old_one_skipped() {
        let mut copy = MapReplica::from_snapshot(&snapshot()).unwrap();
        assert_eq!(copy.apply(&delta(1, 2, 0)), Ok(Applied::Stale));
        assert_eq!(
            copy.apply_listing(&delta(2, 3, 1)),
            Ok((Applied::Applied, vec![1]))
        );
        assert_eq!(copy.state(), state(3));
        assert_eq!(copy.cells(1), vec![([-1, 0, 0], 1.0), ([5, 5, 5], 2.0)]);
        assert_eq!(copy.cells(0).len(), 2, "level 0 untouched");
    }

    #[test]
    fn a_missed_delta_is_a_gap_and_changes_nothing() {
        let mut copy = MapReplica::from_snapshot(&snapshot()).unwrap();
        let before = copy.clone();
        assert!(matches!(
            copy.apply(&delta(3, 4, 0)),
            Err(ReplicaError::Gap {
                previous_seq: 3,
                held_seq: 2,
                ..
            })
        ));
        assert_eq!(copy, before);
    }

    #[test]
    fn a_reset_is_a_gap() {
        let mut copy = MapReplica::from_snapshot(&snapshot()).unwrap();
        let reset = proto::MapDelta {
            state: Some(proto::MapState {
                scan_seq: 9,
                stamp_secs: 0.9,
                scans_integrated: 1,
            }),
            previous: Some(proto::MapState::default()),
            levels: Vec::new(),
        };
        assert!(matches!(copy.apply(&reset), Err(ReplicaError::Gap { .. })));
    }

    #[test]
    fn malformed_deltas_are_rejected_whole() {
        let mut copy = MapReplica::from_snapshot(&snapshot()).unwrap();
        let before = copy.clone();
        let mut beyond = delta(2, 3, 7);
        assert!(matches!(
            copy.apply(&beyond),
            Err(ReplicaError::Malformed { .. })
        ));
        beyond.levels[0].level = 0;
        beyond.levels[0].changed[0].index = Some(proto::CellIndex {
            x: i64::MAX,
            y: 0,
            z: 0,
        });
        assert!(matches!(
            copy.apply(&beyond),
            Err(ReplicaError::Malformed { .. })
        ));
        let mut unheld = delta(2, 3, 0);
        unheld.levels[0].freed = vec![index([9, 9, 9])];
        assert!(matches!(
            copy.apply(&unheld),
            Err(ReplicaError::Diverged { level: 0, .. })
        ));
        let no_state = proto::MapDelta {
            state: None,
            ..delta(2, 3, 0)
        };
        assert!(matches!(
            copy.apply(&no_state),
            Err(ReplicaError::Malformed { .. })
        ));
        assert_eq!(copy, before, "nothing applied");
    }

    #[test]
    fn malformed_snapshots_are_rejected() {
        let mut out_of_order = snapshot();
        out_of_order.levels.swap(0, 1);
        assert!(MapReplica::from_snapshot(&out_of_order).is_err());
        let mut no_state = snapshot();
        no_state.state = None;
        assert!(MapReplica::from_snapshot(&no_state).is_err());
        let mut no_index = snapshot();
        no_index.levels[0].occupied[0].index = None;
        assert!(MapReplica::from_snapshot(&no_index).is_err());
    }
}
