//! File ▸ Render frames…: the graph at full resolution written in the background, as
//! `gasfx run` writes it, with its progress polled each UI frame.

use super::App;
use crate::live::{self, RenderEvent};
use std::path::PathBuf;
use std::sync::mpsc::Receiver;

pub(super) struct RenderJob {
    pub(super) events: Receiver<RenderEvent>,
    pub(super) frame: i64,
    pub(super) last: i64,
    pub(super) out_dir: PathBuf,
}

impl App {
    /// Writes the graph's frames at full resolution, as `gasfx run` does (compiled on
    /// the render thread: a mesh is sampled there, not on the UI thread).
    pub fn render_frames(&mut self, out_dir: PathBuf) {
        let (first, last) = self.doc.graph.frames;
        self.render_job = Some(RenderJob {
            events: live::start_render(
                self.doc.graph.clone(),
                self.file_name(),
                1.0,
                out_dir.clone(),
            ),
            frame: first - 1,
            last,
            out_dir,
        });
    }

    pub(super) fn poll_render(&mut self) {
        let Some(job) = &mut self.render_job else {
            return;
        };
        let mut done = None;
        for ev in job.events.try_iter() {
            match ev {
                RenderEvent::Frame { frame, last } => {
                    job.frame = frame;
                    job.last = last;
                }
                RenderEvent::Done { frames, out_dir } => {
                    done = Some(format!("rendered {frames} frames to {}", out_dir.display()))
                }
                RenderEvent::Failed(e) => done = Some(format!("render failed: {e}")),
                RenderEvent::Refused(e) => done = Some(format!("cannot render: {e}")),
            }
        }
        if let Some(msg) = done {
            self.status = Some(msg);
            self.render_job = None;
        }
    }
}
