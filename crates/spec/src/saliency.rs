//! Saliency settings: the method, Integrated Gradients' steps, rule and baseline, SmoothGrad's
//! noise, and their ranges. The computations are in `steerlab_nn::saliency`, whose module docs
//! give the conventions (Captum's).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::{Result, SpecError};
pub use crate::quadrature::Integration;

/// Default σ of the [`Baseline::Blur`] baseline, pixels of the 66×200 input.
pub const DEFAULT_BLUR_SIGMA_PX: f64 = 5.0;

/// Largest accepted σ of the blur baseline, pixels.
pub const MAX_BLUR_SIGMA_PX: f64 = 100.0;

/// The baseline x′ of Integrated Gradients; see the module docs for the values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Baseline {
    /// An all-black RGB frame: model input (−1, 0.00392, 0.00392) (the default).
    #[default]
    Black,
    /// The input Gaussian-blurred per channel.
    Blur,
    /// A uniform mid-grey RGB (128, 128, 128) frame: model input 0.00392 in every plane.
    Uniform,
}

impl Baseline {
    /// Every baseline.
    pub const ALL: [Baseline; 3] = [Baseline::Black, Baseline::Blur, Baseline::Uniform];

    /// The name used on the command line and in configs (`black`, `blur`, `uniform`).
    pub fn as_str(self) -> &'static str {
        match self {
            Baseline::Black => "black",
            Baseline::Blur => "blur",
            Baseline::Uniform => "uniform",
        }
    }
}

impl fmt::Display for Baseline {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Baseline {
    type Err = SpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let norm = s.to_ascii_lowercase();
        Baseline::ALL
            .into_iter()
            .find(|b| b.as_str() == norm)
            .ok_or_else(|| SpecError::UnknownOption {
                what: "baseline".into(),
                name: s.into(),
                expected: Baseline::ALL.map(Baseline::as_str).join(", "),
            })
    }
}

/// Checks σ of the blur baseline: finite and in (0, [`MAX_BLUR_SIGMA_PX`]].
pub fn check_blur_sigma(sigma_px: f64) -> Result<()> {
    if sigma_px.is_finite() && sigma_px > 0.0 && sigma_px <= MAX_BLUR_SIGMA_PX {
        Ok(())
    } else {
        Err(SpecError::InvalidConfig {
            key: "blur_sigma_px".into(),
            value: sigma_px.to_string(),
            reason: format!("must be a number of pixels in (0, {MAX_BLUR_SIGMA_PX}]"),
        })
    }
}

/// Default number of integration steps (Captum's `n_steps`).
pub const DEFAULT_STEPS: usize = 50;

/// Largest accepted number of integration steps.
pub const MAX_STEPS: usize = 100_000;

/// Options of Integrated Gradients (`steerlab_nn::saliency::integrated_gradients`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IgOptions {
    /// Integration steps (points on the path per image), default 50; ≥ 1 for Gauss–Legendre,
    /// ≥ 2 for the Riemann rules.
    pub steps: usize,
    /// The quadrature rule, default Gauss–Legendre.
    pub integration: Integration,
    /// Interpolation points per forward/backward pass (≥ 1), default 50.
    pub batch: usize,
}

impl Default for IgOptions {
    fn default() -> Self {
        Self {
            steps: DEFAULT_STEPS,
            integration: Integration::GaussLegendre,
            batch: 50,
        }
    }
}

impl IgOptions {
    /// Checks `steps` (for the rule, ≤ [`MAX_STEPS`]) and `batch` (≥ 1).
    pub fn validate(&self) -> Result<()> {
        if self.steps > MAX_STEPS {
            return Err(SpecError::InvalidConfig {
                key: "steps".into(),
                value: self.steps.to_string(),
                reason: format!("must be at most {MAX_STEPS}"),
            });
        }
        if self.steps < self.integration.min_steps() {
            self.integration.points_and_weights(self.steps)?; // the error naming the rule
        }
        check_batch(self.batch)
    }
}

/// Checks a batch size (≥ 1).
pub fn check_batch(batch: usize) -> Result<()> {
    if batch >= 1 {
        Ok(())
    } else {
        Err(SpecError::InvalidConfig {
            key: "batch".into(),
            value: batch.to_string(),
            reason: "must be at least 1".into(),
        })
    }
}

/// SmoothGrad options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothGradOptions {
    /// Noisy samples per image (≥ 1).
    pub samples: usize,
    /// σ of the noise as a fraction of the input range (finite, ≥ 0; σ = fraction × 2).
    pub stdev_fraction: f64,
    /// Points per forward/backward pass (≥ 1).
    pub batch: usize,
    /// Seed of the noise.
    pub seed: u64,
}

/// Checks SmoothGrad's options: samples in 1..=10 000, σ fraction finite in [0, 10].
pub fn check_smoothgrad(samples: usize, stdev_fraction: f64) -> Result<()> {
    if !(1..=10_000).contains(&samples) {
        return Err(SpecError::InvalidConfig {
            key: "smoothgrad_samples".into(),
            value: samples.to_string(),
            reason: "must be in 1..=10000".into(),
        });
    }
    if !(stdev_fraction.is_finite() && (0.0..=10.0).contains(&stdev_fraction)) {
        return Err(SpecError::InvalidConfig {
            key: "smoothgrad_stdev".into(),
            value: stdev_fraction.to_string(),
            reason: "must be a fraction of the input range in [0, 10]".into(),
        });
    }
    Ok(())
}

/// Default of [`SaliencyConfig::smoothgrad_samples`].
pub const DEFAULT_SMOOTHGRAD_SAMPLES: usize = 25;
/// Default of [`SaliencyConfig::smoothgrad_stdev`] (15 % of the input range: σ = 0.3).
pub const DEFAULT_SMOOTHGRAD_STDEV: f64 = 0.15;
/// Default of [`SaliencyConfig::batch`]: one PilotNet image's 50 IG points per pass.
pub const DEFAULT_BATCH: usize = 50;

/// The saliency method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Method {
    /// Integrated Gradients (the default, the paper's method).
    #[default]
    #[serde(rename = "ig")]
    IntegratedGradients,
    /// The absolute gradient of the output.
    #[serde(rename = "gradient")]
    Gradient,
    /// SmoothGrad over the absolute gradient.
    #[serde(rename = "smoothgrad")]
    SmoothGrad,
    /// VisualBackProp (PilotNet only).
    #[serde(rename = "visualbackprop")]
    VisualBackProp,
}

impl Method {
    /// Every method.
    pub const ALL: [Method; 4] = [
        Method::IntegratedGradients,
        Method::Gradient,
        Method::SmoothGrad,
        Method::VisualBackProp,
    ];

    /// The name used on the command line, in configs and files (`ig`, `gradient`,
    /// `smoothgrad`, `visualbackprop`).
    pub fn as_str(self) -> &'static str {
        match self {
            Method::IntegratedGradients => "ig",
            Method::Gradient => "gradient",
            Method::SmoothGrad => "smoothgrad",
            Method::VisualBackProp => "visualbackprop",
        }
    }

    /// Whether the method produces per-element attributions (all but VisualBackProp).
    pub fn has_attributions(self) -> bool {
        self != Method::VisualBackProp
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Method {
    type Err = SpecError;

    /// Parses the name (case-insensitive; `integrated-gradients` and `vbp` are accepted too).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let norm = s.to_ascii_lowercase().replace('_', "-");
        let alias = match norm.as_str() {
            "integrated-gradients" => "ig",
            "vbp" => "visualbackprop",
            other => other,
        };
        Method::ALL
            .into_iter()
            .find(|m| m.as_str() == alias)
            .ok_or_else(|| SpecError::UnknownOption {
                what: "saliency method".into(),
                name: s.into(),
                expected: Method::ALL.map(Method::as_str).join(", "),
            })
    }
}

/// How saliency is computed; see the module docs for the conventions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SaliencyConfig {
    /// The method (default `ig`).
    pub method: Method,
    /// IG: integration steps per image (default 50; ≥ 1 for Gauss–Legendre, ≥ 2 for the
    /// Riemann rules, ≤ 100 000).
    pub steps: usize,
    /// IG: the quadrature rule (default `gauss-legendre`).
    pub integration: Integration,
    /// IG: the baseline (default `black`).
    pub baseline: Baseline,
    /// IG with the `blur` baseline: σ of the Gaussian, pixels (default 5; in (0, 100]).
    pub blur_sigma_px: f64,
    /// Points (interpolation points, noisy samples or images) per forward/backward pass
    /// (default 50, ≥ 1). Larger batches are faster up to memory: a PilotNet point needs
    /// about 1 MB of activations, a ResNet-18 point about 10 MB.
    pub batch: usize,
    /// SmoothGrad: noisy samples per image (default 25; 1..=10 000).
    pub smoothgrad_samples: usize,
    /// SmoothGrad: σ of the noise as a fraction of the input range [-1, 1] (default 0.15,
    /// i.e. σ = 0.3 in input units; in [0, 10]).
    pub smoothgrad_stdev: f64,
    /// Seed of SmoothGrad's noise (default 0).
    pub seed: u64,
}

impl Default for SaliencyConfig {
    fn default() -> Self {
        Self {
            method: Method::IntegratedGradients,
            steps: DEFAULT_STEPS,
            integration: Integration::GaussLegendre,
            baseline: Baseline::Black,
            blur_sigma_px: DEFAULT_BLUR_SIGMA_PX,
            batch: DEFAULT_BATCH,
            smoothgrad_samples: DEFAULT_SMOOTHGRAD_SAMPLES,
            smoothgrad_stdev: DEFAULT_SMOOTHGRAD_STDEV,
            seed: 0,
        }
    }
}

impl SaliencyConfig {
    /// The default configuration of `method`.
    pub fn new(method: Method) -> Self {
        Self {
            method,
            ..Self::default()
        }
    }

    /// Checks every field's range (all of them, whichever the method, so a bad value in a
    /// config file is reported even when unused).
    pub fn validate(&self) -> Result<()> {
        self.ig_options().validate()?;
        check_blur_sigma(self.blur_sigma_px)?;
        check_smoothgrad(self.smoothgrad_samples, self.smoothgrad_stdev)
    }

    /// The Integrated Gradients options of this configuration.
    pub fn ig_options(&self) -> IgOptions {
        IgOptions {
            steps: self.steps,
            integration: self.integration,
            batch: self.batch,
        }
    }

    /// The SmoothGrad options of this configuration.
    pub fn smoothgrad_options(&self) -> SmoothGradOptions {
        SmoothGradOptions {
            samples: self.smoothgrad_samples,
            stdev_fraction: self.smoothgrad_stdev,
            batch: self.batch,
            seed: self.seed,
        }
    }
}

/// Averages of a saliency explanation (`steerlab_nn::saliency::Explanation`), for logs and
/// result files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExplanationSummary {
    /// The method.
    pub method: Method,
    /// Number of images.
    pub images: usize,
    /// Number of images whose map is all zero (left out of the mean map).
    pub zero_maps: usize,
    /// Mean prediction, degrees.
    pub mean_f_x_deg: f64,
    /// IG: mean `f(x′)`, degrees.
    pub mean_f_baseline_deg: Option<f64>,
    /// IG: mean `|δ|`, degrees.
    pub mean_abs_delta_deg: Option<f64>,
    /// IG: mean `|δ| / |f(x) − f(x′)|` over the images where `f(x) ≠ f(x′)`.
    pub mean_delta_rel: Option<f64>,
    /// IG: the largest relative gap.
    pub max_delta_rel: Option<f64>,
}
