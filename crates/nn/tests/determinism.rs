//! libtorch's deterministic mode (`--deterministic`): the switch reaches libtorch and reads
//! back, training of both architectures runs under it on the CPU (no operation of theirs lacks
//! a deterministic implementation), changes nothing there (same weights, bit for bit), and is
//! recorded in the run's provenance. Its own test binary: the mode is process-wide.

mod common;

use steerlab_nn::Arch;
use steerlab_nn::backend::{deterministic, set_deterministic};
use steerlab_nn::safetensors::SafeTensorsFile;
use steerlab_nn::train::{TrainConfig, TrainOptions, files, train};

#[test]
fn deterministic_mode_reads_back_changes_nothing_on_the_cpu_and_is_recorded() {
    tch::set_num_threads(1);
    let (dir, ds) = common::tiny(24, 1);
    let run = |arch: Arch, name: &str| {
        let cfg = TrainConfig {
            batch_size: 8,
            epochs: 1,
            ..TrainConfig::new(arch)
        };
        let out = dir.path().join(name);
        train(&cfg, &ds, &out, None, &TrainOptions::default(), &mut |_| {}).unwrap();
        out
    };
    assert!(!deterministic(), "off by default");
    let plain = [run(Arch::PilotNet, "p"), run(Arch::ResNet18, "r")];
    set_deterministic(true).unwrap();
    assert!(deterministic());
    let det = [run(Arch::PilotNet, "p-det"), run(Arch::ResNet18, "r-det")];
    set_deterministic(false).unwrap();
    assert!(!deterministic());
    for (a, b) in plain.iter().zip(&det) {
        let (fa, fb) = (
            SafeTensorsFile::read(a.join(files::BEST)).unwrap(),
            SafeTensorsFile::read(b.join(files::BEST)).unwrap(),
        );
        assert!(!fa.tensors().is_empty());
        for n in fa.tensors().keys() {
            assert!(
                fa.tensor(n).unwrap().equal(&fb.tensor(n).unwrap()),
                "{}: tensor {n} differs under deterministic mode",
                b.display()
            );
        }
        let provenance =
            |d: &std::path::Path| std::fs::read_to_string(d.join(files::PROVENANCE)).unwrap();
        assert!(
            !provenance(a).contains("deterministic"),
            "{}",
            provenance(a)
        );
        assert!(
            provenance(b).contains("\"deterministic\": true"),
            "{}",
            provenance(b)
        );
    }
}
