//! The cue sink of the closed loop: what the simulated wearer perceives (the
//! state and the beacon's live bearing) and what the outcome report needs
//! (every event, and each STOP with the hazard view right after it, as the
//! replay summary keeps them).
//!
//! Shared through `Rc<RefCell<_>>` because the pipeline owns its sink while
//! the loop must read it between frames; the simulation is single-threaded.

use std::cell::RefCell;
use std::io;
use std::rc::Rc;

use crate::frame::Micros;
use crate::guide::{CueEvent, CueState, Guide};
use crate::output::CueSink;
use crate::output::fanout::StopRecord;

#[derive(Debug, Default)]
pub struct Perceived {
    pub state: Option<CueState>,
    /// Live bearing of the beacon, degrees, positive right (directional states).
    pub bearing_deg: Option<f32>,
    pub events: Vec<(Micros, CueState)>,
    pub stops: Vec<StopRecord>,
    unfilled: usize,
}

/// The sink handed to the pipeline; the loop keeps a clone of the cell.
#[derive(Clone, Default)]
pub struct PerceiveSink(pub Rc<RefCell<Perceived>>);

impl CueSink for PerceiveSink {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        let mut p = self.0.borrow_mut();
        p.state = Some(ev.state);
        p.events.push((ev.t_us, ev.state));
        if ev.state == CueState::Stop {
            p.stops.push(StopRecord {
                t_us: ev.t_us,
                reason: ev.reason,
                hazard: None,
            });
            p.unfilled += 1;
        }
        Ok(())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }

    fn advance(&mut self, _now: Micros, guide: &Guide) -> io::Result<()> {
        let mut p = self.0.borrow_mut();
        p.state = Some(guide.state());
        p.bearing_deg = guide.bearing_deg();
        // The hazard view right after the STOP, as `Outputs` records it.
        let n = p.stops.len();
        for k in n - p.unfilled.min(n)..n {
            p.stops[k].hazard = Some(guide.hazard());
        }
        p.unfilled = 0;
        Ok(())
    }
}
