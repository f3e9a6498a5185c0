//! The worker's queue, in two lanes: participants' stimuli and the studio's frames. The
//! worker thread always takes a participant's job first, so a participant's stimulus
//! waits for at most the one studio job already running (a render cannot be stopped
//! midway), never for the studio jobs queued before it. Each lane is bounded; a closed
//! queue (the thread ended) refuses everything and drops what waited, whose replies
//! then fail.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, PoisonError};

/// Which lane a job waits in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Lane {
    /// Participants' stimuli, and whatever else is not the studio's (prerendering,
    /// measurements for the dashboard's previews).
    Participant,
    /// Studio frames: served only when no participant's job waits.
    Studio,
}

/// Why a job was not queued; the job comes back.
pub(super) enum Refused<J> {
    Full(J),
    Closed(J),
}

struct State<J> {
    participant: VecDeque<J>,
    studio: VecDeque<J>,
    closed: bool,
}

pub(super) struct Lanes<J> {
    state: Mutex<State<J>>,
    ready: Condvar,
    participant_cap: usize,
    studio_cap: usize,
}

impl<J> Lanes<J> {
    pub(super) fn new(participant_cap: usize, studio_cap: usize) -> Lanes<J> {
        Lanes {
            state: Mutex::new(State {
                participant: VecDeque::new(),
                studio: VecDeque::new(),
                closed: false,
            }),
            ready: Condvar::new(),
            participant_cap: participant_cap.max(1),
            studio_cap: studio_cap.max(1),
        }
    }

    pub(super) fn push(&self, lane: Lane, job: J) -> Result<(), Refused<J>> {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if s.closed {
            return Err(Refused::Closed(job));
        }
        let (queue, cap) = match lane {
            Lane::Participant => (&mut s.participant, self.participant_cap),
            Lane::Studio => (&mut s.studio, self.studio_cap),
        };
        if queue.len() >= cap {
            return Err(Refused::Full(job));
        }
        queue.push_back(job);
        drop(s);
        self.ready.notify_one();
        Ok(())
    }

    /// The next job, a participant's first; waits for one. `None` once closed.
    pub(super) fn pop(&self) -> Option<(Lane, J)> {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            if s.closed {
                return None;
            }
            if let Some(j) = s.participant.pop_front() {
                return Some((Lane::Participant, j));
            }
            if let Some(j) = s.studio.pop_front() {
                return Some((Lane::Studio, j));
            }
            s = self.ready.wait(s).unwrap_or_else(PoisonError::into_inner);
        }
    }

    /// Refuses every later job and drops those waiting (outside the lock: dropping a
    /// job drops its reply, which wakes its request).
    pub(super) fn close(&self) {
        let (a, b) = {
            let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
            s.closed = true;
            (std::mem::take(&mut s.participant), std::mem::take(&mut s.studio))
        };
        self.ready.notify_all();
        drop((a, b));
    }

    /// Jobs waiting in each lane: (participant, studio).
    pub(super) fn waiting(&self) -> (usize, usize) {
        let s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        (s.participant.len(), s.studio.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn participants_go_first_and_each_lane_is_bounded() {
        let lanes = Lanes::new(2, 3);
        for i in 0..3 {
            assert!(lanes.push(Lane::Studio, format!("s{i}")).is_ok());
        }
        assert!(matches!(lanes.push(Lane::Studio, "s3".into()), Err(Refused::Full(j)) if j == "s3"));
        assert!(lanes.push(Lane::Participant, "p0".into()).is_ok());
        assert!(lanes.push(Lane::Participant, "p1".into()).is_ok());
        assert!(matches!(
            lanes.push(Lane::Participant, "p2".into()),
            Err(Refused::Full(_))
        ));
        assert_eq!(lanes.waiting(), (2, 3));
        let order: Vec<String> = (0..5).map(|_| lanes.pop().unwrap().1).collect();
        assert_eq!(order, ["p0", "p1", "s0", "s1", "s2"]);
    }

    #[test]
    fn a_closed_queue_refuses_drops_what_waited_and_wakes_its_reader() {
        let lanes = std::sync::Arc::new(Lanes::<u32>::new(4, 4));
        // A reader waiting on an empty queue gets the next job pushed.
        let reader = {
            let lanes = lanes.clone();
            std::thread::spawn(move || lanes.pop())
        };
        assert!(lanes.push(Lane::Studio, 1).is_ok());
        // The reader takes that job (it was waiting for one) ...
        assert_eq!(reader.join().unwrap(), Some((Lane::Studio, 1)));
        // ... what waits when the queue closes is dropped ...
        assert!(lanes.push(Lane::Participant, 2).is_ok());
        lanes.close();
        assert_eq!(lanes.pop(), None);
        // ... and a reader that waits on a queue closed meanwhile is woken, with nothing.
        let open = std::sync::Arc::new(Lanes::<u32>::new(4, 4));
        let reader = {
            let open = open.clone();
            std::thread::spawn(move || open.pop())
        };
        std::thread::sleep(std::time::Duration::from_millis(20));
        open.close();
        assert_eq!(reader.join().unwrap(), None);
        assert!(matches!(lanes.push(Lane::Participant, 3), Err(Refused::Closed(3))));
        assert_eq!(lanes.waiting(), (0, 0));
    }
}
