//! The mapping thread's inbox: two bounded lanes and one blocking wait.
//!
//! - scans, keep-newest: when full the oldest scan is dropped and counted, so the mapper always
//!   works on the newest data and memory stays bounded;
//! - jobs (snapshots, control), refuse-when-full: a full lane hands the job back to the sender,
//!   which answers it with an error and counts it.
//!
//! When both lanes hold entries they are served in turn (a scan, a job, a scan, ...), so neither
//! a job flood stops mapping nor a scan flood starves the jobs. Odometry and IMU samples wait in
//! two more bounded buffers (drop-oldest, counted) until the next scan takes them; they wake
//! nobody.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};

/// What [`Inbox::wait`] found.
#[derive(Debug, PartialEq)]
pub enum Next<S, J> {
    /// The oldest scan still queued.
    Scan(S),
    /// The oldest job still queued.
    Job(J),
    /// The inbox was closed and the scan lane is empty (jobs left: [`Inbox::drain_jobs`]).
    Closed,
}

/// Sizes of the inbox's lanes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Capacities {
    /// Scans held (at least 1).
    pub scans: usize,
    /// Jobs held (at least 1).
    pub jobs: usize,
    /// Odometry samples held (at least 1).
    pub odom: usize,
    /// IMU samples held (at least 1).
    pub imu: usize,
}

/// A bounded multi-producer single-consumer inbox of scans `S`, jobs `J`, odometry `O` and IMU
/// samples `I`.
#[derive(Debug)]
pub struct Inbox<S, J, O, I = O> {
    lanes: Mutex<Lanes<S, J, O, I>>,
    ready: Condvar,
    capacities: Capacities,
}

#[derive(Debug)]
struct Lanes<S, J, O, I> {
    scans: VecDeque<S>,
    jobs: VecDeque<J>,
    odom: VecDeque<O>,
    imu: VecDeque<I>,
    scans_dropped: u64,
    last_was_job: bool,
    closed: bool,
}

/// Appends `item` to `lane` of `capacity`; `true` when the oldest had to be dropped.
fn push_dropping_oldest<T>(lane: &mut VecDeque<T>, capacity: usize, item: T) -> bool {
    let full = lane.len() == capacity;
    if full {
        lane.pop_front();
    }
    lane.push_back(item);
    full
}

impl<S, J, O, I> Inbox<S, J, O, I> {
    /// An empty inbox (each capacity at least 1).
    pub fn new(capacities: Capacities) -> Self {
        let capacities = Capacities {
            scans: capacities.scans.max(1),
            jobs: capacities.jobs.max(1),
            odom: capacities.odom.max(1),
            imu: capacities.imu.max(1),
        };
        Self {
            lanes: Mutex::new(Lanes {
                scans: VecDeque::with_capacity(capacities.scans),
                jobs: VecDeque::with_capacity(capacities.jobs),
                odom: VecDeque::new(),
                imu: VecDeque::new(),
                scans_dropped: 0,
                last_was_job: false,
                closed: false,
            }),
            ready: Condvar::new(),
            capacities,
        }
    }

    /// Appends a scan; when the lane is full the oldest is dropped (counted) and returned.
    pub fn push_scan(&self, scan: S) -> Option<S> {
        let mut lanes = self.lock();
        let dropped = if lanes.scans.len() == self.capacities.scans {
            lanes.scans_dropped += 1;
            lanes.scans.pop_front()
        } else {
            None
        };
        lanes.scans.push_back(scan);
        drop(lanes);
        self.ready.notify_one();
        dropped
    }

    /// Appends a job, or hands it back when the lane is full or the inbox closed.
    pub fn push_job(&self, job: J) -> Result<(), J> {
        let mut lanes = self.lock();
        if lanes.closed || lanes.jobs.len() == self.capacities.jobs {
            return Err(job);
        }
        lanes.jobs.push_back(job);
        drop(lanes);
        self.ready.notify_one();
        Ok(())
    }

    /// Buffers an odometry sample; `true` when the oldest had to be dropped to make room.
    pub fn push_odom(&self, sample: O) -> bool {
        push_dropping_oldest(&mut self.lock().odom, self.capacities.odom, sample)
    }

    /// The odometry samples buffered since the last call, oldest first.
    pub fn take_odom(&self) -> Vec<O> {
        self.lock().odom.drain(..).collect()
    }

    /// Buffers an IMU sample; `true` when the oldest had to be dropped to make room.
    pub fn push_imu(&self, sample: I) -> bool {
        push_dropping_oldest(&mut self.lock().imu, self.capacities.imu, sample)
    }

    /// The IMU samples buffered since the last call, oldest first.
    pub fn take_imu(&self) -> Vec<I> {
        self.lock().imu.drain(..).collect()
    }

    /// Blocks until a scan or a job is queued (served in turn when both are) or the inbox is
    /// closed; scans still queued at the close are delivered first.
    pub fn wait(&self) -> Next<S, J> {
        let lanes = self.lock();
        let mut lanes = self
            .ready
            .wait_while(lanes, |l| Self::nothing(l))
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        Self::next(&mut lanes)
    }

    /// [`Inbox::wait`] for at most `timeout`: `None` when nothing came.
    pub fn wait_timeout(&self, timeout: std::time::Duration) -> Option<Next<S, J>> {
        let lanes = self.lock();
        let (mut lanes, _) = self
            .ready
            .wait_timeout_while(lanes, timeout, |l| Self::nothing(l))
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        (!Self::nothing(&lanes)).then(|| Self::next(&mut lanes))
    }

    fn nothing(lanes: &Lanes<S, J, O, I>) -> bool {
        lanes.scans.is_empty() && lanes.jobs.is_empty() && !lanes.closed
    }

    fn next(lanes: &mut Lanes<S, J, O, I>) -> Next<S, J> {
        let job_turn = lanes.scans.is_empty() || !lanes.last_was_job;
        if job_turn
            && !lanes.closed
            && let Some(job) = lanes.jobs.pop_front()
        {
            lanes.last_was_job = true;
            return Next::Job(job);
        }
        lanes.last_was_job = false;
        match lanes.scans.pop_front() {
            Some(scan) => Next::Scan(scan),
            None => Next::Closed,
        }
    }

    /// Removes and returns the queued jobs for which `matches` holds, oldest first.
    pub fn take_jobs(&self, mut matches: impl FnMut(&J) -> bool) -> Vec<J> {
        let mut lanes = self.lock();
        let (taken, kept): (Vec<J>, Vec<J>) = lanes.jobs.drain(..).partition(|j| matches(j));
        lanes.jobs = kept.into();
        taken
    }

    /// Every queued job (to refuse them when the server stops).
    pub fn drain_jobs(&self) -> Vec<J> {
        self.lock().jobs.drain(..).collect()
    }

    /// Wakes the consumer and refuses new jobs; queued scans are still delivered.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Scans waiting now.
    pub fn scans_waiting(&self) -> usize {
        self.lock().scans.len()
    }

    /// Jobs waiting now.
    pub fn jobs_waiting(&self) -> usize {
        self.lock().jobs.len()
    }

    /// Scans dropped because the lane was full, since construction.
    pub fn scans_dropped(&self) -> u64 {
        self.lock().scans_dropped
    }

    /// The lane sizes (each at least 1).
    pub fn capacities(&self) -> Capacities {
        self.capacities
    }

    fn lock(&self) -> MutexGuard<'_, Lanes<S, J, O, I>> {
        self.lanes
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inbox(scans: usize, jobs: usize) -> Inbox<u32, &'static str, u8> {
        Inbox::new(Capacities {
            scans,
            jobs,
            odom: 2,
            imu: 3,
        })
    }

    #[test]
    fn full_scan_lane_drops_the_oldest_and_counts_it() {
        let inbox = inbox(2, 1);
        assert_eq!(inbox.push_scan(1), None);
        assert_eq!(inbox.push_scan(2), None);
        assert_eq!(inbox.push_scan(3), Some(1));
        assert_eq!(inbox.scans_dropped(), 1);
        assert_eq!(inbox.scans_waiting(), 2);
        assert_eq!(inbox.wait(), Next::Scan(2));
        assert_eq!(inbox.wait(), Next::Scan(3));
    }

    #[test]
    fn full_job_lane_refuses_and_lanes_take_turns() {
        let inbox = inbox(4, 2);
        assert_eq!(inbox.push_job("a"), Ok(()));
        assert_eq!(inbox.push_job("b"), Ok(()));
        assert_eq!(inbox.push_job("c"), Err("c"));
        for s in 0..3 {
            inbox.push_scan(s);
        }
        let order: Vec<_> = (0..5).map(|_| inbox.wait()).collect();
        assert_eq!(
            order,
            [
                Next::Job("a"),
                Next::Scan(0),
                Next::Job("b"),
                Next::Scan(1),
                Next::Scan(2)
            ]
        );
    }

    #[test]
    fn odometry_buffer_drops_the_oldest_and_says_so() {
        let inbox = inbox(1, 1);
        assert!(!inbox.push_odom(1));
        assert!(!inbox.push_odom(2));
        assert!(inbox.push_odom(3));
        assert_eq!(inbox.take_odom(), [2, 3]);
        assert!(inbox.take_odom().is_empty());
        // The IMU lane is its own: a flood of samples never pushes odometry out.
        assert!(!inbox.push_odom(4));
        let dropped: Vec<bool> = (0..4).map(|k| inbox.push_imu(k)).collect();
        assert_eq!(dropped, [false, false, false, true]);
        assert_eq!(inbox.take_imu(), [1, 2, 3]);
        assert_eq!(inbox.take_odom(), [4]);
    }

    #[test]
    fn close_delivers_the_scans_then_reports_closed_and_refuses_jobs() {
        let inbox = std::sync::Arc::new(inbox(4, 4));
        inbox.push_scan(1);
        inbox.push_job("queued").unwrap();
        let consumer = {
            let inbox = inbox.clone();
            std::thread::spawn(move || {
                let mut seen = Vec::new();
                loop {
                    match inbox.wait() {
                        Next::Scan(s) => seen.push(s),
                        Next::Job(_) => {}
                        Next::Closed => return seen,
                    }
                }
            })
        };
        inbox.push_scan(2);
        inbox.close();
        let seen = consumer.join().unwrap();
        assert!(seen.ends_with(&[2]), "{seen:?}");
        assert_eq!(inbox.push_job("late"), Err("late"));
        assert_eq!(inbox.wait(), Next::Closed);
    }

    #[test]
    fn take_jobs_removes_only_the_matching_ones() {
        let inbox = inbox(1, 4);
        for j in ["s1", "c", "s2"] {
            inbox.push_job(j).unwrap();
        }
        assert_eq!(inbox.take_jobs(|j| j.starts_with('s')), ["s1", "s2"]);
        assert_eq!(inbox.drain_jobs(), ["c"]);
    }

    #[test]
    fn wait_timeout_gives_nothing_when_idle_and_what_came_in_turn() {
        let inbox = inbox(2, 2);
        let timeout = std::time::Duration::from_millis(20);
        assert_eq!(inbox.wait_timeout(timeout), None);
        inbox.push_scan(1);
        inbox.push_job("j").unwrap();
        assert_eq!(inbox.wait_timeout(timeout), Some(Next::Job("j")));
        assert_eq!(inbox.wait_timeout(timeout), Some(Next::Scan(1)));
        assert_eq!(inbox.wait_timeout(timeout), None);
        inbox.close();
        assert_eq!(inbox.wait_timeout(timeout), Some(Next::Closed));
    }
}
