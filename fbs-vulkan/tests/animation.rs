//! Animation frames from this backend agree with the exact reference within the conformance
//! suite's f32 tolerance, at several times of each animated example.

#[test]
fn animated_examples_match_the_reference() {
    fbs_tests::animation::check_animated_examples(
        &mut fbs_vulkan::VulkanCaster::new_validated().unwrap(),
        fbs_tests::Precision::F32,
    );
}
