//! Other people's motion ahead: the small interface between whatever
//! forecasts a tracked person (constant velocity now, a learned forecaster
//! later) and the guide that plans around them. It sits below both `guide`
//! and `predict` and imports nothing of the crate, so either side may
//! implement or consume it without importing the other; forecasts reach the
//! guide as plain data (`PersonForecast`).
//!
//! Positions are metres on the walking plane (x right, z forward in the
//! world-stable SLAM orientation), relative to the wearer's position when
//! the forecast is made: the wearer's own metric displacement is not known
//! under a SLAM scale error, and nothing here needs it.

/// Steps of a person's forecast.
pub const FORECAST_STEPS: usize = 10;
/// Time between forecast steps, seconds (10 × 0.4 s = 4 s ahead).
pub const FORECAST_DT_S: f32 = 0.4;
/// Ground history a forecaster may read, samples: 3 s at up to 60 frames a
/// second (the highest camera rate a profile may set).
pub const HISTORY: usize = 180;

/// One ground sample of a track: frame time (µs) and position relative to
/// the wearer at that frame (metres, world-stable orientation).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GroundSample {
    pub t_us: u64,
    pub rel: [f32; 2],
}

/// What the people model knows of one person now.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackEstimate {
    pub id: u32,
    /// Position relative to the wearer now, metres.
    pub pos: [f32; 2],
    /// Ground velocity, metres per second.
    pub vel: [f32; 2],
    /// Standard deviation of the position (larger axis), metres.
    pub pos_sd: f32,
    /// Standard deviation of the velocity (larger axis), metres per second.
    pub vel_sd: f32,
    /// Seconds since the person was last seen (0: on this frame).
    pub unseen_s: f32,
}

/// A person's forecast: positions relative to the wearer's position now at
/// `(k + 1) * FORECAST_DT_S` seconds ahead, each with a standard deviation
/// that grows with time.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PersonForecast {
    pub id: u32,
    /// Position now and its standard deviation (step 0 of the rollouts).
    pub now: [f32; 2],
    pub now_sd: f32,
    pub at: [[f32; 2]; FORECAST_STEPS],
    pub sd: [f32; FORECAST_STEPS],
}

impl PersonForecast {
    /// Position and standard deviation at `t` seconds ahead, interpolated
    /// between steps (held after the last).
    pub fn at_time(&self, t: f32) -> ([f32; 2], f32) {
        let x = (t / FORECAST_DT_S).max(0.0);
        let k = x.floor() as usize;
        let f = x - k as f32;
        let point = |i: usize| {
            if i == 0 {
                (self.now, self.now_sd)
            } else {
                let j = (i - 1).min(FORECAST_STEPS - 1);
                (self.at[j], self.sd[j])
            }
        };
        if k >= FORECAST_STEPS {
            return point(FORECAST_STEPS);
        }
        let ((a, sa), (b, sb)) = (point(k), point(k + 1));
        (
            [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])],
            sa + f * (sb - sa),
        )
    }
}

/// The wearer on this frame, as a forecaster of the others sees them:
/// people react to the wearer, and a forecaster that keeps score of its
/// forecasts needs the frame the histories are drawn in.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Wearer {
    /// Frame time, µs.
    pub t_us: u64,
    /// The wearer's velocity now (the guide's response model), m/s.
    pub vel: [f32; 2],
    /// The velocity the last cue asked of the wearer (the planner's chosen
    /// candidate; the wearer's own way without a goal), m/s.
    pub plan: [f32; 2],
    /// The wearer's dead-reckoned position since start-up, metres: a
    /// history's `rel` plus `odo` is a ground position that stays put from
    /// frame to frame.
    pub odo: [f32; 2],
}

/// Forecasts one tracked person from its estimate and ground history
/// (oldest first). Implementations must not allocate: this runs per track
/// per frame on the predict thread. `&mut self`: a forecaster may keep
/// score of its past forecasts per track.
pub trait Forecast {
    fn name(&self) -> &'static str;
    fn forecast(
        &mut self,
        wearer: &Wearer,
        now: &TrackEstimate,
        history: &[GroundSample],
        out: &mut PersonForecast,
    );
}

/// Constant velocity: the estimate carried on, its uncertainty growing with
/// the velocity's.
#[derive(Clone, Copy, Debug, Default)]
pub struct ConstantVelocity;

impl Forecast for ConstantVelocity {
    fn name(&self) -> &'static str {
        "constant velocity"
    }

    fn forecast(
        &mut self,
        _wearer: &Wearer,
        now: &TrackEstimate,
        _history: &[GroundSample],
        out: &mut PersonForecast,
    ) {
        out.id = now.id;
        out.now = now.pos;
        out.now_sd = now.pos_sd;
        for (k, (at, sd)) in out.at.iter_mut().zip(out.sd.iter_mut()).enumerate() {
            let t = (k + 1) as f32 * FORECAST_DT_S;
            *at = [now.pos[0] + now.vel[0] * t, now.pos[1] + now.vel[1] * t];
            *sd = now.pos_sd.hypot(now.vel_sd * t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_velocity_carries_the_estimate_on_with_growing_uncertainty() {
        let e = TrackEstimate {
            id: 3,
            pos: [1.0, 4.0],
            vel: [0.0, -1.0],
            pos_sd: 0.1,
            vel_sd: 0.2,
            unseen_s: 0.0,
        };
        let mut f = PersonForecast::default();
        ConstantVelocity.forecast(&Wearer::default(), &e, &[], &mut f);
        assert_eq!(f.id, 3);
        let (p, sd) = f.at_time(2.0);
        assert!(
            (p[1] - 2.0).abs() < 1e-5 && (p[0] - 1.0).abs() < 1e-5,
            "{p:?}"
        );
        assert!((sd - 0.1f32.hypot(0.4)).abs() < 1e-5, "{sd}");
        let (p0, sd0) = f.at_time(0.0);
        assert_eq!((p0, sd0), ([1.0, 4.0], 0.1));
        // Interpolated between steps, and held after the last.
        let (p, _) = f.at_time(0.2);
        assert!((p[1] - 3.8).abs() < 1e-5, "{p:?}");
        let (p, _) = f.at_time(100.0);
        assert!((p[1] - 0.0).abs() < 1e-4, "{p:?}");
    }
}
