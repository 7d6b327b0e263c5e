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

/// The cases with per-term colours ([`fbs_tests::suite::term_color_cases`]): the CPU backend
/// blends them at every hit.
mod term_colors {
    use fbs_tests::Precision;

    fn run(name: &str) {
        let mut cpu = fbs_cpu::CpuCaster::new(None).unwrap();
        fbs_tests::expect_pass("cpu", &mut cpu, name, Precision::F64);
        let mut one = fbs_cpu::CpuCaster::new(Some(1)).unwrap();
        fbs_tests::expect_pass("cpu_1_thread", &mut one, name, Precision::F64);
    }

    #[test]
    fn colored_bumps() {
        run("colored_bumps");
    }

    #[test]
    fn pept_cpk() {
        run("pept_cpk");
    }

    #[test]
    fn three_chains() {
        run("three_chains");
    }

    #[test]
    fn every_case_has_a_test() {
        let names: Vec<&str> = fbs_tests::suite::term_color_cases()
            .iter()
            .map(|c| c.name)
            .collect();
        assert_eq!(names, ["colored_bumps", "pept_cpk", "three_chains"]);
    }
}
