//! The ground truth of one frame (where the wearer and every person are, in
//! world coordinates), as a world simulation hands it to the sample builder.
//! Its own module below both `sim` (which makes it) and `data` (which reads
//! it), so neither imports the other for it. It imports nothing of the crate.

/// The ground truth of one frame, in world coordinates, handed to the sample
/// builder alongside the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// `[x, z, heading]` of the wearer's body.
    pub wearer: [f32; 3],
    pub(crate) wearer_radius: f32,
    /// Sorted by id.
    pub people: Vec<SnapshotPerson>,
    /// Where the wearer is walking to (x, z), where the source knows it.
    pub goal: Option<[f32; 2]>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SnapshotPerson {
    pub id: u32,
    pub pos: [f32; 2],
    pub radius: f32,
}
