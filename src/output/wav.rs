//! A 16-bit stereo PCM WAV file for a whole replay, so a person can listen to
//! a recorded walk. The 44-byte header is written at start with the sizes
//! patched in on `finish`; samples go through a buffer made at start, so
//! writing them never allocates.

use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::Path;

use crate::output::AudioOut;

pub struct WavWriter<W: Write + Seek> {
    w: BufWriter<W>,
    rate: u32,
    data_bytes: u64,
}

impl WavWriter<File> {
    pub fn create(path: &Path, rate: u32) -> io::Result<Self> {
        WavWriter::new(File::create(path)?, rate)
    }
}

fn header(rate: u32, data_bytes: u32) -> [u8; 44] {
    let mut h = [0u8; 44];
    let channels = 2u16;
    let bits = 16u16;
    let block = channels * bits / 8;
    h[0..4].copy_from_slice(b"RIFF");
    h[4..8].copy_from_slice(&data_bytes.saturating_add(36).to_le_bytes());
    h[8..12].copy_from_slice(b"WAVE");
    h[12..16].copy_from_slice(b"fmt ");
    h[16..20].copy_from_slice(&16u32.to_le_bytes());
    h[20..22].copy_from_slice(&1u16.to_le_bytes());
    h[22..24].copy_from_slice(&channels.to_le_bytes());
    h[24..28].copy_from_slice(&rate.to_le_bytes());
    h[28..32].copy_from_slice(&(rate * block as u32).to_le_bytes());
    h[32..34].copy_from_slice(&block.to_le_bytes());
    h[34..36].copy_from_slice(&bits.to_le_bytes());
    h[36..40].copy_from_slice(b"data");
    h[40..44].copy_from_slice(&data_bytes.to_le_bytes());
    h
}

impl<W: Write + Seek> WavWriter<W> {
    pub(crate) fn new(inner: W, rate: u32) -> io::Result<Self> {
        let mut w = BufWriter::with_capacity(64 * 1024, inner);
        w.write_all(&header(rate, 0))?;
        Ok(WavWriter {
            w,
            rate,
            data_bytes: 0,
        })
    }

    /// Writes out the buffer and patches the sizes into the header, so the
    /// file is a valid WAV after every flush.
    fn patch(&mut self) -> io::Result<()> {
        // WAV sizes are 32-bit; a longer file keeps the maximum (players read on).
        let bytes = self.data_bytes.min(u32::MAX as u64 - 36) as u32;
        self.w.flush()?;
        let inner = self.w.get_mut();
        inner.seek(SeekFrom::Start(0))?;
        inner.write_all(&header(self.rate, bytes))?;
        inner.seek(SeekFrom::End(0))?;
        inner.flush()
    }
}

impl<W: Write + Seek> AudioOut for WavWriter<W> {
    fn write(&mut self, stereo: &[i16]) -> io::Result<()> {
        for s in stereo {
            self.w.write_all(&s.to_le_bytes())?;
        }
        self.data_bytes += 2 * stereo.len() as u64;
        Ok(())
    }
    fn flush(&mut self) -> io::Result<()> {
        self.patch()
    }
}

/// A parsed 16-bit stereo WAV (for tests and tools): rate and interleaved samples.
pub fn read_stereo(bytes: &[u8]) -> Option<(u32, Vec<i16>)> {
    if bytes.len() < 44 || &bytes[0..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
        return None;
    }
    let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
    let u32_at =
        |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    if u16_at(20) != 1 || u16_at(22) != 2 || u16_at(34) != 16 || &bytes[36..40] != b"data" {
        return None;
    }
    let rate = u32_at(24);
    let len = (u32_at(40) as usize).min(bytes.len() - 44);
    let samples = bytes[44..44 + len]
        .chunks_exact(2)
        .map(|c| i16::from_le_bytes([c[0], c[1]]))
        .collect();
    Some((rate, samples))
}
