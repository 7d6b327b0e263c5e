//! The backend suite (fbs-tests) for the CPU backend: one test per conformance case,
//! `conformance::cpu::<case>`, and `render_into`, the animated examples and `Send + Sync`; the
//! same subdivision with plain interval arithmetic must be just as right (only slower):
//! `conformance::cpu_interval::<case>`. Failure images go to
//! `target/conformance/<backend>/<case>/`.

use fbs_tests::Precision;

fbs_tests::backend_suite!(
    cpu, Precision::F64, || fbs_cpu::CpuCaster::new(None).unwrap();
    cpu_interval, Precision::F64, || fbs_cpu::CpuCaster::with_method(None, fbs_cpu::Method::Interval).unwrap()
);
