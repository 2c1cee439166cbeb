//! Live sound through a player program reading raw PCM on stdin (e.g.
//! `aplay -q -t raw -f S16_LE -c 2 -r 16000`, which plays on the board's ALSA
//! device), fed by its own thread.
//!
//! The predict thread copies each block into a fixed-size message and
//! `try_send`s it into a bounded channel: it never waits for the device or
//! allocates; when the player falls behind, blocks are dropped and counted
//! (a gap in the beacon is better than a late STOP).

use std::io::{self, Write};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;

use crossbeam_channel::{Sender, TrySendError};

use crate::output::AudioOut;

/// Interleaved samples per message (256 stereo frames, 16 ms at 16 kHz).
pub(super) const CHUNK: usize = 512;
/// Messages queued: about 0.5 s at 16 kHz.
pub(super) const QUEUE: usize = 32;

/// One fixed-size block of interleaved samples (also the ALSA sink's message).
pub(super) struct Chunk {
    pub(super) len: usize,
    pub(super) s: [i16; CHUNK],
}

/// Copies `stereo` into blocks and queues them without waiting; a block that
/// finds the queue full (or the feeding thread gone) is dropped and counted.
pub(super) fn queue_blocks(tx: &Sender<Chunk>, stereo: &[i16], dropped: &AtomicU64) {
    for part in stereo.chunks(CHUNK) {
        let mut c = Chunk {
            len: part.len(),
            s: [0; CHUNK],
        };
        c.s[..part.len()].copy_from_slice(part);
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(c) {
            dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

pub struct PipePlayer {
    tx: Option<Sender<Chunk>>,
    thread: Option<JoinHandle<()>>,
    dropped: Arc<AtomicU64>,
}

impl PipePlayer {
    /// Starts `argv[0]` with the rest as arguments, and the thread feeding it.
    pub fn spawn(argv: &[String]) -> io::Result<Self> {
        let (prog, args) = argv
            .split_first()
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "empty player command"))?;
        let mut child: Child = Command::new(prog)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .spawn()
            .map_err(|e| io::Error::new(e.kind(), format!("{prog}: {e}")))?;
        let mut stdin = child.stdin.take().expect("piped stdin");
        let (tx, rx) = crossbeam_channel::bounded::<Chunk>(QUEUE);
        let thread = std::thread::Builder::new()
            .name("egonav-audio".into())
            .spawn(move || {
                let mut bytes = [0u8; 2 * CHUNK];
                while let Ok(c) = rx.recv() {
                    for (b, s) in bytes.chunks_exact_mut(2).zip(&c.s[..c.len]) {
                        b.copy_from_slice(&s.to_le_bytes());
                    }
                    if stdin.write_all(&bytes[..2 * c.len]).is_err() {
                        break;
                    }
                }
                drop(stdin);
                let _ = child.wait();
            })?;
        Ok(PipePlayer {
            tx: Some(tx),
            thread: Some(thread),
            dropped: Arc::new(AtomicU64::new(0)),
        })
    }

    /// Sample blocks dropped because the player was behind (or gone).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl AudioOut for PipePlayer {
    fn write(&mut self, stereo: &[i16]) -> io::Result<()> {
        if let Some(tx) = &self.tx {
            queue_blocks(tx, stereo, &self.dropped);
        }
        Ok(())
    }
}

impl Drop for PipePlayer {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
