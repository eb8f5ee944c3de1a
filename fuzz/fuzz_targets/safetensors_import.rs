//! Fuzz target: importing a safetensors file into PilotNet (`train --init-weights`), loading it
//! as a checkpoint with Adam state (`train --resume`, `--init RUN`) and reading its metadata
//! only (`eval`, `export`). The whole input is the file. Any error is fine; a panic, or an
//! import that reports success with a target scale that is not a positive finite number, is a
//! finding.
#![no_main]

use std::cell::RefCell;

use libfuzzer_sys::fuzz_target;
use steerlab_fuzz::put;
use steerlab_nn::checkpoint::{import_safetensors, load_checkpoint, read_checkpoint_meta};
use steerlab_nn::{Adam, AdamConfig, Arch, ModelConfig, SteeringModel};

thread_local! {
    static MODEL: RefCell<(SteeringModel, Adam)> = RefCell::new({
        tch::set_num_threads(1);
        let model = ModelConfig::new(Arch::PilotNet).init(tch::Device::Cpu).expect("PilotNet");
        let adam = Adam::new(model.var_store(), AdamConfig::default()).expect("Adam");
        (model, adam)
    });
}

fuzz_target!(|data: &[u8]| {
    let path = put("w.safetensors", data);
    MODEL.with(|m| {
        let (model, adam) = &mut *m.borrow_mut();
        if let Ok(report) = import_safetensors(model, &path) {
            if let Some(s) = report.target_scale_deg {
                assert!(s.is_finite() && s > 0.0, "accepted target scale {s}");
            }
        }
        let _ = read_checkpoint_meta(&path);
        let _ = load_checkpoint(&path, model, Some(adam));
    });
});
