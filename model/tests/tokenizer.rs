//! The tokenizer end to end: gradients reach every parameter, one batch can be overfit,
//! an interrupted run resumes to the same weights, and on the real `BasicMotions`
//! recordings a linear probe on token histograms recognises the four activities.

use narrated_dataset::NoProgress;
use narrated_model::nn::DeviceChoice;
use narrated_model::split::SplitSpec;
use narrated_model::tokenizer::{
    self, Source, SpectralVqVae, TokenizerConfig, TrainOptions, Variant, probe, tokens,
};
use std::path::{Path, PathBuf};
use tch::{Device, Kind, Tensor, nn};

fn basicmotions(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/basicmotions")
        .join(file)
}

fn uea(file: &str) -> Source {
    Source::Uea {
        paths: vec![basicmotions(file)],
        rate_hz: 10.0,
        position: "wrist_r".into(),
    }
}

fn options(out: &Path, config: TokenizerConfig) -> TrainOptions {
    TrainOptions {
        config,
        source: uea("BasicMotions_TRAIN.ts"),
        split: SplitSpec::Test {
            path: basicmotions("BasicMotions_TEST.ts"),
        },
        out: out.to_owned(),
        resume: false,
        device: DeviceChoice::Cpu,
    }
}

/// A batch of smooth random signals; the second half lacks free acceleration.
fn batch(b: i64, len: i64) -> (Tensor, Tensor) {
    tch::manual_seed(7);
    let walk = Tensor::randn([b, 9, len], (Kind::Float, Device::Cpu)).cumsum(2, Kind::Float);
    // z-scored per chunk and channel, as training data are (near enough).
    let x =
        (&walk - walk.mean_dim(2, true, Kind::Float)) / walk.std_dim(2, true, true).clamp_min(1e-3);
    let groups = Tensor::ones([b, 3], (Kind::Float, Device::Cpu));
    let _ = groups
        .narrow(0, b / 2, b - b / 2)
        .narrow(1, 1, 1)
        .fill_(0.0);
    let mask = groups.repeat_interleave_self_int(3, 1, None).unsqueeze(-1);
    (x * mask, groups)
}

#[test]
fn every_parameter_of_every_variant_gets_a_finite_nonzero_gradient() {
    for variant in Variant::ALL {
        let vs = nn::VarStore::new(Device::Cpu);
        let config = TokenizerConfig {
            variant,
            ..TokenizerConfig::default()
        };
        let model = SpectralVqVae::new(&vs.root(), &config, 60, Device::Cpu);
        let (x, g) = batch(16, 60);
        model.pass(&x, &g).losses.total.backward();
        for (name, t) in vs.variables() {
            let grad = t.grad();
            assert!(grad.defined(), "{variant:?} {name}: no gradient");
            let abs = grad.abs().sum(Kind::Double).double_value(&[]);
            let finite = grad.isfinite().all().int64_value(&[]) == 1;
            assert!(
                finite && abs > 0.0,
                "{variant:?} {name}: gradient |g|₁ = {abs}"
            );
        }
    }
}

#[test]
fn one_batch_is_overfit() {
    // The weights' draw: libtorch's default generator is not the same at every start.
    tch::manual_seed(3);
    let vs = nn::VarStore::new(Device::Cpu);
    let config = TokenizerConfig {
        codebook: 16,
        ..TokenizerConfig::default()
    };
    let mut model = SpectralVqVae::new(&vs.root(), &config, 60, Device::Cpu);
    let (x, g) = batch(16, 60);
    let r = tch::no_grad(|| model.encode(&x, &g));
    model.init_codebook(&r, 10, 0);
    let mut adam =
        narrated_model::nn::Adam::new(&vs, narrated_model::nn::adam::AdamConfig::default());
    let mut rng = narrated_dataset::rng::SplitMix64::new(1);
    let first = model.pass(&x, &g).losses.time.double_value(&[]);
    let mut usage = vec![0u64; 16];
    for step in 1..=800 {
        let pass = model.pass(&x, &g);
        adam.zero_grad();
        pass.losses.total.backward();
        adam.step();
        for c in Vec::<i64>::try_from(&pass.codes).unwrap() {
            usage[c as usize] += 1;
        }
        // Dead codes restart for the first 600 steps only: a restart re-seats codes and
        // costs reconstruction until the decoder follows, so one just before the final
        // pass measured the restart, not the fit (time ℓ1 / first 0.19-0.37 over five
        // draws with restarts to the end; 0.22-0.28 over draws 3-7 with this schedule).
        if step % 25 == 0 && step <= 600 {
            model.restart_dead(&usage, &pass.latents, &mut rng);
            usage.fill(0);
        }
    }
    let last = model.pass(&x, &g);
    let time = last.losses.time.double_value(&[]);
    let codes = Vec::<i64>::try_from(&last.codes).unwrap();
    eprintln!("time ℓ1 {first} → {time}, codes {codes:?}");
    // 16 chunks, 16 codes: memorised, the reconstruction error falls to a small fraction.
    assert!(time < 0.35 * first, "time ℓ1 {first} → {time}");
}

#[test]
fn an_interrupted_run_resumes_to_the_same_weights() {
    let dir = tempfile::tempdir().unwrap();
    let config = TokenizerConfig {
        max_epochs: 4,
        patience: 100,
        ..TokenizerConfig::default()
    };
    let straight = dir.path().join("straight");
    tokenizer::train(&options(&straight, config.clone()), &NoProgress).unwrap();
    let resumed = dir.path().join("resumed");
    let short = TokenizerConfig {
        max_epochs: 2,
        ..config.clone()
    };
    tokenizer::train(&options(&resumed, short), &NoProgress).unwrap();
    // A second start without --resume is refused.
    let again = tokenizer::train(&options(&resumed, config.clone()), &NoProgress);
    assert!(again.is_err());
    let mut opts = options(&resumed, config);
    opts.resume = true;
    tokenizer::train(&opts, &NoProgress).unwrap();
    for file in [
        "last-0004.safetensors",
        "optimizer-0004.safetensors",
        "metrics.jsonl",
    ] {
        let a = fs_err::read(straight.join(file)).unwrap();
        let b = fs_err::read(resumed.join(file)).unwrap();
        if Path::new(file).extension().is_some_and(|e| e == "jsonl") {
            // Epoch timings differ; everything else matches.
            let strip = |t: &[u8]| {
                String::from_utf8_lossy(t)
                    .lines()
                    .map(|l| l.split(",\"seconds\"").next().unwrap_or("").to_owned())
                    .collect::<Vec<_>>()
            };
            assert_eq!(strip(&a), strip(&b));
        } else {
            assert!(a == b, "{file} differs after resuming");
        }
    }
    assert!(!resumed.join("last-0002.safetensors").exists());
}

#[test]
fn basicmotions_tokens_classify_the_four_activities() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let config = TokenizerConfig {
        max_epochs: 60,
        ..TokenizerConfig::default()
    };
    let report = tokenizer::train(&options(&run, config), &NoProgress).unwrap();
    let test = report.test.as_ref().unwrap();
    assert!(test.active_codes >= 16, "{report:#?}");
    // The assigned code's decoding is one of the K candidates the best code is taken from.
    assert!(
        test.best_code_time_l1 > 0.0 && test.best_code_time_l1 <= test.time_l1 + 1e-6,
        "{report:#?}"
    );
    let (train_rows, _) =
        tokens::tokenize(&run, &uea("BasicMotions_TRAIN.ts"), Device::Cpu).unwrap();
    let (test_rows, meta) =
        tokens::tokenize(&run, &uea("BasicMotions_TEST.ts"), Device::Cpu).unwrap();
    assert_eq!(meta.tokens, 200, "40 cases × 5 chunks of 2 s");
    let tr: Vec<_> = probe::case_histograms(&train_rows, 128)
        .into_values()
        .collect();
    let te: Vec<_> = probe::case_histograms(&test_rows, 128)
        .into_values()
        .collect();
    assert_eq!((tr.len(), te.len()), (40, 40));
    let acc = probe::accuracy(&tr, &te);
    assert!(acc >= 0.9, "linear probe accuracy {acc}; {report:#?}");
}
