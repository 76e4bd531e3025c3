//! File ▸ Render frames…: the graph at full resolution written in the background, as
//! `gasfx run` writes it, with its progress polled each UI frame.

use super::App;
use crate::compile;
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
    /// Writes the graph's frames at full resolution, as `gasfx run` does.
    pub fn render_frames(&mut self, out_dir: PathBuf) {
        match compile::compile(&self.doc.graph, &self.file_name(), 1.0) {
            Ok(s) => {
                let (first, last) = s.frames;
                self.render_job = Some(RenderJob {
                    events: live::start_render(s, out_dir.clone()),
                    frame: first - 1,
                    last,
                    out_dir,
                });
            }
            Err(e) => self.status = Some(format!("cannot render: {e}")),
        }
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
            }
        }
        if let Some(msg) = done {
            self.status = Some(msg);
            self.render_job = None;
        }
    }
}
