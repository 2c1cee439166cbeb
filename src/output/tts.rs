//! Text to speech through a command named in the config (e.g. `espeak-ng`),
//! run on its own thread. The predict thread only `try_send`s a `&'static str`
//! into a bounded channel, so it never blocks, waits for a process or
//! allocates; a full queue drops the phrase and counts it. An interrupting
//! phrase (STOP) kills the utterance in progress.

use std::io;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, TrySendError};

use crate::frame::Micros;
use crate::output::SpeechOut;

const QUEUE: usize = 4;

struct Say {
    phrase: &'static str,
    interrupt: bool,
}

pub struct SpeechCommand {
    tx: Option<Sender<Say>>,
    thread: Option<JoinHandle<()>>,
    dropped: Arc<AtomicU64>,
}

impl SpeechCommand {
    /// Starts the speaking thread; `command` gets `args` then the phrase.
    pub fn spawn(command: &str, args: &[String]) -> io::Result<Self> {
        let (tx, rx) = crossbeam_channel::bounded::<Say>(QUEUE);
        let (cmd, args) = (command.to_owned(), args.to_vec());
        let dropped = Arc::new(AtomicU64::new(0));
        let thread = std::thread::Builder::new()
            .name("egonav-speech".into())
            .spawn(move || speak_loop(&cmd, &args, &rx))?;
        Ok(SpeechCommand {
            tx: Some(tx),
            thread: Some(thread),
            dropped,
        })
    }
}

fn speak_loop(cmd: &str, args: &[String], rx: &Receiver<Say>) {
    let mut child: Option<Child> = None;
    while let Ok(say) = rx.recv() {
        if let Some(mut c) = child.take() {
            if say.interrupt {
                let _ = c.kill();
            }
            let _ = c.wait();
        }
        child = Command::new(cmd)
            .args(args)
            .arg(say.phrase)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .ok();
    }
    if let Some(mut c) = child {
        let _ = c.wait();
    }
}

impl SpeechOut for SpeechCommand {
    fn say(&mut self, _t_us: Micros, phrase: &'static str, interrupt: bool) -> io::Result<()> {
        if let Some(tx) = &self.tx {
            match tx.try_send(Say { phrase, interrupt }) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        Ok(())
    }
}

impl Drop for SpeechCommand {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
