//! Validation of a graph against the node specifications: ids, links and their port
//! types, required inputs, cycles; and the order that evaluates it.

use super::document::{Graph, Link, Node};
use super::error::{ErrorKind, GraphError};
use super::file::{locate, locate_text};
use super::spec::find_spec;
use std::collections::BTreeMap;

/// Document checks; `complete` adds the check that every required input is wired (a
/// draft saved from the editor may be unfinished).
pub(super) fn validate(g: &Graph, file: &str, src: &str, complete: bool) -> Result<(), GraphError> {
    check_nodes(g, file, src)?;
    check_comments(g, file, src)?;
    for l in &g.links {
        check_link(g, l, file, src)?;
    }
    if complete {
        check_required_inputs(g, file, src)?;
    }
    if let Some(cycle) = find_cycle(g) {
        return Err(GraphError::new(
            ErrorKind::Cycle,
            file,
            format!("the links form a cycle: {}", cycle.join(" -> ")),
        )
        .node(&cycle[0])
        .at(locate(src, &cycle[0], None))
        .hint(
            "remove one of the links in the cycle; state carries over between frames by itself",
        ));
    }
    Ok(())
}

/// Every node id is well formed and unique, and every kind is known.
fn check_nodes(g: &Graph, file: &str, src: &str) -> Result<(), GraphError> {
    let mut seen = std::collections::HashSet::new();
    for n in &g.nodes {
        if n.id.is_empty() || !n.id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(GraphError::new(
                ErrorKind::BadNodeId,
                file,
                format!("node id `{}` must be letters, digits and _", n.id),
            )
            .node(&n.id)
            .at(locate(src, &n.id, None))
            .hint("rename the node, e.g. `emitter2`"));
        }
        if !seen.insert(n.id.as_str()) {
            return Err(GraphError::new(
                ErrorKind::DuplicateNode,
                file,
                format!("node id `{}` is used twice", n.id),
            )
            .node(&n.id)
            .at(locate(src, &n.id, None))
            .hint("give each node its own id"));
        }
        if find_spec(&n.kind).is_none() {
            return Err(GraphError::new(
                ErrorKind::UnknownKind,
                file,
                format!("unknown node kind `{}`", n.kind),
            )
            .node(&n.id));
        }
    }
    Ok(())
}

/// The editor's comments frame nodes that exist.
fn check_comments(g: &Graph, file: &str, src: &str) -> Result<(), GraphError> {
    for c in &g.comments {
        if let Some(missing) = c.nodes.iter().find(|id| g.node(id).is_none()) {
            return Err(GraphError::new(
                ErrorKind::BadLink,
                file,
                format!(
                    "comment `{}` frames node `{missing}`, which does not exist",
                    c.title
                ),
            )
            .at(locate_text(src, &c.title))
            .hint("remove the id from the comment's `nodes`, or add the node"));
        }
    }
    Ok(())
}

/// A link joins an output and an input that exist, of one port type, and an input that
/// takes one wire has one.
fn check_link(g: &Graph, l: &Link, file: &str, src: &str) -> Result<(), GraphError> {
    let at = locate_text(src, &l.to.to_string()).or_else(|| locate_text(src, &l.from.to_string()));
    let bad = |m: String, node: &str| {
        GraphError::new(ErrorKind::BadLink, file, m)
            .node(node)
            .at(at)
    };
    let from = g.node(&l.from.node).ok_or_else(|| {
        bad(
            format!("link from unknown node `{}`", l.from.node),
            &l.from.node,
        )
        .hint("check the node id in the link")
    })?;
    let to = g.node(&l.to.node).ok_or_else(|| {
        bad(format!("link to unknown node `{}`", l.to.node), &l.to.node)
            .hint("check the node id in the link")
    })?;
    let out = from.spec().output(&l.from.port).ok_or_else(|| {
        let names: Vec<&str> = from.spec().outputs.iter().map(|p| p.name).collect();
        bad(
            format!("`{}` has no output `{}`", from.kind, l.from.port),
            &from.id,
        )
        .hint(format!(
            "outputs of `{}`: {}",
            from.kind,
            if names.is_empty() {
                "none".into()
            } else {
                names.join(", ")
            }
        ))
    })?;
    let inp = to.spec().input(&l.to.port).ok_or_else(|| {
        let names: Vec<&str> = to.spec().inputs.iter().map(|p| p.name).collect();
        bad(
            format!("`{}` has no input `{}`", to.kind, l.to.port),
            &to.id,
        )
        .hint(format!(
            "inputs of `{}`: {}",
            to.kind,
            if names.is_empty() {
                "none".into()
            } else {
                names.join(", ")
            }
        ))
    })?;
    if out.ty != inp.ty {
        return Err(GraphError::new(
            ErrorKind::PortTypeMismatch,
            file,
            format!(
                "cannot link {} ({}) to {} ({})",
                l.from,
                out.ty.name(),
                l.to,
                inp.ty.name()
            ),
        )
        .node(&to.id)
        .at(at)
        .hint(format!("connect a {} output to `{}`", inp.ty.name(), l.to)));
    }
    if !inp.multi && g.inputs(&to.id, &l.to.port).count() > 1 {
        return Err(GraphError::new(
            ErrorKind::TooManyLinks,
            file,
            format!(
                "input {} takes one wire, it has {}",
                l.to,
                g.inputs(&to.id, &l.to.port).count()
            ),
        )
        .node(&to.id)
        .at(at)
        .hint("remove the extra links (or join shapes with a `union` node)"));
    }
    Ok(())
}

/// Every required input is connected (a complete graph; the editor's drafts need not be).
fn check_required_inputs(g: &Graph, file: &str, src: &str) -> Result<(), GraphError> {
    for n in &g.nodes {
        for p in &n.spec().inputs {
            if p.required && g.inputs(&n.id, p.name).next().is_none() {
                return Err(GraphError::new(
                    ErrorKind::UnconnectedInput,
                    file,
                    format!(
                        "required input `{}` ({}) is not connected",
                        p.name,
                        p.ty.name()
                    ),
                )
                .node(&n.id)
                .at(locate(src, &n.id, None))
                .hint(format!(
                    "link a {} output to `{}.{}`",
                    p.ty.name(),
                    n.id,
                    p.name
                )));
            }
        }
    }
    Ok(())
}

/// Node ids along a cycle (first repeated at the end), if any.
pub(super) fn find_cycle(g: &Graph) -> Option<Vec<String>> {
    let idx: BTreeMap<&str, usize> = g
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| (n.id.as_str(), i))
        .collect();
    let mut adj = vec![Vec::new(); g.nodes.len()];
    for l in &g.links {
        if let (Some(&a), Some(&b)) = (idx.get(l.from.node.as_str()), idx.get(l.to.node.as_str())) {
            adj[a].push(b);
        }
    }
    // iterative DFS with colours: 0 new, 1 on stack, 2 done
    let mut colour = vec![0u8; g.nodes.len()];
    for s in 0..g.nodes.len() {
        if colour[s] != 0 {
            continue;
        }
        let mut stack = vec![(s, 0usize)];
        colour[s] = 1;
        while let Some((v, e)) = stack.last_mut() {
            if *e < adj[*v].len() {
                let w = adj[*v][*e];
                *e += 1;
                if colour[w] == 1 {
                    let mut path: Vec<String> =
                        stack.iter().map(|(n, _)| g.nodes[*n].id.clone()).collect();
                    let start = path.iter().position(|id| *id == g.nodes[w].id).unwrap_or(0);
                    path.drain(..start);
                    path.push(g.nodes[w].id.clone());
                    return Some(path);
                }
                if colour[w] == 0 {
                    colour[w] = 1;
                    stack.push((w, 0));
                }
            } else {
                colour[*v] = 2;
                stack.pop();
            }
        }
    }
    None
}

/// Node ids in an order where every node comes after the nodes feeding it.
pub fn topological_order(g: &Graph) -> Vec<String> {
    let mut done: Vec<String> = Vec::new();
    let mut remaining: Vec<&Node> = g.nodes.iter().collect();
    while !remaining.is_empty() {
        let before = remaining.len();
        remaining.retain(|n| {
            let ready = g
                .links
                .iter()
                .filter(|l| l.to.node == n.id)
                .all(|l| done.contains(&l.from.node));
            if ready {
                done.push(n.id.clone());
            }
            !ready
        });
        if remaining.len() == before {
            break; // a cycle; validation reports it
        }
    }
    done
}
