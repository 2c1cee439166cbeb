//! Live sound straight to an ALSA PCM device (cargo feature `alsa`,
//! `[output.audio] device`), so a board needs no player program to install,
//! start and watch: the runtime opens the device itself, and a device that is
//! missing, busy or cannot play S16_LE interleaved stereo at the configured
//! rate is one clear line at start-up naming it (the caller then runs without
//! sound rather than not at all).
//!
//! Fed exactly like the player sink (`player.rs`, whose blocks and queue it
//! shares): the predict thread copies each block into a fixed-size message
//! and `try_send`s it into a bounded channel, so it never waits for the
//! device or allocates; blocks that find the queue full are dropped and
//! counted. A thread of its own writes them to the device.
//!
//! The device is opened non-blocking (a busy device fails the open instead of
//! hanging start-up; the writer waits with `snd_pcm_wait`). Sound arrives in
//! bursts, one per frame, so playback starts only once `START_US` is queued,
//! which rides out a late frame; an underrun is recovered and counted.

use std::ffi::CString;
use std::fmt::Display;
use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use alsa::pcm::{Access, Format, HwParams, PCM};
use alsa::{Direction, Output, ValueOr};
use crossbeam_channel::Sender;

use super::player::{CHUNK, Chunk, QUEUE, queue_blocks};
use crate::output::AudioOut;

/// Device buffer: room for a few frames' bursts of sound.
const BUFFER_US: u32 = 300_000;
const PERIOD_US: u32 = 20_000;
/// Sound queued before playback starts (about two frames at 15 Hz): the
/// latency of a cue, traded against gaps when a frame is late.
const START_US: u32 = 150_000;

pub struct AlsaSink {
    tx: Option<Sender<Chunk>>,
    thread: Option<JoinHandle<()>>,
    dropped: Arc<AtomicU64>,
    underruns: Arc<AtomicU64>,
}

impl AlsaSink {
    /// Opens PCM `device` (e.g. `default`, `plughw:CARD=Device`) for S16_LE
    /// interleaved stereo at `sample_rate` and starts the thread feeding it.
    /// Any failure is one line naming the device.
    pub fn open(device: &str, sample_rate: u32) -> io::Result<Self> {
        // alsa-lib prints its reasons on stderr; take them into the one line
        // instead (the handler stays on this thread, for its alsa-lib calls only).
        let lib = Output::local_error_handler().ok();
        let fail = |what: &str, e: &dyn Display| {
            let said = lib.as_ref().map(|o| o.borrow().to_string());
            let said: Vec<&str> = said.iter().flat_map(|t| t.lines()).collect();
            let said = if said.is_empty() {
                String::new()
            } else {
                format!(" [alsa-lib: {}]", said.join("; "))
            };
            io::Error::other(format!("ALSA device \"{device}\": {what}: {e}{said}"))
        };
        let name = CString::new(device).map_err(|e| fail("bad name", &e))?;
        let pcm =
            PCM::open(&name, Direction::Playback, true).map_err(|e| fail("cannot open", &e))?;
        let buffer = configure(&pcm, sample_rate).map_err(|e| {
            fail(
                &format!("cannot play S16_LE stereo at {sample_rate} Hz"),
                &e,
            )
        })?;
        let (tx, rx) = crossbeam_channel::bounded::<Chunk>(QUEUE);
        let underruns = Arc::new(AtomicU64::new(0));
        let xruns = underruns.clone();
        let thread = std::thread::Builder::new()
            .name("egonav-alsa".into())
            .spawn(move || {
                let io = pcm.io_bytes();
                let mut bytes = [0u8; 2 * CHUNK];
                while let Ok(c) = rx.recv() {
                    for (b, s) in bytes.chunks_exact_mut(2).zip(&c.s[..c.len]) {
                        b.copy_from_slice(&s.to_le_bytes());
                    }
                    let mut rest = &bytes[..2 * c.len];
                    while !rest.is_empty() {
                        match io.writei(rest) {
                            // Frames of 2 channels x 2 bytes.
                            Ok(frames) => rest = &rest[(4 * frames).min(rest.len())..],
                            Err(e) if e.errno() == libc::EAGAIN => {
                                let _ = pcm.wait(Some(100));
                            }
                            Err(e) => {
                                // Underrun or suspend: recover and go on; else
                                // give up (later blocks count as dropped).
                                xruns.fetch_add(1, Ordering::Relaxed);
                                if pcm.try_recover(e, true).is_err() {
                                    return;
                                }
                            }
                        }
                    }
                }
                // Non-blocking, so drain returns at once: let the queue play out.
                let _ = pcm.drain();
                if let Ok(left) = pcm.delay() {
                    let left = left.clamp(0, buffer) as u64;
                    std::thread::sleep(Duration::from_micros(
                        left * 1_000_000 / sample_rate as u64,
                    ));
                }
            })?;
        Ok(AlsaSink {
            tx: Some(tx),
            thread: Some(thread),
            dropped: Arc::new(AtomicU64::new(0)),
            underruns,
        })
    }

    /// Sample blocks dropped because the device was behind (or gone).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Times the device ran dry (or failed) and was recovered.
    pub fn underruns(&self) -> u64 {
        self.underruns.load(Ordering::Relaxed)
    }
}

/// S16_LE interleaved stereo at `rate` (exactly: `plug` devices convert),
/// a short buffer, playback from `START_US` queued. Returns the buffer in frames.
fn configure(pcm: &PCM, rate: u32) -> alsa::Result<alsa::pcm::Frames> {
    let hw = HwParams::any(pcm)?;
    hw.set_access(Access::RWInterleaved)?;
    hw.set_format(Format::S16LE)?;
    hw.set_channels(2)?;
    hw.set_rate(rate, ValueOr::Nearest)?;
    hw.set_buffer_time_near(BUFFER_US, ValueOr::Nearest)?;
    hw.set_period_time_near(PERIOD_US, ValueOr::Nearest)?;
    pcm.hw_params(&hw)?;
    let buffer = hw.get_buffer_size()?;
    let sw = pcm.sw_params_current()?;
    let start = (rate as u64 * START_US as u64 / 1_000_000) as alsa::pcm::Frames;
    sw.set_start_threshold(start.min(buffer))?;
    pcm.sw_params(&sw)?;
    Ok(buffer)
}

impl AudioOut for AlsaSink {
    fn write(&mut self, stereo: &[i16]) -> io::Result<()> {
        if let Some(tx) = &self.tx {
            queue_blocks(tx, stereo, &self.dropped);
        }
        Ok(())
    }
}

impl Drop for AlsaSink {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
