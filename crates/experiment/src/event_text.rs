//! The plain text of experiment events: the line a log of the study shows for each
//! ([`Event::line`]), and the message of the job-progress bar ([`jobs_message`]).

use crate::Event;
use crate::replicate_progress::ReplicateProgress;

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

/// A simulation bar per side, training's bar, the job-progress bar with [`jobs_message`], and
/// each event's [`Event::line`] on stderr.
impl steerlab_data::progress::Progress for Event<'_> {
    fn show(&self) -> Vec<steerlab_data::progress::Show> {
        use steerlab_data::progress::Show;
        match self {
            Event::Simulating {
                side,
                frames,
                total,
            } => vec![Show::Bar {
                id: "sim",
                label: format!("{} sim", side.as_str()),
                total: *total as u64,
                position: *frames as u64,
                message: None,
            }],
            Event::Train(t) => steerlab_data::progress::Progress::show(t),
            Event::Jobs {
                done,
                running,
                waiting,
                eta_s,
                replicates,
            } => vec![Show::Bar {
                id: "jobs",
                label: "jobs".into(),
                total: (done + running + waiting) as u64,
                position: *done as u64,
                message: Some(jobs_message(*running, *waiting, *eta_s, replicates)),
            }],
            e => {
                let clear = matches!(e, Event::Data { .. }).then_some(Show::Clear("sim"));
                clear.into_iter().chain(e.line().map(Show::Log)).collect()
            }
        }
    }
}

/// `2 running, 5 waiting, ETA 3.5 min; pilotnet 1/3 replicates, …`: the job counts beside the
/// progress bar of a graph, then the replicates ([`ReplicateProgress::message`]).
pub fn jobs_message(
    running: usize,
    waiting: usize,
    eta_s: Option<f64>,
    replicates: &[ReplicateProgress],
) -> String {
    let eta = eta_s.map_or("ETA after the first job of each kind".into(), |s| {
        format!("ETA {:.1} min", s / 60.0)
    });
    let mut s = format!("{running} running, {waiting} waiting, {eta}");
    for r in replicates {
        s += "; ";
        s += &r.message();
    }
    s
}
