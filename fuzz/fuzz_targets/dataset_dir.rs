#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    echoslam_fuzzing::dataset_dir(data);
});
