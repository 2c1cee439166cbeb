//! Where frames come from: a recording file, stdin, a Unix socket or a serial
//! device. All carry the same bytes (a recording's header, then framed frames).

use std::fs::File;
use std::io::{self, Read};
use std::os::unix::fs::FileTypeExt;
use std::os::unix::net::UnixStream;
use std::path::PathBuf;

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// A recording file or a FIFO.
    File(PathBuf),
    Stdin,
    /// A Unix stream socket the camera stack listens on; egonav connects.
    Socket(PathBuf),
    /// A serial device (configure baud rate and raw mode with `stty` first).
    Serial(PathBuf),
}

impl Source {
    /// `-` is stdin; otherwise the kind of path decides.
    pub fn parse(spec: &str) -> Result<Source, String> {
        if spec == "-" {
            return Ok(Source::Stdin);
        }
        let path = PathBuf::from(spec);
        let meta = std::fs::metadata(&path).map_err(|e| format!("{spec}: {e}"))?;
        let ft = meta.file_type();
        Ok(if ft.is_socket() {
            Source::Socket(path)
        } else if ft.is_char_device() {
            Source::Serial(path)
        } else if ft.is_file() || ft.is_fifo() {
            Source::File(path)
        } else {
            return Err(format!("{spec}: not a file, socket or serial device"));
        })
    }

    pub fn open(&self) -> io::Result<Box<dyn Read + Send>> {
        Ok(match self {
            Source::File(p) | Source::Serial(p) => Box::new(File::open(p)?),
            Source::Stdin => Box::new(io::stdin()),
            Source::Socket(p) => Box::new(UnixStream::connect(p)?),
        })
    }

    pub fn describe(&self) -> String {
        match self {
            Source::File(p) => p.display().to_string(),
            Source::Stdin => "stdin".into(),
            Source::Socket(p) => format!("socket {}", p.display()),
            Source::Serial(p) => format!("serial {}", p.display()),
        }
    }
}
