//! GPIO buttons (`[[control.gpio]]`) through the Linux GPIO character
//! device: the lines are requested as inputs with edge events (the v2 uAPI,
//! `GPIO_V2_GET_LINE_IOCTL` via libc), and each press becomes the line's
//! action on the control channel. The edges come through `EdgeSource`, so
//! the press logic (`Buttons`) is tested without hardware.

use std::fs::File;
use std::io::{self, Read};
use std::os::fd::{AsRawFd, FromRawFd};
use std::path::PathBuf;

use crossbeam_channel::Sender;

use crate::output::Action;

/// One edge on one line: `active` when it went to the active (pressed) level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Edge {
    pub line: u32,
    pub active: bool,
    pub t_ns: u64,
}

/// Where edges come from (a GPIO line request, or a test's list).
pub trait EdgeSource {
    /// The next edge, waiting for it; None when the source has ended.
    fn next_edge(&mut self) -> io::Result<Option<Edge>>;
}

/// Presses closer than this to the previous press of the same line are
/// contact bounce, not a second press.
pub const DEBOUNCE_NS: u64 = 50_000_000;

/// The lines of one chip and their actions.
pub struct Buttons {
    lines: Vec<(u32, Action, Option<u64>)>,
}

impl Buttons {
    pub fn new(lines: impl IntoIterator<Item = (u32, Action)>) -> Self {
        Buttons {
            lines: lines.into_iter().map(|(l, a)| (l, a, None)).collect(),
        }
    }

    /// The action of a press, if `e` is one (released lines, bounces and
    /// lines not configured give none).
    pub fn on_edge(&mut self, e: Edge) -> Option<Action> {
        let (_, action, last) = self.lines.iter_mut().find(|(l, _, _)| *l == e.line)?;
        if !e.active {
            return None;
        }
        if last.is_some_and(|t| e.t_ns.saturating_sub(t) < DEBOUNCE_NS) {
            return None;
        }
        *last = Some(e.t_ns);
        Some(*action)
    }

    /// Sends each press's action until the source ends or the runtime is gone.
    pub fn follow(&mut self, src: &mut dyn EdgeSource, tx: &Sender<Action>, name: &str) {
        loop {
            match src.next_edge() {
                Ok(Some(e)) => {
                    if let Some(a) = self.on_edge(e)
                        && tx.try_send(a).is_err()
                        && tx.is_full()
                    {
                        crate::log::warning!(
                            "{name}: line {}: too many actions waiting; press dropped",
                            e.line
                        );
                    }
                }
                Ok(None) => return,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => {
                    crate::log::warning!("{name}: {e}; the buttons are off");
                    return;
                }
            }
        }
    }
}

// The kernel's v2 uAPI (include/uapi/linux/gpio.h).
const GPIO_V2_LINES_MAX: usize = 64;
const GPIO_V2_LINE_NUM_ATTRS_MAX: usize = 10;
const GPIO_V2_LINE_FLAG_ACTIVE_LOW: u64 = 1 << 1;
const GPIO_V2_LINE_FLAG_INPUT: u64 = 1 << 2;
const GPIO_V2_LINE_FLAG_EDGE_RISING: u64 = 1 << 4;
const GPIO_V2_LINE_FLAG_EDGE_FALLING: u64 = 1 << 5;
const GPIO_V2_LINE_FLAG_BIAS_PULL_UP: u64 = 1 << 8;
const GPIO_V2_LINE_EVENT_RISING_EDGE: u32 = 1;

#[repr(C)]
#[derive(Clone, Copy)]
struct LineAttribute {
    id: u32,
    padding: u32,
    value: u64,
}

#[repr(C)]
#[derive(Clone, Copy)]
struct LineConfigAttribute {
    attr: LineAttribute,
    mask: u64,
}

#[repr(C)]
struct LineConfig {
    flags: u64,
    num_attrs: u32,
    padding: [u32; 5],
    attrs: [LineConfigAttribute; GPIO_V2_LINE_NUM_ATTRS_MAX],
}

#[repr(C)]
struct LineRequest {
    offsets: [u32; GPIO_V2_LINES_MAX],
    consumer: [u8; 32],
    config: LineConfig,
    num_lines: u32,
    event_buffer_size: u32,
    padding: [u32; 5],
    fd: i32,
}

#[repr(C)]
#[derive(Default)]
struct LineEvent {
    timestamp_ns: u64,
    id: u32,
    offset: u32,
    seqno: u32,
    line_seqno: u32,
    padding: [u32; 6],
}

/// `_IOWR(0xB4, 0x07, struct gpio_v2_line_request)`.
const GPIO_V2_GET_LINE_IOCTL: u64 =
    (3 << 30) | ((std::mem::size_of::<LineRequest>() as u64) << 16) | (0xB4 << 8) | 0x07;

/// Lines of one GPIO chip requested as inputs with events on both edges.
pub struct GpioLines {
    events: File,
    pub name: String,
}

impl GpioLines {
    /// Requests `lines` of `/dev/gpiochip<chip>` (active low: pressed pulls
    /// the line down; those lines get the pull-up bias).
    pub fn open(chip: u32, lines: &[(u32, bool)]) -> Result<GpioLines, String> {
        let path = PathBuf::from(format!("/dev/gpiochip{chip}"));
        let name = path.display().to_string();
        if lines.is_empty() || lines.len() > GPIO_V2_LINES_MAX {
            return Err(format!(
                "{name}: 1 to {GPIO_V2_LINES_MAX} lines, got {}",
                lines.len()
            ));
        }
        let dev = File::open(&path).map_err(|e| format!("{name}: cannot open: {e}"))?;
        let zero_attr = LineConfigAttribute {
            attr: LineAttribute {
                id: 0,
                padding: 0,
                value: 0,
            },
            mask: 0,
        };
        let mut req = LineRequest {
            offsets: [0; GPIO_V2_LINES_MAX],
            consumer: [0; 32],
            config: LineConfig {
                flags: GPIO_V2_LINE_FLAG_INPUT
                    | GPIO_V2_LINE_FLAG_EDGE_RISING
                    | GPIO_V2_LINE_FLAG_EDGE_FALLING,
                num_attrs: 0,
                padding: [0; 5],
                attrs: [zero_attr; GPIO_V2_LINE_NUM_ATTRS_MAX],
            },
            num_lines: lines.len() as u32,
            event_buffer_size: 0,
            padding: [0; 5],
            fd: -1,
        };
        req.consumer[..6].copy_from_slice(b"egonav");
        let mut low_mask = 0u64;
        for (i, &(line, low)) in lines.iter().enumerate() {
            req.offsets[i] = line;
            if low {
                low_mask |= 1 << i;
            }
        }
        if low_mask != 0 {
            // Attribute 1 (GPIO_V2_LINE_ATTR_ID_FLAGS): other flags for the active-low lines.
            req.config.attrs[0] = LineConfigAttribute {
                attr: LineAttribute {
                    id: 1,
                    padding: 0,
                    value: req.config.flags
                        | GPIO_V2_LINE_FLAG_ACTIVE_LOW
                        | GPIO_V2_LINE_FLAG_BIAS_PULL_UP,
                },
                mask: low_mask,
            };
            req.config.num_attrs = 1;
        }
        // SAFETY: `req` is the kernel's struct gpio_v2_line_request (its size
        // is in the ioctl number and checked by a test), valid for the call.
        let r = unsafe {
            libc::ioctl(
                dev.as_raw_fd(),
                GPIO_V2_GET_LINE_IOCTL as _,
                &mut req as *mut LineRequest,
            )
        };
        if r < 0 || req.fd < 0 {
            let e = io::Error::last_os_error();
            return Err(format!(
                "{name}: cannot request lines {:?}: {e}",
                offsets(lines)
            ));
        }
        // SAFETY: the kernel gave us this new descriptor; we own it now.
        let events = unsafe { File::from_raw_fd(req.fd) };
        Ok(GpioLines { events, name })
    }
}

fn offsets(lines: &[(u32, bool)]) -> Vec<u32> {
    lines.iter().map(|l| l.0).collect()
}

impl EdgeSource for GpioLines {
    fn next_edge(&mut self) -> io::Result<Option<Edge>> {
        let mut buf = [0u8; std::mem::size_of::<LineEvent>()];
        match self.events.read(&mut buf)? {
            0 => Ok(None),
            n if n == buf.len() => {
                let u32_at =
                    |i: usize| u32::from_ne_bytes([buf[i], buf[i + 1], buf[i + 2], buf[i + 3]]);
                let t_ns = u64::from_ne_bytes(buf[..8].try_into().unwrap_or([0; 8]));
                Ok(Some(Edge {
                    line: u32_at(12),
                    active: u32_at(8) == GPIO_V2_LINE_EVENT_RISING_EDGE,
                    t_ns,
                }))
            }
            n => Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("a line event of {n} bytes"),
            )),
        }
    }
}

/// Starts a thread per chip of `[[control.gpio]]`, each sending its
/// presses on `tx`; a chip that cannot be opened is said once and left out.
pub fn start(cfg: &crate::output::ControlConfig, tx: &Sender<Action>) {
    let mut chips: Vec<u32> = cfg.buttons().map(|b| b.0).collect();
    chips.sort_unstable();
    chips.dedup();
    for chip in chips {
        let mine: Vec<_> = cfg.buttons().filter(|b| b.0 == chip).collect();
        let lines: Vec<_> = mine.iter().map(|b| (b.1, b.2)).collect();
        let mut src = match GpioLines::open(chip, &lines) {
            Ok(s) => s,
            Err(e) => {
                crate::log::warning!("control: {e}; running without those buttons");
                continue;
            }
        };
        let mut buttons = Buttons::new(mine.iter().map(|b| (b.1, b.3)));
        let tx = tx.clone();
        let spawned = std::thread::Builder::new()
            .name("egonav-gpio".into())
            .spawn(move || {
                let name = src.name.clone();
                buttons.follow(&mut src, &tx, &name)
            });
        if let Err(e) = spawned {
            crate::log::warning!("control: gpiochip{chip}: cannot start its thread: {e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Script(std::vec::IntoIter<Edge>);

    impl EdgeSource for Script {
        fn next_edge(&mut self) -> io::Result<Option<Edge>> {
            Ok(self.0.next())
        }
    }

    fn edge(line: u32, active: bool, ms: u64) -> Edge {
        Edge {
            line,
            active,
            t_ns: ms * 1_000_000,
        }
    }

    #[test]
    fn presses_become_their_lines_actions_without_bounces_or_releases() {
        let mut b = Buttons::new([(17, Action::TogglePause), (27, Action::Repeat)]);
        let edges = vec![
            edge(17, true, 0),
            edge(17, false, 10),
            edge(17, true, 20), // bounce
            edge(17, false, 30),
            edge(5, true, 40), // not a button
            edge(27, true, 100),
            edge(27, false, 200),
            edge(17, true, 300),
        ];
        let (tx, rx) = crossbeam_channel::bounded(8);
        b.follow(&mut Script(edges.into_iter()), &tx, "test");
        let got: Vec<_> = rx.try_iter().collect();
        assert_eq!(
            got,
            vec![Action::TogglePause, Action::Repeat, Action::TogglePause]
        );
    }

    #[test]
    fn the_uapi_structs_have_the_kernels_sizes() {
        assert_eq!(std::mem::size_of::<LineAttribute>(), 16);
        assert_eq!(std::mem::size_of::<LineConfigAttribute>(), 24);
        assert_eq!(std::mem::size_of::<LineConfig>(), 272);
        assert_eq!(std::mem::size_of::<LineRequest>(), 592);
        assert_eq!(std::mem::size_of::<LineEvent>(), 48);
        assert_eq!(GPIO_V2_GET_LINE_IOCTL, 0xC250_B407);
    }

    #[test]
    fn a_chip_that_is_not_there_is_one_line_naming_it() {
        let e = GpioLines::open(63, &[(1, true)]).err().unwrap();
        assert!(e.starts_with("/dev/gpiochip63: cannot open"), "{e}");
    }
}
