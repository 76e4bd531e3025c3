//! The artist's application: node editor, inspector, viewport and transport around one
//! document. It drives the same compiler and executor as `gasfx run` (through
//! `crate::live`), edits through `crate::edit`, and saves exactly the RON `gasfx run`
//! reads. Only this module and its children import egui.
//!
//! `app` holds the state and the per-frame loop; `editing` turns editor actions into
//! document edits; `shortcuts` the keyboard; `files` opening, saving, the recent list and
//! the unsaved-changes question; `render_job` the full-resolution render in the
//! background; `compiler` the compiles of the edited graph on their own thread; `panels` the menu bar, transport, inspector and node finder; `graph_view`,
//! `viewport` and `params` the node editor, the GPU viewport and the parameter widgets.

mod app;
mod compiler;
mod editing;
mod files;
mod graph_view;
mod panels;
mod params;
mod render_job;
mod shortcuts;
pub mod viewport;

pub use app::{App, PathPrompt, PathPurpose, TIMELINE_BYTES};
pub use files::SCENES;
pub use graph_view::{Action, pin_position, title_position};

use crate::edit::Document;
use eframe::egui;
use std::path::PathBuf;

/// How the app starts.
#[derive(Debug, Clone, Default)]
pub struct Options {
    pub graph: Option<PathBuf>,
    /// Start simulating at once.
    pub play: bool,
    /// Preview resolution (the grid node's resolution times this).
    pub scale: f32,
}

/// Opens the window; returns when it closes.
pub fn run(opts: Options) -> Result<(), String> {
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1440.0, 900.0])
            .with_title("gasfx"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let doc = match &opts.graph {
        Some(p) => Document::open(p).map_err(|e| e.to_string())?,
        None => Document::untitled(),
    };
    eframe::run_native(
        "gasfx",
        native,
        Box::new(move |cc| Ok(Box::new(App::new(cc, doc, &opts)))),
    )
    .map_err(|e| format!("cannot open the window: {e}"))
}
