//! Raw marker positions as a stream (`P/markers`) and the names that give their indices a
//! meaning (`P/marker_layout`, history 1, so a subscriber that joins late still learns them).
//!
//! A [`MarkerFrame`] carries positions by index only; the [`MarkerLayout`] it was sent under
//! names each index once. Both carry the layout's `layout_id`, a hash of the names in order, so
//! a subscriber can tell that frames and names belong together without comparing strings, and
//! two publishers of the same marker list agree on it. Positions are in metres in genu's lab
//! frame (docs/conventions.md), like everything else on the wire. [`TrackRequest`]s on
//! `P/track_control` steer the tracker that turns markers into poses.

use core::fmt;

use iceoryx2::prelude::*;

use crate::Vec3;

/// Most markers one [`MarkerFrame`] can carry: a full-body Plug-in Gait set with clusters and
/// spares (the bundled trials have 34 and 41).
pub const MAX_MARKERS: usize = 128;
/// Longest marker name, bytes of UTF-8 (Vicon's `Subject:Marker` labels fit).
pub const MARKER_NAME_BYTES: usize = 32;
/// `u64` words of [`MarkerFrame::valid_mask`].
const MASK_WORDS: usize = MAX_MARKERS.div_ceil(64);

/// One instant of every marker a motion-capture system tracks.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("genu::MarkerFrame/v1")]
pub struct MarkerFrame {
    /// Publisher's frame counter, +1 per frame. A gap is lost input.
    pub seq: u64,
    /// Capture time, ns, on the clock shared with the force plates.
    pub t_ns: u64,
    /// The [`MarkerLayout::layout_id`] whose names these indices follow.
    pub layout_id: u64,
    /// Markers in this frame (the layout's count), ≤ [`MAX_MARKERS`].
    pub marker_count: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Bit `i % 64` of word `i / 64` set when marker `i` is tracked in this frame; an untracked
    /// marker's position is meaningless.
    pub valid_mask: [u64; MASK_WORDS],
    /// Positions, m, lab frame; index = the layout's name index.
    pub positions_m: [Vec3; MAX_MARKERS],
}

impl Default for MarkerFrame {
    fn default() -> Self {
        MarkerFrame {
            seq: 0,
            t_ns: 0,
            layout_id: 0,
            marker_count: 0,
            reserved: 0,
            valid_mask: [0; MASK_WORDS],
            positions_m: [[0.0; 3]; MAX_MARKERS],
        }
    }
}

impl MarkerFrame {
    /// An empty frame (every marker untracked) under `layout`.
    pub fn for_layout(layout: &MarkerLayout, seq: u64, t_ns: u64) -> MarkerFrame {
        MarkerFrame {
            seq,
            t_ns,
            layout_id: layout.layout_id,
            marker_count: layout.marker_count,
            ..MarkerFrame::default()
        }
    }

    /// Sets marker `i`: tracked at `position_m` when every coordinate is finite, untracked
    /// otherwise (NaN is how the file readers mark an occlusion), and untracked at exactly
    /// (0, 0, 0), which is how many exporters and mocap apps write a gap. Indices past the
    /// frame's count are ignored.
    pub fn set(&mut self, i: usize, position_m: Vec3) {
        if i >= (self.marker_count as usize).min(MAX_MARKERS) {
            return;
        }
        let bit = 1u64 << (i % 64);
        if position_m.iter().all(|v| v.is_finite()) && position_m != [0.0; 3] {
            self.positions_m[i] = position_m;
            self.valid_mask[i / 64] |= bit;
        } else {
            self.positions_m[i] = [0.0; 3];
            self.valid_mask[i / 64] &= !bit;
        }
    }

    /// Marker `i`'s position when it is tracked in this frame. A publisher that filled the
    /// payload by hand may have set the bit on a gap's (0, 0, 0): that is not a position.
    pub fn position(&self, i: usize) -> Option<Vec3> {
        let tracked = i < (self.marker_count as usize).min(MAX_MARKERS)
            && self.valid_mask[i / 64] & (1u64 << (i % 64)) != 0
            && self.positions_m[i] != [0.0; 3];
        tracked.then(|| self.positions_m[i])
    }

    /// Markers tracked in this frame.
    pub fn tracked_count(&self) -> u32 {
        self.valid_mask.iter().map(|w| w.count_ones()).sum()
    }
}

/// The names of a marker stream's indices, published once per change (history 1).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("genu::MarkerLayout/v1")]
pub struct MarkerLayout {
    /// FNV-1a hash of the names in order (each followed by a 0 byte); never 0.
    pub layout_id: u64,
    /// Names in use, ≤ [`MAX_MARKERS`].
    pub marker_count: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// UTF-8 names, zero-padded; index = the marker index in [`MarkerFrame`].
    pub names: [[u8; MARKER_NAME_BYTES]; MAX_MARKERS],
}

impl Default for MarkerLayout {
    fn default() -> Self {
        MarkerLayout {
            layout_id: 0,
            marker_count: 0,
            reserved: 0,
            names: [[0; MARKER_NAME_BYTES]; MAX_MARKERS],
        }
    }
}

/// Why a list of names cannot become a [`MarkerLayout`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LayoutError {
    /// More names than [`MAX_MARKERS`].
    TooMany(usize),
    /// A name is empty, longer than [`MARKER_NAME_BYTES`] bytes, or contains a 0 byte.
    BadName(String),
    /// The same name twice.
    Duplicate(String),
}

impl fmt::Display for LayoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LayoutError::TooMany(n) => write!(
                f,
                "{n} markers: a marker stream carries at most {MAX_MARKERS}; drop the unused ones"
            ),
            LayoutError::BadName(n) => write!(
                f,
                "marker name {n:?}: names must be 1–{MARKER_NAME_BYTES} bytes of UTF-8 without NUL"
            ),
            LayoutError::Duplicate(n) => write!(f, "marker name {n:?} appears twice"),
        }
    }
}

impl std::error::Error for LayoutError {}

impl MarkerLayout {
    /// The layout of `names`, in order.
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<MarkerLayout, LayoutError> {
        if names.len() > MAX_MARKERS {
            return Err(LayoutError::TooMany(names.len()));
        }
        let mut layout = MarkerLayout {
            marker_count: names.len() as u32,
            ..MarkerLayout::default()
        };
        for (i, name) in names.iter().enumerate() {
            let name = name.as_ref();
            let bytes = name.as_bytes();
            if bytes.is_empty() || bytes.len() > MARKER_NAME_BYTES || bytes.contains(&0) {
                return Err(LayoutError::BadName(name.to_string()));
            }
            if names[..i].iter().any(|n| n.as_ref() == name) {
                return Err(LayoutError::Duplicate(name.to_string()));
            }
            layout.names[i][..bytes.len()].copy_from_slice(bytes);
        }
        layout.layout_id = layout.computed_id();
        Ok(layout)
    }

    /// Name of marker `i`; `None` past the count or for bytes that are not UTF-8 (a
    /// publisher that wrote the payload by hand).
    pub fn name(&self, i: usize) -> Option<&str> {
        if i >= (self.marker_count as usize).min(MAX_MARKERS) {
            return None;
        }
        core::str::from_utf8(self.name_bytes(i)).ok()
    }

    /// Name `i`'s bytes up to its zero padding.
    fn name_bytes(&self, i: usize) -> &[u8] {
        let raw = &self.names[i];
        let len = raw
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(MARKER_NAME_BYTES);
        &raw[..len]
    }

    /// Every name in index order (an unreadable one as the empty string).
    pub fn names(&self) -> impl Iterator<Item = &str> + '_ {
        (0..(self.marker_count as usize).min(MAX_MARKERS)).map(|i| self.name(i).unwrap_or(""))
    }

    /// Whether `layout_id` matches the names (a payload that arrived whole and consistent).
    pub fn is_consistent(&self) -> bool {
        self.marker_count as usize <= MAX_MARKERS && self.layout_id == self.computed_id()
    }

    fn computed_id(&self) -> u64 {
        names_id((0..(self.marker_count as usize).min(MAX_MARKERS)).map(|i| self.name_bytes(i)))
    }
}

/// FNV-1a over each name's bytes followed by a 0 byte: the id of a list of names (a
/// [`MarkerLayout`]'s markers, an [`crate::EmgFrame`]'s channels). Never 0, which means "no
/// layout" in a frame.
pub(crate) fn names_id<'a>(names: impl Iterator<Item = &'a [u8]>) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut hash = OFFSET;
    for name in names {
        for &b in name.iter().chain(core::iter::once(&0)) {
            hash ^= u64::from(b);
            hash = hash.wrapping_mul(PRIME);
        }
    }
    hash.max(1)
}

/// [`TrackRequest::request`]: calibrate again on the next `seconds` of live frames.
pub const TRACK_RECALIBRATE: u32 = 1;

/// A request to a running `genu track` (`P/track_control`), e.g. from `genu track
/// --recalibrate` or an operator console.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::TrackRequest/v1")]
pub struct TrackRequest {
    /// Sender's request counter.
    pub seq: u64,
    /// What to do: [`TRACK_RECALIBRATE`].
    pub request: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// For a recalibration: how long to collect frames, s.
    pub seconds: f64,
}

const _: () = {
    use core::mem::{align_of, size_of};
    assert!(size_of::<TrackRequest>() == 24);
    assert!(size_of::<MarkerFrame>() == 32 + 8 * MASK_WORDS + 24 * MAX_MARKERS);
    assert!(size_of::<MarkerLayout>() == 16 + MARKER_NAME_BYTES * MAX_MARKERS);
    assert!(align_of::<MarkerFrame>() == 8);
    assert!(align_of::<MarkerLayout>() == 8);
};

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn names_round_trip_and_the_id_follows_them() {
        let layout = MarkerLayout::from_names(&["RASI", "LASI", "Subject01:RTHU"]).unwrap();
        assert_eq!(
            layout.names().collect::<Vec<_>>(),
            ["RASI", "LASI", "Subject01:RTHU"]
        );
        assert!(layout.is_consistent());
        let same = MarkerLayout::from_names(&["RASI", "LASI", "Subject01:RTHU"]).unwrap();
        assert_eq!(layout.layout_id, same.layout_id);
        let reordered = MarkerLayout::from_names(&["LASI", "RASI", "Subject01:RTHU"]).unwrap();
        assert_ne!(layout.layout_id, reordered.layout_id);
        let mut torn = layout;
        torn.names[1][0] = b'X';
        assert!(!torn.is_consistent());
    }

    #[test]
    fn bad_name_lists_are_refused_by_name() {
        let long = "x".repeat(MARKER_NAME_BYTES + 1);
        assert_eq!(
            MarkerLayout::from_names(&[long.as_str()]),
            Err(LayoutError::BadName(long.clone()))
        );
        assert!(MarkerLayout::from_names(&[""]).is_err());
        assert_eq!(
            MarkerLayout::from_names(&["A", "B", "A"]),
            Err(LayoutError::Duplicate("A".into()))
        );
        let many: Vec<String> = (0..=MAX_MARKERS).map(|i| format!("M{i}")).collect();
        assert_eq!(
            MarkerLayout::from_names(&many),
            Err(LayoutError::TooMany(MAX_MARKERS + 1))
        );
    }

    #[test]
    fn a_frame_keeps_tracked_markers_and_drops_nan_ones() {
        let names: Vec<String> = (0..100).map(|i| format!("M{i}")).collect();
        let layout = MarkerLayout::from_names(&names).unwrap();
        let mut f = MarkerFrame::for_layout(&layout, 7, 1_000);
        f.set(0, [0.1, 0.2, 0.3]);
        f.set(70, [1.0, 2.0, 3.0]);
        f.set(71, [f64::NAN, 0.0, 0.0]);
        f.set(100, [1.0, 1.0, 1.0]); // past the layout's count
        assert_eq!(f.position(0), Some([0.1, 0.2, 0.3]));
        assert_eq!(f.position(70), Some([1.0, 2.0, 3.0]));
        assert_eq!(f.position(71), None);
        assert_eq!(f.position(100), None);
        assert_eq!(f.tracked_count(), 2);
        f.set(70, [f64::INFINITY, 0.0, 0.0]);
        assert_eq!(f.position(70), None);
        assert_eq!(f.layout_id, layout.layout_id);
    }
}
