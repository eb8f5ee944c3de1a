//! The plain text of experiment events: the line a log of the study shows for each
//! ([`Event::line`]), and the message of the job-progress bar ([`jobs_message`]).

use crate::Event;

impl Event<'_> {
    /// The line this event shows in a log, if it has one (progress events — simulation,
    /// training, the job counts — and a job's start have none).
    pub fn line(&self) -> Option<String> {
        Some(match self {
            Event::Data { side, path } => format!("{} data: {}", side.as_str(), path.display()),
            Event::RunSkipped { name } => format!("{name}: complete, skipped"),
            Event::RunStarted { name, epochs, data } => {
                format!("{name}: training {epochs} epochs on {}", data.as_str())
            }
            Event::Attention {
                name,
                method,
                images,
            } => format!("{name}: {method} of {images} test images"),
            Event::Note(n) => (*n).to_string(),
            Event::JobFinished { id, seconds } => format!("done {id} ({seconds:.1} s)"),
            _ => return None,
        })
    }
}

/// `2 running, 5 waiting, ETA 3.5 min`: the job counts beside the progress bar of a graph.
pub fn jobs_message(running: usize, waiting: usize, eta_s: Option<f64>) -> String {
    let eta = eta_s.map_or("ETA after the first job of each kind".into(), |s| {
        format!("ETA {:.1} min", s / 60.0)
    });
    format!("{running} running, {waiting} waiting, {eta}")
}
