//! The sim clock: a tick counter at the fixed physics step. Time is injected:
//! nothing below `main` reads the wall clock to drive the loop.

/// Simulated time, counted in fixed steps (exact, no float drift).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimClock {
    step_s: f64,
    ticks: u64,
}

impl SimClock {
    pub fn new(step_s: f64) -> SimClock {
        SimClock { step_s, ticks: 0 }
    }
    pub fn step_s(&self) -> f64 {
        self.step_s
    }
    pub fn ticks(&self) -> u64 {
        self.ticks
    }
    pub fn now_s(&self) -> f64 {
        self.ticks as f64 * self.step_s
    }
    pub fn advance(&mut self) {
        self.ticks += 1;
    }
}
