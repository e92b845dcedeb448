//! The batch between two restart boundaries: queueing its intervals, the runs taking their
//! readings, and the boundary itself.

use super::{Clock, RunState};
use crate::engine::{State, Want};
use crate::protocol::{Pipeline, RESTART_EVERY};
use anyhow::Result;

/// How a call of `segment` ended.
#[derive(Debug, PartialEq, Eq)]
pub(super) enum Segment {
    /// Every live run is at its restart `boundary` or its end.
    Done,
    /// Every live run not at its end has met its `until` (its intervals may be in flight).
    Paused,
}

/// One segment of the batch: intervals up to the restart `boundary` (or every run's end), each
/// run taking its readings as they come and finishing with its last; or, where every live run
/// meets its `until` first, that far (called again, it goes on exactly as if never paused).
pub(super) fn segment(
    pipe: &mut Pipeline,
    runs: &mut [RunState],
    live: &[usize],
    (interval, boundary): (u32, u64),
    clock: &Clock,
) -> Result<Segment> {
    // The servo sets interval k + 2 from the sums after interval k: interval k + 1 is already
    // queued when those are read, so a GPU never idles while the host runs the servo. The
    // delay, one servo interval (10 steps by default), is small against the servo's time
    // constant (200 µs = 200 steps, see `shear_gains`); both engines run exactly this loop.
    loop {
        let readings = match queue_next(pipe, runs, live, boundary, interval)? {
            Some(Some(v)) => v,
            Some(None) => continue,
            None => match pipe.pop()? {
                Some(v) => v,
                None => return Ok(Segment::Done),
            },
        };
        let mut paused = false;
        for (s, reading) in readings.into_iter().enumerate() {
            if let Some(reading) = reading {
                let run = &mut runs[live[s]];
                run.take(reading)?;
                if run.step >= run.total_steps {
                    let wall = clock.wall(run);
                    run.finish(&clock.info, pipe.batch.bytes_per_particle(), wall)?;
                }
                paused |= run.paused;
            }
        }
        let waiting = |r: &RunState| r.result.is_none() && !r.paused;
        if paused && !live.iter().any(|&r| waiting(&runs[r])) {
            return Ok(Segment::Paused);
        }
    }
}

/// The restart boundary after `step`.
pub(super) fn next_boundary(step: u64) -> u64 {
    (step / RESTART_EVERY + 1) * RESTART_EVERY
}

/// Stop the runs whose last interval is queued, then queue the next interval, never past a
/// run's output row or the segment's end: None when no run has steps left, else what `push`
/// returns (the oldest readings once two intervals are in flight).
fn queue_next(
    pipe: &mut Pipeline,
    runs: &mut [RunState],
    live: &[usize],
    boundary: u64,
    interval: u32,
) -> Result<Option<Option<crate::protocol::Readings>>> {
    let submitted = pipe.submitted();
    for &r in live {
        runs[r].steer();
    }
    for (s, &r) in live.iter().enumerate() {
        if pipe.batch.active(s) && submitted >= runs[r].total_steps {
            pipe.batch.set_active(s, false);
        }
    }
    let steps = live
        .iter()
        .enumerate()
        .filter(|&(s, _)| pipe.batch.active(s))
        .filter_map(|(_, &r)| runs[r].interval_from(submitted, boundary, interval))
        .min();
    let Some(k) = steps else {
        return Ok(None);
    };
    let at = submitted + k;
    // A full reduction where any run takes a row, the servo's stress elsewhere.
    let row = live
        .iter()
        .enumerate()
        .any(|(s, &r)| pipe.batch.active(s) && runs[r].is_row(at));
    let want = if row { Want::Full } else { Want::Stress };
    let rates: Vec<[f64; 3]> = live.iter().map(|&r| runs[r].rate).collect();
    let pushed = pipe.push(k as u32, &rates, want)?;
    for (s, &r) in live.iter().enumerate() {
        if pipe.batch.active(s) {
            runs[r].snapshot(pipe.batch.as_mut(), s, at)?;
            runs[r].read_micro(pipe.batch.as_mut(), s, at)?;
        }
    }
    Ok(Some(pushed))
}

/// A restart boundary: the runs that reached their end finish; the runs still going are
/// downloaded and checkpointed when due. Their indices and states, to reopen the batch from.
pub(super) fn restart(
    pipe: &mut Pipeline,
    runs: &mut [RunState],
    live: &[usize],
    clock: &Clock,
) -> Result<(Vec<usize>, Vec<State>)> {
    for &r in live {
        let run = &mut runs[r];
        if run.result.is_none() && run.step >= run.total_steps {
            let wall = clock.wall(run);
            run.finish(&clock.info, pipe.batch.bytes_per_particle(), wall)?;
        }
    }
    let mut going = Vec::new();
    let mut states = Vec::new();
    for (s, &r) in live.iter().enumerate() {
        // A run ended in this segment is still in the batch, stopped at its end.
        if runs[r].wants_end_state() {
            runs[r].keep_end_state(|| pipe.batch.state(s))?;
        }
        if runs[r].result.is_none() {
            let state = pipe.batch.state(s)?;
            let wall = clock.wall(&runs[r]);
            runs[r].boundary(&state, wall)?;
            going.push(r);
            states.push(state);
        }
    }
    Ok((going, states))
}
