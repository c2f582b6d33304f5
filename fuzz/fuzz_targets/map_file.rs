//! Fuzz target: [`twin::inputs::map_file`], the reader as the program drives it.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = twin::inputs::map_file(data);
});
