//! Pipeline on arbitrary kinematics frames (poses, valid masks, seq and time), each followed
//! by ten clean plate frames that load one foot, both or neither, so that every pose reaches
//! the mechanics and static optimisation: every plate frame still gives one output frame
//! with the input's seq and only finite numbers.
#![no_main]

use genu_fuzz::{
    Bytes, Clock, assert_output_sane, default_pipeline, kinematics_frame, standing_plates,
};
use libfuzzer_sys::fuzz_target;

/// Plate frames per kinematics frame: 1 kHz plates against 100 Hz poses.
const PLATES_PER_POSE: u64 = 10;

fuzz_target!(|data: &[u8]| {
    let mut pipeline = default_pipeline();
    let mut b = Bytes::new(data);
    let mut kinematics = Clock::new(100, 1_000_000_000);
    let mut plate_seq = 0u64;
    while !b.is_empty() {
        let load = b.u8();
        let pose = kinematics_frame(&mut b, &mut kinematics);
        pipeline.push_kinematics(&pose);
        // The plates follow the pose's clock, whatever it did, 1 ms apart.
        for k in 0..PLATES_PER_POSE {
            let t_ns = kinematics.t_ns().wrapping_add(k * 1_000_000);
            let frame = standing_plates(load, plate_seq, t_ns);
            plate_seq += 1;
            let out = pipeline.process_plates(&frame);
            assert_output_sane(&frame, &out);
        }
    }
});
