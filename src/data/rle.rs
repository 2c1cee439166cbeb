//! Run-length coding of scene maps on disk: floors, walls and depth rows come
//! in long runs, so a 1,296-cell map usually takes a tenth of its raw size.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::frame::{MAX_MAP_CELLS, SceneMap};

#[derive(Serialize, Deserialize)]
struct Packed {
    width: u8,
    height: u8,
    /// (value, run length) pairs.
    runs: Vec<(u8, u8)>,
}

fn pack(m: &SceneMap) -> Packed {
    let mut runs: Vec<(u8, u8)> = Vec::new();
    for &c in &m.cells {
        match runs.last_mut() {
            Some((v, n)) if *v == c && *n < u8::MAX => *n += 1,
            _ => runs.push((c, 1)),
        }
    }
    Packed {
        width: m.width,
        height: m.height,
        runs,
    }
}

fn unpack(p: Packed) -> Result<SceneMap, String> {
    let want = p.width as usize * p.height as usize;
    if want > MAX_MAP_CELLS {
        return Err(format!("map {}x{} too large", p.width, p.height));
    }
    let mut cells = heapless::Vec::new();
    for (v, n) in p.runs {
        for _ in 0..n {
            cells
                .push(v)
                .map_err(|_| format!("map runs exceed {want} cells"))?;
        }
    }
    if cells.len() != want {
        return Err(format!("map has {} cells, expected {want}", cells.len()));
    }
    Ok(SceneMap {
        width: p.width,
        height: p.height,
        cells,
    })
}

pub(crate) fn serialize<S: Serializer>(maps: &[SceneMap], s: S) -> Result<S::Ok, S::Error> {
    let packed: Vec<Packed> = maps.iter().map(pack).collect();
    packed.serialize(s)
}

pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<SceneMap>, D::Error> {
    let packed = Vec::<Packed>::deserialize(d)?;
    packed
        .into_iter()
        .map(|p| unpack(p).map_err(D::Error::custom))
        .collect()
}
