//! The conformance suite (fbs-tests) for the CPU backend: one test per case,
//! `conformance::cpu::<case>`. Failure images go to `target/conformance/cpu/<case>/`.

use fbs_tests::Precision;

fbs_tests::conformance_suite!(cpu, Precision::F64, || fbs_cpu::CpuCaster::new(None)
    .unwrap());
