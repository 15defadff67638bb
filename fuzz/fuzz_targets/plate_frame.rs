//! Pipeline on arbitrary plate frames, interleaved with arbitrary kinematics: every plate
//! frame gives exactly one output frame with the input's seq and only finite numbers.
#![no_main]

use genu_fuzz::{
    Bytes, Clock, assert_output_sane, default_pipeline, kinematics_frame, plate_frame,
};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut pipeline = default_pipeline();
    let mut b = Bytes::new(data);
    let mut plates = Clock::new(1000, 1_000_000_000);
    let mut kinematics = Clock::new(100, 1_000_000_000);
    while !b.is_empty() {
        // One record: 7 of 8 are plate frames; the top 5 bits repeat the frame 1–32 times on
        // regular ticks, so short inputs still span whole stances.
        let ctl = b.u8();
        let repeat = 1 + usize::from(ctl >> 3);
        if ctl & 7 == 7 {
            let mut frame = kinematics_frame(&mut b, &mut kinematics);
            for i in 0..repeat {
                if i > 0 {
                    (frame.seq, frame.t_ns) = kinematics.tick();
                }
                pipeline.push_kinematics(&frame);
            }
        } else {
            let mut frame = plate_frame(&mut b, &mut plates);
            for i in 0..repeat {
                if i > 0 {
                    (frame.seq, frame.t_ns) = plates.tick();
                }
                let out = pipeline.process_plates(&frame);
                assert_output_sane(&frame, &out);
            }
        }
    }
});
