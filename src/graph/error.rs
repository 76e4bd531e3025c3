//! Load, validation and compile errors: what went wrong, where (file, line, column, node,
//! parameter) and how to fix it.

use std::fmt;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ErrorKind {
    Io,
    Syntax,
    Version,
    DuplicateNode,
    BadNodeId,
    UnknownKind,
    UnknownParam,
    MissingParam,
    BadValue,
    BadLink,
    PortTypeMismatch,
    TooManyLinks,
    Cycle,
    UnconnectedInput,
    /// The graph is valid as a document but cannot be compiled into a schedule.
    Structure,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GraphError {
    pub kind: ErrorKind,
    pub file: String,
    /// 1-based line and column, when known.
    pub pos: Option<(usize, usize)>,
    pub node: Option<String>,
    pub param: Option<String>,
    pub message: String,
    /// How to fix it.
    pub hint: String,
}

impl GraphError {
    pub fn new(kind: ErrorKind, file: &str, message: impl Into<String>) -> Self {
        Self {
            kind,
            file: file.to_string(),
            pos: None,
            node: None,
            param: None,
            message: message.into(),
            hint: String::new(),
        }
    }
    pub fn at(mut self, pos: Option<(usize, usize)>) -> Self {
        self.pos = pos;
        self
    }
    pub fn node(mut self, node: &str) -> Self {
        self.node = Some(node.to_string());
        self
    }
    pub fn param(mut self, param: &str) -> Self {
        self.param = Some(param.to_string());
        self
    }
    pub fn hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = hint.into();
        self
    }
}

impl fmt::Display for GraphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some((l, c)) = self.pos {
            write!(f, ":{l}:{c}")?;
        }
        write!(f, ": ")?;
        match (&self.node, &self.param) {
            (Some(n), Some(p)) => write!(f, "node `{n}`, parameter `{p}`: ")?,
            (Some(n), None) => write!(f, "node `{n}`: ")?,
            _ => {}
        }
        write!(f, "{}", self.message)?;
        if !self.hint.is_empty() {
            write!(f, "\n  fix: {}", self.hint)?;
        }
        Ok(())
    }
}

impl std::error::Error for GraphError {}
