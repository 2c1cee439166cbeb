//! Regenerates the scripted recordings in `sim-inputs/`:
//! `cargo run --example make_sim_inputs [OUT_DIR]`.

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

use egonav::frame::Camera;
use egonav::sim::scripted::{Script, write};

fn main() {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "sim-inputs".into()),
    );
    let camera = Camera::default();
    for s in Script::ALL {
        let path = dir.join(s.file_name());
        let file = match File::create(&path) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("{}: {e}", path.display());
                std::process::exit(1);
            }
        };
        if let Err(e) = write(s, &camera, BufWriter::new(file)) {
            eprintln!("{}: {e}", path.display());
            std::process::exit(1);
        }
        eprintln!("wrote {}", path.display());
    }
}
