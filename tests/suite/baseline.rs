//! Monte Carlo baselines (technique i): counts, determinism, the table, hits and sensitivity.

use binast::core::Survey;
use binast::core::angle::residual_angle;
use binast::core::config::MomentParams;
use binast::kernels::baseline::{BaselineMap, choose_baseline};
use binast::kernels::noise::PoissonMethod;
use binast::kernels::psf::Companion;
use binast::sim::baseline::{BaselineSpec, run_all, run_configuration};
use binast::sim::stamp::{StampSpec, summarise};
use binast::table::baselines::{BaselineRun, read, write};

fn small_spec(iterations: u64) -> BaselineSpec {
    BaselineSpec {
        amplitudes_dn: vec![5000.0],
        fwhms_px: vec![5.0],
        iterations,
        seed: 42,
        ..BaselineSpec::paper(Survey::ps1())
    }
}

fn run_record(spec: &BaselineSpec) -> BaselineRun {
    spec.run_record()
}

fn temp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("binast-baseline-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn counts_sum_to_the_iterations() {
    let spec = small_spec(3000);
    let m = run_configuration(&spec, 0, 5000.0, 5.0, &|_| {}).unwrap();
    assert_eq!(m.iterations, 3000);
    assert_eq!(m.failed, 0, "bright singles always measure");
    assert_eq!(m.outside, 0, "extents cover every draw");
    assert_eq!(m.counts.iter().sum::<u64>(), 3000);
    // Singles concentrate near zero residual: the busiest cell sits within ±0.1 rad.
    let (best, _) = m
        .counts
        .iter()
        .enumerate()
        .max_by_key(|(_, c)| **c)
        .unwrap();
    let (_, r) = m.grid.centre(best).unwrap();
    assert!(r.abs() < 0.1, "busiest cell at residual {r}");
}

#[test]
fn noise_free_single_asteroid_lands_at_zero_residual() {
    for angle in [0.0, 0.3, 0.9, 1.4] {
        let spec = StampSpec {
            size: 25,
            fwhm_px: 5.0,
            trail_px: 2.0,
            trail_angle: angle,
            amplitude_dn: 5000.0,
            offset: (0.21, -0.37),
            companion: None,
        };
        let s = summarise(&spec, None, &MomentParams::default(), 1, 0);
        assert!(
            s.residual_rad.median.abs() < 1e-3,
            "angle {angle}: {:?}",
            s.residual_rad
        );
    }
}

#[test]
fn table_is_byte_identical_for_one_and_two_threads() {
    let spec = BaselineSpec {
        fwhms_px: vec![4.0, 6.0],
        ..small_spec(5000)
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let m1 = one.install(|| run_all(&spec, &|_| {})).unwrap();
    let m2 = two.install(|| run_all(&spec, &|_| {})).unwrap();
    let (p1, p2) = (temp("t1.parquet"), temp("t2.parquet"));
    write(&p1, &m1, &run_record(&spec)).unwrap();
    write(&p2, &m2, &run_record(&spec)).unwrap();
    assert_eq!(std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    // A different seed gives different counts.
    let other = BaselineSpec {
        seed: 43,
        ..spec.clone()
    };
    let m3 = run_all(&other, &|_| {}).unwrap();
    assert_ne!(m1[0].counts, m3[0].counts);
}

#[test]
fn table_round_trips_and_describes_itself() {
    let spec = BaselineSpec {
        amplitudes_dn: vec![5000.0, 3000.0],
        ..small_spec(2000)
    };
    let maps = run_all(&spec, &|_| {}).unwrap();
    let path = temp("rt.parquet");
    write(&path, &maps, &run_record(&spec)).unwrap();
    let (back, run) = read(&path).unwrap();
    assert_eq!(back, maps);
    assert_eq!(run, run_record(&spec));
    let (schema, _) = binast::table::read_parquet(&path).unwrap();
    assert_eq!(schema.metadata()["binast.table"], "baselines");
    let f = schema.field_with_name("residual_rad").unwrap();
    assert_eq!(f.metadata()["unit"], "rad");
    // No temporary file is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty());
    // A file that is not a baselines table is a named error.
    let bad = temp("not-a-table.parquet");
    std::fs::write(&bad, b"PAR1 garbage").unwrap();
    let e = read(&bad).unwrap_err().to_string();
    assert!(e.contains("not-a-table.parquet"), "{e}");
}

#[test]
fn fig6_binary_is_a_hit_and_singles_rarely_are() {
    let spec = small_spec(40_000);
    let maps = run_all(&spec, &|_| {}).unwrap();
    let map = choose_baseline(&maps, 5000.0, 5.0).unwrap();
    let fractions = [0.10, 0.01];
    let noise = binast::kernels::noise::NoiseModel::from(&spec.survey);
    let mut img = ndarray::Array2::zeros((0, 0));
    let (mut single_hits, mut binary_hits) = (0, 0);
    let n = 200;
    for k in 0..n {
        let mut rng = binast::kernels::noise::item_rng(99, k);
        for companion in [
            None,
            Some(Companion {
                separation: 1.5,
                position_angle: 1.0,
                contrast_mag: 1.0,
            }),
        ] {
            let s = StampSpec {
                size: 27,
                fwhm_px: 5.0,
                trail_px: 2.0,
                trail_angle: 0.4,
                amplitude_dn: 5000.0,
                offset: (0.0, 0.0),
                companion,
            };
            let m = binast::sim::stamp::simulate_and_measure(
                &s,
                &binast::kernels::psf::RenderParams::default(),
                Some(&noise),
                PoissonMethod::Exact,
                &MomentParams::default(),
                &mut rng,
                &mut img,
            )
            .unwrap();
            let r = residual_angle(m.shape.theta, s.trail_angle);
            let hit = map.lookup(2.0, r, &fractions).unwrap().hits[0];
            if companion.is_some() {
                binary_hits += hit as u32;
            } else {
                single_hits += hit as u32;
            }
        }
    }
    assert!(
        binary_hits as f64 / n as f64 > 0.9,
        "binary hits {binary_hits}/{n}"
    );
    assert!(
        (single_hits as f64 / n as f64) < 0.05,
        "single hits {single_hits}/{n}"
    );
}

/// Pearson χ² of homogeneity between two count maps over cells with ≥ 10 counts in total
/// (the rest pooled), and its degrees of freedom.
fn homogeneity(a: &BaselineMap, b: &BaselineMap) -> (f64, usize) {
    let (na, nb) = (
        a.counts.iter().sum::<u64>() as f64,
        b.counts.iter().sum::<u64>() as f64,
    );
    let mut cells: Vec<(f64, f64)> = Vec::new();
    let mut pooled = (0.0, 0.0);
    for (&x, &y) in a.counts.iter().zip(&b.counts) {
        if x + y >= 10 {
            cells.push((x as f64, y as f64));
        } else {
            pooled.0 += x as f64;
            pooled.1 += y as f64;
        }
    }
    if pooled.0 + pooled.1 > 0.0 {
        cells.push(pooled);
    }
    let n = na + nb;
    let chi2 = cells
        .iter()
        .map(|&(x, y)| {
            let t = x + y;
            let (ea, eb) = (t * na / n, t * nb / n);
            (x - ea).powi(2) / ea + (y - eb).powi(2) / eb
        })
        .sum();
    (chi2, cells.len() - 1)
}

#[test]
fn normal_approximation_gives_the_same_map_as_exact_poisson() {
    // 60 000 singles each way at the paper's brightest, best-seeing PS1 configuration; the χ²
    // of homogeneity must stay within 4σ of its expectation (dof ± 4√(2·dof)). Different
    // seeds, so this compares distributions, not realisations. Different seeds of the exact
    // method pass the same bound (checked alongside as a control).
    let exact = BaselineSpec {
        fwhms_px: vec![4.0],
        ..small_spec(60_000)
    };
    let normal = BaselineSpec {
        seed: 77,
        poisson: PoissonMethod::Normal { min_lambda: 1000.0 },
        ..exact.clone()
    };
    let control = BaselineSpec {
        seed: 78,
        ..exact.clone()
    };
    let e = run_all(&exact, &|_| {}).unwrap();
    let bound = |dof: usize| dof as f64 + 4.0 * (2.0 * dof as f64).sqrt();
    for other in [normal, control] {
        let o = run_all(&other, &|_| {}).unwrap();
        let (chi2, dof) = homogeneity(&e[0], &o[0]);
        assert!(
            chi2 < bound(dof),
            "{:?}: χ² {chi2:.1} on {dof} dof",
            other.poisson
        );
    }
}
