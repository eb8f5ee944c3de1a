//! What an evaluation says: its metrics line and the warning of a collapsed model.

use crate::eval::EvalReport;

impl EvalReport {
    /// `450 frames of test: MSE …, RMSE …, MAE …, Pearson r …, slope …, bias … deg` (`—` for
    /// a figure that is undefined).
    pub fn metrics_line(&self) -> String {
        let f = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.4}"));
        format!(
            "{} frames of {}: MSE {:.4} deg², RMSE {:.4} deg, MAE {:.4} deg, Pearson r {}, slope {}, bias {} deg",
            self.count,
            self.split.name(),
            self.mse_deg2,
            self.rmse_deg,
            self.mae_deg,
            f(self.pearson_r),
            f(self.slope),
            f(self.bias_deg)
        )
    }

    /// The warning of a model whose predictions barely vary ([`EvalReport::collapsed`]).
    pub fn collapse_warning(&self) -> Option<String> {
        self.collapsed.then(|| format!(
            "warning: predictions barely vary (sd {:.3} deg vs truth {:.3} deg): the model has collapsed to a near-constant angle",
            self.pred_std_deg, self.truth_std_deg
        ))
    }
}
