//! Fuzz target: [`twin::inputs::ros2_cdr`], the reader as the program drives it.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = twin::inputs::ros2_cdr(data);
});
