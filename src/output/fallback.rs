//! Output fallback: a standby safety channel (haptics or audio the wearer
//! turned off) runs its renderer on every cue but plays nothing, so when
//! the other channel fails it takes over in the current state at once,
//! a STOP or FAIL included. `fanout::Outputs` decides when; this holds the
//! quiet devices it renders into meanwhile, and the phrases it says.

use std::io;

use crate::frame::Micros;
use crate::output::{AudioOut, MotorOut};

/// What speech says once when a safety channel fails.
pub(crate) const HAPTICS_TO_SOUND: &str = "haptics failed, using sound";
pub(crate) const SOUND_TO_HAPTICS: &str = "sound failed, using haptics";
pub(crate) const HAPTICS_GONE: &str = "haptics failed";
pub(crate) const SOUND_GONE: &str = "sound failed";
pub(crate) const BOTH_GONE: &str = "haptics and sound failed";

/// Silence for a standby audio channel, written in blocks of this many samples.
static SILENCE: [i16; 1024] = [0; 1024];

/// The audio device as a standby renders into it: the same number of
/// samples, all zero, so the device (or WAV file) keeps time and the
/// hand-over is seamless.
pub(crate) struct AudioGate<'a> {
    pub out: &'a mut dyn AudioOut,
    pub standby: bool,
}

impl AudioOut for AudioGate<'_> {
    fn write(&mut self, stereo: &[i16]) -> io::Result<()> {
        if !self.standby {
            return self.out.write(stereo);
        }
        let mut left = stereo.len();
        while left > 0 {
            let n = left.min(SILENCE.len());
            self.out.write(&SILENCE[..n])?;
            left -= n;
        }
        Ok(())
    }
    fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// The motors as a standby renders into them: untouched (off).
pub(crate) struct MotorGate<'a> {
    pub out: &'a mut dyn MotorOut,
    pub standby: bool,
}

impl MotorOut for MotorGate<'_> {
    fn set(&mut self, t_us: Micros, levels: &[f32]) -> io::Result<()> {
        if self.standby {
            return Ok(());
        }
        self.out.set(t_us, levels)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}
