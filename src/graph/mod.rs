//! The document: node kinds and their parameter specifications, typed ports, links,
//! validation, and RON load/save through versioned file types.

pub mod document;
pub mod error;
mod file;
pub mod keys;
mod migrate;
pub mod spec;
mod validate;
mod values;

pub use document::{Comment, Graph, Link, Node, PortRef};
pub use error::{ErrorKind, GraphError};
pub use file::{load_draft_file, load_draft_str, load_file, load_str, locate};
pub use migrate::FORMAT_VERSION;
pub use spec::{NodeSpec, ParamKind, ParamSpec, ParamValue, PortType, catalogue, find_spec};
pub use validate::topological_order;
pub use values::{apply_override, check_value, convert_value, parse_value};
