//! Fuzz target: [`twin::inputs::event_json`], the reader as the program drives it.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = twin::inputs::event_json(data);
});
