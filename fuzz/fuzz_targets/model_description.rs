#![no_main]
//! See aircap_campaign::inputs::model_description (the same entry point the corpus replay test calls).

libfuzzer_sys::fuzz_target!(|data: &[u8]| aircap_campaign::inputs::model_description(data));
