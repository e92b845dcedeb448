//! What an engine has issued and where its time went.

/// What an engine has issued so far, counted where it is recorded (the GPU engine's recorder),
/// not estimated: kernel dispatches, queue submissions and bytes read back to the host. Zero for
/// the CPU engine, which dispatches nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Counters {
    pub dispatches: u64,
    pub submits: u64,
    pub readback_bytes: u64,
    /// Neighbour-list guards that fired between decisions (see [`ListRule`](super::ListRule)).
    pub replays: u64,
}

/// Where an engine's work went (s, summed since it was made): `triax bench`'s split of a step.
/// Kept by the CPU engine, whose passes run one after the other on the host.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PhaseTimes {
    /// Pair forces (`cpu` force pass); on a fused step (`engine::cpu::segments`) the particles'
    /// gather, kick and drift too, as one pass.
    pub force: f64,
    /// The per-particle gather, kick and drift (on a fused step only the step's end).
    pub particle: f64,
    /// The readings (`Engine::sums` and the requests).
    pub sums: f64,
    /// Neighbour-list decisions and rebuilds.
    pub rebuild: f64,
    /// Steps taken.
    pub steps: u64,
    /// Of those, the steps that ran the force and the particle pass as one (`force` holds both).
    pub fused_steps: u64,
    /// Where the CPU engine's threads spent the two passes.
    pub team: TeamTimes,
}

/// Where the threads of the CPU engine's team spent the step's passes (thread-seconds, summed
/// over its threads): at work in each pass, waiting in each for the others to end its last
/// chunks, and late to join (from the passes' start to a thread's joining them); the chunks a
/// thread took over from another's share, one that was late or slow, and the waits that slept
/// (past the spin, until the last chunk's thread woke them) (`engine::cpu::team`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct TeamTimes {
    pub work: [f64; 2],
    pub wait: [f64; 2],
    pub late: f64,
    pub taken_over: u64,
    pub sleeps: u64,
}

impl TeamTimes {
    pub fn plus(self, o: Self) -> Self {
        TeamTimes {
            work: [self.work[0] + o.work[0], self.work[1] + o.work[1]],
            wait: [self.wait[0] + o.wait[0], self.wait[1] + o.wait[1]],
            late: self.late + o.late,
            taken_over: self.taken_over + o.taken_over,
            sleeps: self.sleeps + o.sleeps,
        }
    }

    fn minus(self, o: Self) -> Self {
        TeamTimes {
            work: [self.work[0] - o.work[0], self.work[1] - o.work[1]],
            wait: [self.wait[0] - o.wait[0], self.wait[1] - o.wait[1]],
            late: self.late - o.late,
            taken_over: self.taken_over - o.taken_over,
            sleeps: self.sleeps - o.sleeps,
        }
    }
}

impl PhaseTimes {
    pub fn plus(self, o: Self) -> Self {
        PhaseTimes {
            force: self.force + o.force,
            particle: self.particle + o.particle,
            sums: self.sums + o.sums,
            rebuild: self.rebuild + o.rebuild,
            steps: self.steps + o.steps,
            fused_steps: self.fused_steps + o.fused_steps,
            team: self.team.plus(o.team),
        }
    }

    /// `total` plus `more`, either of which may be missing (an engine that does not time itself).
    pub fn add(total: Option<Self>, more: Option<Self>) -> Option<Self> {
        match (total, more) {
            (Some(a), Some(b)) => Some(a.plus(b)),
            (a, b) => a.or(b),
        }
    }

    /// The time spent since `before`.
    pub fn since(self, before: Self) -> Self {
        PhaseTimes {
            force: self.force - before.force,
            particle: self.particle - before.particle,
            sums: self.sums - before.sums,
            rebuild: self.rebuild - before.rebuild,
            steps: self.steps - before.steps,
            fused_steps: self.fused_steps - before.fused_steps,
            team: self.team.minus(before.team),
        }
    }
}

/// A step's time split by phase (µs a step, over all systems), as the engine timed it.
#[derive(Debug, serde::Serialize)]
pub struct PhaseSplit {
    pub force_us: f64,
    pub particle_us: f64,
    pub sums_us: f64,
    pub rebuild_us: f64,
    /// The share of the steps whose force pass was fused with the particle pass (0 to 1).
    pub fused_share: f64,
    /// `TeamTimes` a step (µs, summed over threads; chunks).
    pub team_work_us: [f64; 2],
    pub team_wait_us: [f64; 2],
    pub team_late_us: f64,
    pub taken_over: f64,
    pub sleeps: f64,
}

impl PhaseSplit {
    /// `t` over `steps` steps (of the whole batch: a batch's times add its systems').
    pub fn per_step(t: PhaseTimes, steps: u64) -> Self {
        let us = |s: f64| 1e6 * s / steps as f64;
        PhaseSplit {
            force_us: us(t.force),
            particle_us: us(t.particle),
            sums_us: us(t.sums),
            rebuild_us: us(t.rebuild),
            fused_share: match t.steps {
                0 => 0.0,
                n => t.fused_steps as f64 / n as f64,
            },
            team_work_us: t.team.work.map(us),
            team_wait_us: t.team.wait.map(us),
            team_late_us: us(t.team.late),
            taken_over: t.team.taken_over as f64 / steps as f64,
            sleeps: t.team.sleeps as f64 / steps as f64,
        }
    }

    /// The name of the first pass: the force pass, or the force and particle pass where they ran
    /// as one (a fused step times both together, so the line must not call it a force pass).
    fn first_pass(&self) -> String {
        match self.fused_share {
            s if s <= 0.0 => "force pass".into(),
            s if s >= 1.0 => "force and particle pass (one, fused)".into(),
            s => format!(
                "force pass (with the particle pass, fused, on {:.0} % of steps)",
                100.0 * s
            ),
        }
    }

    /// One line for a report: µs a step and share of the timed phases.
    pub fn line(&self) -> String {
        let rest = match self.fused_share >= 1.0 {
            true => "step's end",
            false => "particle pass",
        };
        let first = self.first_pass();
        let parts = [
            (first.as_str(), self.force_us),
            (rest, self.particle_us),
            ("sums", self.sums_us),
            ("rebuilds", self.rebuild_us),
        ];
        let total: f64 = parts
            .iter()
            .map(|p| p.1)
            .sum::<f64>()
            .max(f64::MIN_POSITIVE);
        let each: Vec<String> = parts
            .iter()
            .map(|(name, us)| format!("{name} {us:.1} µs ({:.1} %)", 100.0 * us / total))
            .collect();
        format!("step split: {}", each.join(", "))
    }

    /// Where the threads spent the passes, for an engine of several threads (µs a step, summed
    /// over threads).
    pub fn team_line(&self) -> String {
        let (w, x) = (self.team_work_us, self.team_wait_us);
        format!(
            "threads in the passes: {} work {:.1} µs, wait {:.1} µs; particle pass work {:.1} µs, wait {:.1} µs; late {:.1} µs; {:.1} chunks taken over, {:.2} waits slept a step",
            self.first_pass(), w[0], x[0], w[1], x[1], self.team_late_us, self.taken_over, self.sleeps
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn split(steps: u64, fused_steps: u64) -> PhaseSplit {
        let t = PhaseTimes {
            force: 1e-3,
            particle: 1e-4,
            steps,
            fused_steps,
            ..Default::default()
        };
        PhaseSplit::per_step(t, steps)
    }

    #[test]
    fn a_fused_step_is_not_called_a_force_pass() {
        let all = split(10, 10).line();
        assert!(
            all.starts_with("step split: force and particle pass (one, fused) 100.0 µs"),
            "{all}"
        );
        assert!(all.contains("step's end 10.0 µs"), "{all}");
        let none = split(10, 0).line();
        assert!(
            none.starts_with("step split: force pass 100.0 µs"),
            "{none}"
        );
        assert!(none.contains("particle pass 10.0 µs"), "{none}");
        let some = split(10, 4).team_line();
        assert!(some.contains("fused, on 40 % of steps"), "{some}");
    }
}
