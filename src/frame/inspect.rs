//! `egonav inspect`: a recording's header, frame count, duration, rate and
//! the validator's verdicts, read once through the same codec and checks the
//! runtime uses. It reads only `frame`; nothing here runs the pipeline.

use std::fmt;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use crate::frame::codec::{CodecError, Header, RecordingReader};
use crate::frame::validate::{InputConfig, Validator};
use crate::frame::{Camera, Frame};

/// Problems listed in full; the rest are counted.
const LISTED: usize = 10;

/// What `inspect` found.
pub struct Inspection {
    pub header: Header,
    pub frames: u64,
    pub(crate) duration_s: f64,
    pub rejected: u64,
    pub degraded: u64,
    /// The first problems, one line each.
    pub problems: Vec<String>,
    /// Where the recording is damaged part-way, if it is.
    pub damage: Option<CodecError>,
}

/// `inspect` on a recording file; a file that cannot be opened or has no
/// valid header is one line.
pub fn inspect_file(
    path: &Path,
    camera: &Camera,
    input: &InputConfig,
) -> Result<Inspection, String> {
    let file = File::open(path).map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
    let reader = RecordingReader::open(BufReader::new(file))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(inspect(reader, camera, input))
}

/// Reads every frame of `reader` and checks it against the config's camera
/// and input limits.
pub(crate) fn inspect<R: Read>(
    mut reader: RecordingReader<R>,
    camera: &Camera,
    input: &InputConfig,
) -> Inspection {
    let header = reader.header().clone();
    let mut validator = Validator::new(camera, input).with_code_dim(header.code_dim as usize);
    let mut frame = Frame::empty();
    let (mut n, mut first, mut last, mut rejected, mut degraded) = (0u64, None, 0u64, 0u64, 0u64);
    let mut problems = Vec::new();
    let mut damage = None;
    loop {
        match reader.next_frame(&mut frame) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                damage = Some(e);
                break;
            }
        }
        first.get_or_insert(frame.t_us);
        last = frame.t_us;
        match validator.check(n, &mut frame) {
            Ok(q) if !q.is_good() => {
                degraded += 1;
                if problems.len() < LISTED {
                    problems.push(format!("frame {n}: degraded ({})", q));
                }
            }
            Ok(_) => {}
            Err(e) => {
                rejected += 1;
                if problems.len() < LISTED {
                    problems.push(e.to_string());
                }
            }
        }
        n += 1;
    }
    Inspection {
        header,
        frames: n,
        duration_s: first.map_or(0.0, |f| (last - f) as f64 / 1e6),
        rejected,
        degraded,
        problems,
        damage,
    }
}

impl fmt::Display for Inspection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let h = &self.header;
        writeln!(f, "format version: {}", h.version)?;
        writeln!(f, "source: {}", h.source)?;
        let c = h.camera;
        writeln!(
            f,
            "camera: {}x{} fx {} fy {} cx {} cy {}",
            c.width, c.height, c.fx, c.fy, c.cx, c.cy
        )?;
        writeln!(
            f,
            "features: {} keypoints, up to {} people, scene code dim {}",
            h.keypoints, h.max_people, h.code_dim
        )?;
        let (n, dur) = (self.frames, self.duration_s);
        let rate = if dur > 0.0 {
            (n.saturating_sub(1)) as f64 / dur
        } else {
            0.0
        };
        writeln!(f, "frames: {n}, duration {dur:.3} s, rate {rate:.2} Hz")?;
        writeln!(
            f,
            "validation: {} rejected, {} degraded",
            self.rejected, self.degraded
        )?;
        for p in &self.problems {
            writeln!(f, "  {p}")?;
        }
        if let Some(e) = &self.damage {
            writeln!(f, "damaged: {e}")?;
        }
        Ok(())
    }
}
