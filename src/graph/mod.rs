//! The document: node kinds and their parameter specifications, typed ports, links,
//! validation, and RON load/save through versioned file types.

pub mod document;
pub mod error;
pub mod keys;
pub mod spec;

pub use document::{
    Comment, FORMAT_VERSION, Graph, Link, Node, PortRef, apply_override, load_draft_file,
    load_draft_str, load_file, load_str,
};
pub use error::{ErrorKind, GraphError};
pub use spec::{NodeSpec, ParamKind, ParamSpec, ParamValue, PortType, catalogue, find_spec};
