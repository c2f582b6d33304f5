//! Fuzz target: [`twin::inputs::sweep_data`], the reader as the program drives it.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = twin::inputs::sweep_data(data);
});
