//! The wire types' memory layouts as data, for peers that are not written in Rust.
//!
//! A Python (or C, or MATLAB) client reads genu's payloads through its own mirror of each
//! `#[repr(C)]` struct; a mirror whose field offsets drift from the Rust type's misreads memory
//! without any error, since iceoryx2 compares only a type's name, size and alignment. So the
//! Rust side states every type's layout here (`genu schema --json` prints it) and the mirrors
//! are checked against it in CI.
//!
//! There is one list, the `wire_types!` invocation below. Each entry names a type's fields;
//! the offsets, sizes and element types come from the compiler (`offset_of!`, `size_of`, the
//! field's real type), so a misspelt field does not compile, and neither does an entry that
//! leaves out a field (it destructures the struct without `..`). A unit test per type proves
//! the listed fields, in order, account for every byte of the struct (no overlap, no gap that
//! `repr(C)` padding does not explain). A new wire type is one entry in the list.

use iceoryx2::prelude::ZeroCopySend;

use crate::services::{self, Topic, TopicPayload};
use crate::{
    AlternativeEstimates, DaemonStatus, EmgFrame, FirstPeakEvent, ForcePlateFrame, KinematicsFrame,
    KneeLoadFrame, LegLoad, MarkerFrame, MarkerLayout, MuscleWeight, PlateReading, SegmentPose,
    SolverReport, StepEvent, Subject, TrackRequest,
};

/// What one element of a field is: a primitive (`f64`, `u64`, `u32`, `u8`, …) or another wire
/// type, named as in Rust (`PlateReading`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Element {
    /// A primitive number, by its Rust name.
    Scalar(&'static str),
    /// A nested wire type, by its Rust name (its own entry in [`wire_types`]).
    Struct(&'static str),
}

/// Deepest array nesting a field may have (`[[u8; 32]; 128]` is 2).
pub const MAX_RANK: usize = 3;

/// A field's array lengths, outermost first; rank 0 is a single element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    dims: [usize; MAX_RANK],
    rank: usize,
}

impl Shape {
    /// A single element.
    pub const SCALAR: Shape = Shape {
        dims: [0; MAX_RANK],
        rank: 0,
    };

    /// `[inner; len]`'s shape. Panics at compile time past [`MAX_RANK`], where it is used.
    pub const fn outer(inner: Shape, len: usize) -> Shape {
        assert!(
            inner.rank < MAX_RANK,
            "wire arrays nest at most MAX_RANK deep"
        );
        let mut dims = [0; MAX_RANK];
        dims[0] = len;
        let mut i = 0;
        while i < inner.rank {
            dims[i + 1] = inner.dims[i];
            i += 1;
        }
        Shape {
            dims,
            rank: inner.rank + 1,
        }
    }

    /// The lengths, outermost first (`[128, 32]` for `[[u8; 32]; 128]`); empty for one element.
    pub fn dims(&self) -> &[usize] {
        &self.dims[..self.rank]
    }

    /// Elements in all: the product of the lengths.
    pub fn len(&self) -> usize {
        self.dims().iter().product()
    }

    /// True for a zero-length array.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A type a wire field may have: what its elements are and how they are arrayed.
pub trait WireField {
    /// The element type.
    const ELEMENT: Element;
    /// The array lengths around it.
    const SHAPE: Shape;
}

macro_rules! scalar_fields {
    ($($t:ident)*) => {$(
        impl WireField for $t {
            const ELEMENT: Element = Element::Scalar(stringify!($t));
            const SHAPE: Shape = Shape::SCALAR;
        }
    )*};
}
scalar_fields!(u8 u16 u32 u64 i8 i16 i32 i64 f32 f64);

impl<T: WireField, const N: usize> WireField for [T; N] {
    const ELEMENT: Element = T::ELEMENT;
    const SHAPE: Shape = Shape::outer(T::SHAPE, N);
}

/// One field of a wire type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldLayout {
    /// The field's name, as in Rust.
    pub name: &'static str,
    /// Bytes from the start of the struct.
    pub offset: usize,
    /// Bytes, the whole array for an array field.
    pub size: usize,
    /// Alignment, bytes.
    pub align: usize,
    /// What its elements are.
    pub element: Element,
    /// Array lengths, outermost first.
    pub shape: Shape,
}

/// One wire type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeLayout {
    /// The Rust name (`KneeLoadFrame`).
    pub name: &'static str,
    /// iceoryx2's type name (`genu::KneeLoadFrame/v1`), which peers must send under.
    pub type_name: &'static str,
    /// `size_of`, bytes.
    pub size: usize,
    /// `align_of`, bytes.
    pub align: usize,
    /// The topic it is published on; `None` for a type that only appears inside another.
    pub topic: Option<Topic>,
    /// Every field, in declaration (and so offset) order.
    pub fields: Vec<FieldLayout>,
}

impl TypeLayout {
    /// Why the fields do not account for every byte of the struct, if they do not: listed out
    /// of order, overlapping, or leaving a gap that `repr(C)` padding does not explain (a field
    /// missing from the list), inside or at the end.
    pub fn coverage_error(&self) -> Option<String> {
        let mut end: usize = 0;
        for f in &self.fields {
            // repr(C) puts each field at the first offset past the previous one that its
            // alignment allows; anything else means a field between them is not listed.
            let expected = end.next_multiple_of(f.align);
            if f.offset != expected {
                return Some(format!(
                    "{}: field {} is at offset {} but the fields before it end at {end}, so it \
                     would be at {expected}: is a field missing from the list, or out of order?",
                    self.name, f.name, f.offset
                ));
            }
            end = f.offset + f.size;
        }
        let expected_size = end.next_multiple_of(self.align);
        (expected_size != self.size).then(|| {
            format!(
                "{}: the listed fields end at {end} (size {expected_size} with padding), but the \
                 struct has {} bytes: is a field missing from the end of the list?",
                self.name, self.size
            )
        })
    }
}

/// One genu service as a client must open it.
#[derive(Debug, Clone)]
pub struct ServiceLayout {
    /// The topic.
    pub topic: Topic,
    /// The service name's last part (`knee_load`, under `P/`).
    pub leaf: String,
    /// The payload's Rust name.
    pub payload: &'static str,
    /// The payload's iceoryx2 type name.
    pub type_name: &'static str,
    /// Its queue limits.
    pub qos: services::Qos,
}

/// The layout of `S`'s field `F` (inferred from the projection, so the listed name and the
/// described type cannot disagree).
fn field<S, F: WireField>(
    name: &'static str,
    offset: usize,
    _project: fn(&S) -> &F,
) -> FieldLayout {
    FieldLayout {
        name,
        offset,
        size: core::mem::size_of::<F>(),
        align: core::mem::align_of::<F>(),
        element: F::ELEMENT,
        shape: F::SHAPE,
    }
}

fn iceoryx_type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is an unsafe trait fn because implementors promise a layout; calling
    // it only reads the derive's constant string. (iceoryx2's `TypeName`, which it sends
    // under, forwards to this one for every `ZeroCopySend` type.)
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// The topic of a published type, through its `TopicPayload` impl (so the entry's keyword
/// cannot claim a topic the type is not sent on).
fn topic_of<T: TopicPayload>() -> Option<Topic> {
    Some(T::TOPIC)
}

macro_rules! wire_types {
    ($($kind:ident $ty:ident { $($field:ident),* $(,)? })*) => {
        /// Every wire type: the payloads of genu's services and the types nested in them.
        pub fn wire_types() -> Vec<TypeLayout> {
            vec![$({
                // The entry must name every field: this pattern has no `..`, so a field added
                // to the struct but not to the list does not compile (rustc says "pattern
                // requires `..`": add the field to the entry instead).
                let _every_field_listed = |v: &$ty| {
                    let $ty { $($field: _),* } = v;
                };
                TypeLayout {
                    name: stringify!($ty),
                    type_name: iceoryx_type_name::<$ty>(),
                    size: core::mem::size_of::<$ty>(),
                    align: core::mem::align_of::<$ty>(),
                    topic: wire_types!(@topic $kind $ty),
                    fields: vec![$(
                        field::<$ty, _>(
                            stringify!($field),
                            core::mem::offset_of!($ty, $field),
                            |v: &$ty| &v.$field,
                        ),
                    )*],
                }
            },)*]
        }

        $(
            impl WireField for $ty {
                const ELEMENT: Element = Element::Struct(stringify!($ty));
                const SHAPE: Shape = Shape::SCALAR;
            }
        )*

        #[cfg(test)]
        mod coverage {
            $(
                /// The listed fields account for every byte of the type.
                #[allow(non_snake_case)]
                mod $ty {
                    #[test]
                    fn listed_fields_cover_the_struct() {
                        let all = super::super::wire_types();
                        let Some(t) = all.iter().find(|t| t.name == stringify!($ty)) else {
                            panic!("{} missing from wire_types()", stringify!($ty));
                        };
                        if let Some(e) = t.coverage_error() {
                            panic!("{e}");
                        }
                    }
                }
            )*
        }
    };
    (@topic published $ty:ident) => { topic_of::<$ty>() };
    (@topic nested $ty:ident) => { None };
}

// The one list. `published` types are a topic's payload; `nested` ones appear inside them.
// Fields in declaration order.
wire_types! {
    nested PlateReading { force_n, cop_m, free_moment_nm, flags, reserved }
    published ForcePlateFrame { seq, t_ns, plate_count, reserved, plates }
    nested SegmentPose { origin_m, rotation }
    published KinematicsFrame { seq, t_ns, valid_mask, reserved, segments }
    nested SolverReport { status, iterations, solve_ns }
    nested AlternativeEstimates {
        external_medial_n, external_lateral_n, ml_ratio_medial_n, constant_split_medial_n,
    }
    nested LegLoad {
        medial_n, lateral_n, total_n, medial_fraction, kam_nm, kfm_nm, flexion_rad,
        envelope_min_n, envelope_max_n, alternatives, joint_angles_rad,
        external_coordinate_moments_nm, vertical_grf_n, stance, quality, solver,
    }
    published KneeLoadFrame {
        seq, t_source_ns, t_kinematics_ns, t_publish_ns, quality, reserved, legs,
    }
    published StepEvent {
        leg, quality, step_index, t_heel_strike_ns, t_toe_off_ns, peak1_medial_n, t_peak1_ns,
        peak2_medial_n, t_peak2_ns, peak_kam_nm, peak_kfm_nm, medial_impulse_ns, peak1_total_n,
        frames, fallback_frames, body_weight_n,
    }
    published FirstPeakEvent {
        leg, quality, step_index, t_heel_strike_ns, t_peak1_ns, t_confirmed_ns, peak1_medial_n,
        peak1_total_n, body_weight_n,
    }
    published DaemonStatus {
        seq, uptime_ns, frames_in, frames_out, kinematics_in, steps_out, gaps, rejected, stale,
        fallbacks, kinematics_rejected, kinematics_gaps, outliers, discontinuities,
        steps_interrupted, kinematics_waits, kinematics_wait_timeouts, publish_errors,
        deadline_misses, latency_records_dropped, hot_loop_allocations, ipc_allocations,
        latency_p50_ns, latency_p99_ns, latency_p999_ns, latency_max_ns, latency_total_p99_ns,
        knee_load_subscribers, wait_strategy, config_hash, body_weight_n, height_m,
        subject_session_id, subjects_rejected, emg_in, emg_rejected, emg_gaps, subject_name,
    }
    published MarkerFrame { seq, t_ns, layout_id, marker_count, reserved, valid_mask, positions_m }
    published MarkerLayout { layout_id, marker_count, reserved, names }
    published TrackRequest { seq, request, reserved, seconds }
    nested MuscleWeight { name, weight }
    published Subject {
        session_id, given, legs, plate_count, weight_count, reserved, mass_kg, height_m,
        medial_offset_mm, lateral_offset_mm, plateau_tilt_deg, plate_mapping, reserved2, weights,
        name,
    }
    published EmgFrame { seq, channels_id, channel_count, sample_count, t_ns, valid_mask, signal_v }
}

/// A topic whose payload type is not in [`wire_types`] (a new topic added to [`Topic::ALL`]
/// but not to the list; a unit test catches it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissingPayload(pub Topic);

impl core::fmt::Display for MissingPayload {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "topic {:?}'s payload type is missing from genu_schemas::layout's list",
            self.0
        )
    }
}

impl std::error::Error for MissingPayload {}

/// Every genu service, in [`Topic::ALL`]'s order, with its payload from [`wire_types`].
pub fn services() -> Result<Vec<ServiceLayout>, MissingPayload> {
    let types = wire_types();
    Topic::ALL
        .iter()
        .map(|&topic| {
            let payload = types
                .iter()
                .find(|t| t.topic == Some(topic))
                .ok_or(MissingPayload(topic))?;
            // `service_name` is the one place leaves are spelt; take them from there.
            let full = topic.service_name(services::DEFAULT_PREFIX);
            let leaf = full.rsplit_once('/').map_or("", |(_, leaf)| leaf);
            Ok(ServiceLayout {
                topic,
                leaf: leaf.to_string(),
                payload: payload.name,
                type_name: payload.type_name,
                qos: topic.qos(),
            })
        })
        .collect()
}

/// Numbers a client needs besides the layouts, by their Rust names.
pub fn constants() -> Vec<(&'static str, u64)> {
    use crate::{flags, subject};
    vec![
        ("EVENT_NEW_DATA", services::EVENT_NEW_DATA as u64),
        ("EVENT_NOTIFIER_DEAD", services::EVENT_NOTIFIER_DEAD as u64),
        ("MAX_PLATES", crate::MAX_PLATES as u64),
        ("SEGMENT_COUNT", crate::SEGMENT_COUNT as u64),
        ("MAX_MARKERS", crate::MAX_MARKERS as u64),
        (
            "MARKER_NAME_BYTES",
            crate::markers::MARKER_NAME_BYTES as u64,
        ),
        ("MAX_EMG_CHANNELS", crate::MAX_EMG_CHANNELS as u64),
        ("EMG_FRAME_SAMPLES", crate::EMG_FRAME_SAMPLES as u64),
        ("TRACK_RECALIBRATE", u64::from(crate::TRACK_RECALIBRATE)),
        ("PLATE_SATURATED", u64::from(flags::PLATE_SATURATED)),
        ("PLATE_INVALID", u64::from(flags::PLATE_INVALID)),
        ("SOLVER_NOT_RUN", u64::from(flags::SOLVER_NOT_RUN)),
        ("SOLVER_WARM", u64::from(flags::SOLVER_WARM)),
        ("SOLVER_COLD", u64::from(flags::SOLVER_COLD)),
        ("SOLVER_CLARABEL", u64::from(flags::SOLVER_CLARABEL)),
        ("SOLVER_HELD", u64::from(flags::SOLVER_HELD)),
        ("SOLVER_FAILED", u64::from(flags::SOLVER_FAILED)),
        ("SUBJECT_NAME_BYTES", subject::SUBJECT_NAME_BYTES as u64),
        ("WEIGHT_NAME_BYTES", subject::WEIGHT_NAME_BYTES as u64),
        ("MAX_SUBJECT_WEIGHTS", subject::MAX_SUBJECT_WEIGHTS as u64),
        ("SUBJECT_MASS", u64::from(subject::SUBJECT_MASS)),
        ("SUBJECT_HEIGHT", u64::from(subject::SUBJECT_HEIGHT)),
        ("SUBJECT_LEGS", u64::from(subject::SUBJECT_LEGS)),
        (
            "SUBJECT_PLATE_MAPPING",
            u64::from(subject::SUBJECT_PLATE_MAPPING),
        ),
        ("SUBJECT_KNEE", u64::from(subject::SUBJECT_KNEE)),
        ("SUBJECT_WEIGHTS", u64::from(subject::SUBJECT_WEIGHTS)),
        ("LEGS_RIGHT", u64::from(subject::LEGS_RIGHT)),
        ("LEGS_LEFT", u64::from(subject::LEGS_LEFT)),
        ("PLATE_TO_NONE", u64::from(subject::PLATE_TO_NONE)),
        ("PLATE_TO_RIGHT", u64::from(subject::PLATE_TO_RIGHT)),
        ("PLATE_TO_LEFT", u64::from(subject::PLATE_TO_LEFT)),
    ]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn every_topic_has_its_payload_in_the_list() {
        let services = services().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(services.len(), Topic::ALL.len());
        for s in &services {
            assert_eq!(
                s.topic.service_name("P"),
                format!("P/{}", s.leaf),
                "{:?}",
                s.topic
            );
        }
    }

    #[test]
    fn nested_types_are_listed_and_names_are_unique() {
        let types = wire_types();
        for t in &types {
            assert_eq!(
                types.iter().filter(|u| u.name == t.name).count(),
                1,
                "{}",
                t.name
            );
            assert_eq!(
                types.iter().filter(|u| u.type_name == t.type_name).count(),
                1,
                "{}",
                t.type_name
            );
            for f in &t.fields {
                if let Element::Struct(inner) = f.element {
                    let inner = types.iter().find(|u| u.name == inner);
                    assert!(
                        inner.is_some(),
                        "{}.{}'s type is not listed",
                        t.name,
                        f.name
                    );
                }
            }
        }
    }

    #[test]
    fn shapes_and_sizes_agree() {
        let types = wire_types();
        let marker_names = types.iter().find(|t| t.name == "MarkerLayout").unwrap();
        let names = marker_names
            .fields
            .iter()
            .find(|f| f.name == "names")
            .unwrap();
        assert_eq!(names.shape.dims(), [128, 32]);
        assert_eq!(names.element, Element::Scalar("u8"));
        for t in &types {
            for f in &t.fields {
                let element_size = match f.element {
                    Element::Scalar(_) => f.align,
                    Element::Struct(inner) => types.iter().find(|u| u.name == inner).unwrap().size,
                };
                assert_eq!(
                    f.size,
                    element_size * f.shape.len(),
                    "{}.{}",
                    t.name,
                    f.name
                );
            }
        }
    }

    #[test]
    fn a_missing_or_misplaced_field_is_reported() {
        let mut t = wire_types()
            .into_iter()
            .find(|t| t.name == "SolverReport")
            .unwrap();
        assert_eq!(t.coverage_error(), None);
        let solve_ns = t.fields.pop().unwrap();
        assert!(t.coverage_error().unwrap().contains("end of the list"));
        t.fields.remove(0);
        t.fields.push(solve_ns);
        assert!(t.coverage_error().unwrap().contains("iterations"));
    }
}
