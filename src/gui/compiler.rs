//! The editor's compiles, on a thread of their own: an edit hands the graph over and the
//! UI goes on drawing; a mesh node reads and samples its file there, not on the UI
//! thread. Edits made while a compile runs are coalesced: the thread takes the newest
//! graph waiting. A result comes back as final (the newest graph asked for) or as an
//! interim one (an edit made since is still compiling), which the app applies only where
//! it changes live parameters, so a slider dragged over a slow graph moves the
//! simulation as the compiles come in, not only when the drag pauses.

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
    /// Whether it is the newest graph asked for (else an edit made since is compiling).
    pub last: bool,
}

pub struct Compiler {
    asks: Sender<Ask>,
    done: Receiver<(u64, Compiled)>,
    /// The newest graph asked for.
    asked: u64,
    /// The newest result handed out.
    given: u64,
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
                        last: false,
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
            given: 0,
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

    /// The newest result that is in and newer than the last one handed out (older ones
    /// are dropped), marked `last` where it is the newest graph asked for.
    pub fn poll(&mut self) -> Option<Compiled> {
        let c = newest(self.done.try_iter(), self.asked, &mut self.given)?;
        if c.last {
            self.busy = false;
        }
        Some(c)
    }

    /// Whether a compile the app waits for is running.
    pub fn busy(&self) -> bool {
        self.busy
    }
}

/// Of the results that came in (by ask id, in order), the newest one newer than `given`,
/// marked `last` where it answers `asked`; `given` moves up to it.
fn newest(
    results: impl Iterator<Item = (u64, Compiled)>,
    asked: u64,
    given: &mut u64,
) -> Option<Compiled> {
    let (id, mut c) = results.filter(|(id, _)| *id > *given).last()?;
    *given = id;
    c.last = id == asked;
    Some(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn done(id: u64) -> (u64, Compiled) {
        let graph = crate::edit::starter_graph();
        let result = compile::compile(&graph, "t", 0.25);
        (
            id,
            Compiled {
                graph,
                result,
                last: false,
            },
        )
    }

    #[test]
    fn an_interim_result_is_handed_out_once_and_the_newest_is_last() {
        let mut given = 0;
        // two edits asked for; the first is in: interim
        let c = newest([done(1)].into_iter(), 2, &mut given).unwrap();
        assert!(!c.last && given == 1);
        // nothing newer: nothing
        assert!(newest([done(1)].into_iter(), 2, &mut given).is_none());
        // several in at once: only the newest, final
        let c = newest([done(1), done(2)].into_iter(), 2, &mut given).unwrap();
        assert!(c.last && given == 2);
        assert!(newest(std::iter::empty(), 2, &mut given).is_none());
    }
}
