//! The editor's compiles, on a thread of their own: an edit hands the graph over and the
//! UI goes on drawing; a mesh node reads and samples its file there, not on the UI
//! thread. Edits made while a compile runs are coalesced: the thread takes the newest
//! graph waiting, and the app applies only the result of the newest graph it asked for.

use crate::compile::{self, Schedule};
use crate::graph::{ErrorKind, Graph, GraphError};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

struct Ask {
    id: u64,
    graph: Graph,
    file: String,
    scale: f32,
}

/// A finished compile.
pub struct Compiled {
    /// The graph it compiled.
    pub graph: Graph,
    pub result: Result<Schedule, GraphError>,
}

pub struct Compiler {
    asks: Sender<Ask>,
    done: Receiver<(u64, Compiled)>,
    /// The newest graph asked for.
    asked: u64,
    /// Whether its result is still to come.
    busy: bool,
}

impl Compiler {
    /// Starts the compile thread; `waker` is called when a result is ready (the app asks
    /// for a repaint). The thread ends when the compiler is dropped.
    pub fn start(waker: Arc<dyn Fn() + Send + Sync>) -> Self {
        let (asks, rx) = channel::<Ask>();
        let (tx, done) = channel();
        std::thread::Builder::new()
            .name("gasfx-compile".into())
            .spawn(move || {
                while let Ok(mut ask) = rx.recv() {
                    // only the newest edit matters
                    while let Ok(newer) = rx.try_recv() {
                        ask = newer;
                    }
                    // a panic in a node's compile must not leave the editor waiting
                    // forever: it comes back as the graph's error
                    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        compile::compile(&ask.graph, &ask.file, ask.scale)
                    }))
                    .unwrap_or_else(|_| {
                        Err(GraphError::new(
                            ErrorKind::Structure,
                            &ask.file,
                            "the graph's compile failed (a bug in gasfx: please report it)",
                        ))
                    });
                    let compiled = Compiled {
                        graph: ask.graph,
                        result,
                    };
                    if tx.send((ask.id, compiled)).is_err() {
                        break;
                    }
                    waker();
                }
            })
            .expect("spawn the compile thread");
        Self {
            asks,
            done,
            asked: 0,
            busy: false,
        }
    }

    /// Asks for `graph` compiled (at `scale`, errors naming `file`).
    pub fn ask(&mut self, graph: Graph, file: String, scale: f32) {
        self.asked += 1;
        self.busy = true;
        // the thread ends only with the compiler, so it is listening
        let _ = self.asks.send(Ask {
            id: self.asked,
            graph,
            file,
            scale,
        });
    }

    /// The result for the newest graph asked for, once it is in (older ones are dropped).
    pub fn poll(&mut self) -> Option<Compiled> {
        let mut newest = None;
        for (id, c) in self.done.try_iter() {
            if id == self.asked {
                newest = Some(c);
            }
        }
        if newest.is_some() {
            self.busy = false;
        }
        newest
    }

    /// Whether a compile the app waits for is running.
    pub fn busy(&self) -> bool {
        self.busy
    }
}
