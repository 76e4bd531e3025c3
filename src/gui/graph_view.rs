//! The node editor widget: the one module that knows egui-snarl (its API changes in most
//! minor releases). It mirrors the document's graph into a `Snarl` and turns what the
//! artist does with it into [`Action`]s; the app applies those to the document through
//! `crate::edit`, so the graph stays the single source of truth.

use super::params;
use crate::edit;
use crate::graph::spec::catalogue;
use crate::graph::{Graph, NodeSpec, ParamValue, PortRef, PortType, find_spec};
use eframe::egui::{self, Color32, Pos2, Rect, Stroke};
use egui_snarl::ui::{
    AnyPins, PinInfo, PinPlacement, PinWireInfo, SnarlPin, SnarlStyle, SnarlViewer, SnarlWidget,
};
use egui_snarl::{InPin, InPinId, NodeId, OutPin, OutPinId, Snarl};
use std::collections::BTreeMap;

/// What the artist asked the editor to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Connect(PortRef, PortRef),
    Disconnect(PortRef, PortRef),
    /// Drop every wire of a port (`true`: an input).
    DropPort(PortRef, bool),
    AddNode {
        kind: String,
        pos: (f32, f32),
        /// Wire the new node to this port (a wire dropped on empty space).
        wire_from: Option<(PortRef, bool)>,
    },
    Remove(Vec<String>),
    Duplicate(Vec<String>),
    Frame(Vec<String>),
    /// Node positions moved (a drag in progress is continuous).
    Moved(Vec<(String, (f32, f32))>),
    SetParam {
        node: String,
        name: String,
        value: ParamValue,
        continuous: bool,
    },
    /// Turn a node's bypass on or off.
    Bypass(String, bool),
    /// Key a parameter at a frame (set or replace the key).
    Key {
        node: String,
        name: String,
        frame: f64,
        value: ParamValue,
        /// Part of a drag: merged with the previous step into one undo step.
        continuous: bool,
    },
    /// Remove a parameter's key at a frame.
    Unkey {
        node: String,
        name: String,
        frame: f64,
    },
    Inspect(String),
}

/// The colour of a port type (pins and wires).
pub fn type_color(t: PortType) -> Color32 {
    match t {
        PortType::Particles => Color32::from_rgb(240, 140, 40),
        PortType::Grid => Color32::from_rgb(70, 140, 235),
        PortType::Density => Color32::from_rgb(205, 205, 215),
        PortType::Image => Color32::from_rgb(90, 200, 110),
        PortType::Camera => Color32::from_rgb(230, 210, 80),
        PortType::Obstacles => Color32::from_rgb(175, 125, 80),
        PortType::Sources => Color32::from_rgb(175, 95, 225),
    }
}

fn category_color(cat: &str) -> Color32 {
    match cat {
        "particles" => Color32::from_rgb(120, 70, 30),
        "coupling" => Color32::from_rgb(100, 60, 110),
        "grid" => Color32::from_rgb(35, 70, 120),
        "shapes" => Color32::from_rgb(90, 70, 50),
        _ => Color32::from_rgb(40, 90, 55),
    }
}

/// A pin that also remembers where it was drawn (screen space), so tests and tools can
/// find the ports of a node.
struct TracedPin {
    info: PinInfo,
    key: String,
}

impl SnarlPin for TracedPin {
    fn draw(
        self,
        snarl_style: &SnarlStyle,
        style: &egui::Style,
        rect: Rect,
        painter: &egui::Painter,
    ) -> PinWireInfo {
        let ctx = painter.ctx();
        let to_screen = ctx
            .layer_transform_to_global(painter.layer_id())
            .unwrap_or_default();
        let at = to_screen * rect.center();
        ctx.data_mut(|d| d.insert_temp(pin_id(&self.key), at));
        self.info.draw(snarl_style, style, rect, painter)
    }
}

fn pin_id(key: &str) -> egui::Id {
    egui::Id::new(("gasfx-pin", key.to_string()))
}

/// Where port `node.port` (an input when `input`) was last drawn, in screen points.
/// A coordinate egui-snarl can draw at: finite and within ±1e7 editor units.
fn usable(v: f32) -> bool {
    v.is_finite() && v.abs() < 1e7
}

pub fn pin_position(ctx: &egui::Context, node: &str, port: &str, input: bool) -> Option<Pos2> {
    let key = format!("{node}.{port}.{}", if input { "in" } else { "out" });
    ctx.data(|d| d.get_temp(pin_id(&key)))
}

/// Where the title of node `node` was last drawn, in screen points.
pub fn title_position(ctx: &egui::Context, node: &str) -> Option<Pos2> {
    ctx.data(|d| d.get_temp(egui::Id::new(("gasfx-title", node.to_string()))))
}

/// The node finder: a filter field and the kinds that match; returns the picked kind.
/// `accept` filters the kinds offered (e.g. those with a port a dropped wire fits).
pub fn finder(
    ui: &mut egui::Ui,
    filter: &mut String,
    accept: &dyn Fn(&NodeSpec) -> bool,
) -> Option<&'static str> {
    ui.horizontal(|ui| {
        let name = ui.label("Find").id;
        ui.add(
            egui::TextEdit::singleline(filter)
                .hint_text("type to filter, Enter adds")
                .id(egui::Id::new("gasfx-finder-filter")),
        )
        .labelled_by(name)
        .request_focus();
    });
    let f = filter.to_lowercase();
    let matches: Vec<&'static NodeSpec> = catalogue()
        .iter()
        .filter(|s| accept(s))
        .filter(|s| {
            f.is_empty()
                || s.kind.contains(&f)
                || s.category.contains(&f)
                || s.description.to_lowercase().contains(&f)
        })
        .collect();
    let mut picked = None;
    if ui.input(|i| i.key_pressed(egui::Key::Enter))
        && let Some(s) = matches.first()
    {
        picked = Some(s.kind);
    }
    egui::ScrollArea::vertical()
        .max_height(320.0)
        .show(ui, |ui| {
            let mut cat = "";
            for s in &matches {
                if s.category != cat {
                    cat = s.category;
                    ui.label(egui::RichText::new(cat).small().weak());
                }
                if ui.button(s.kind).on_hover_text(s.description).clicked() {
                    picked = Some(s.kind);
                }
            }
            if matches.is_empty() {
                ui.label("no node kind matches");
            }
        });
    picked
}

/// The editor's widget state.
#[derive(Default)]
pub struct GraphView {
    snarl: Snarl<String>,
    /// The graph the snarl mirrors.
    synced: Option<Graph>,
    pub finder_filter: String,
    /// Node rectangles in graph space, for comment frames.
    rects: BTreeMap<String, Rect>,
    /// Frames left in which the view is fitted to the graph (a new view fits twice: once
    /// from the layout, once from the nodes' drawn sizes).
    fit_frames: u8,
    /// The fit asked for shows the whole graph however small (Home), not only what
    /// fits at a legible zoom.
    fit_whole: bool,
}

/// The smallest zoom the editor opens a graph at: its titles and parameters stay
/// readable; a graph larger than the view at this zoom opens at its top left corner.
pub const LEGIBLE_ZOOM: f32 = 0.75;

/// The smallest zoom "frame all" (Home) goes to.
const SMALLEST_ZOOM: f32 = 0.2;

/// The view of `bounds` (graph space) in `view` (screen): the whole graph where it fits
/// at a zoom of at least `least` (at most 1:1), centred; else at `least` from its top
/// left corner.
fn fitted(bounds: Rect, view: Rect, least: f32) -> egui::emath::TSTransform {
    let margin = 24.0;
    let room = view.shrink(margin);
    let scale = (room.width() / bounds.width().max(1.0))
        .min(room.height() / bounds.height().max(1.0))
        .clamp(least, 1.0);
    let fits = bounds.width() * scale <= room.width() && bounds.height() * scale <= room.height();
    let anchor_graph = if fits { bounds.center() } else { bounds.min };
    let anchor_screen = if fits { room.center() } else { room.min };
    egui::emath::TSTransform {
        scaling: scale,
        translation: anchor_screen.to_vec2() - anchor_graph.to_vec2() * scale,
    }
}

const WIDGET_ID: &str = "gasfx-node-editor";

impl GraphView {
    /// Frames the whole graph in the editor at the next frame (Home), at whatever zoom
    /// it takes (down to a fifth).
    pub fn frame_all(&mut self) {
        (self.fit_frames, self.fit_whole) = (1, true);
    }

    /// Brings the snarl in line with the graph in place: nodes that stay keep their
    /// snarl id (so the widget's selection and collapsed state stay on them), removed
    /// ones go, new ones come, positions follow the layout, wires are redone.
    fn sync(&mut self, g: &Graph) {
        if self.synced.as_ref() == Some(g) {
            return;
        }
        let gone: Vec<NodeId> = self
            .snarl
            .node_ids()
            .filter(|(_, id)| g.node(id).is_none())
            .map(|(n, _)| n)
            .collect();
        for n in gone {
            self.snarl.remove_node(n);
        }
        let mut ids: BTreeMap<String, NodeId> = self
            .snarl
            .node_ids()
            .map(|(n, id)| (id.clone(), n))
            .collect();
        for (i, n) in g.nodes.iter().enumerate() {
            // egui-snarl panics on a non-finite position (its wire drawing): whatever the
            // layout holds (an edit, a paste, a file), it only ever gets finite ones
            let (x, y) = g
                .layout
                .get(&n.id)
                .copied()
                .filter(|(x, y)| usable(*x) && usable(*y))
                .unwrap_or(edit::default_position(i));
            let pos = Pos2::new(x, y);
            match ids.get(&n.id) {
                Some(&sn) => {
                    if let Some(info) = self.snarl.get_node_info_mut(sn) {
                        info.pos = pos;
                    }
                }
                None => {
                    ids.insert(n.id.clone(), self.snarl.insert_node(pos, n.id.clone()));
                }
            }
        }
        let wires: Vec<(OutPinId, InPinId)> = self.snarl.wires().collect();
        for (o, i) in wires {
            self.snarl.disconnect(o, i);
        }
        for l in &g.links {
            let (Some(a), Some(b)) = (g.node(&l.from.node), g.node(&l.to.node)) else {
                continue;
            };
            let oi = a.spec().outputs.iter().position(|p| p.name == l.from.port);
            let ii = b.spec().inputs.iter().position(|p| p.name == l.to.port);
            if let (Some(output), Some(input)) = (oi, ii) {
                self.snarl.connect(
                    OutPinId {
                        node: ids[&a.id],
                        output,
                    },
                    InPinId {
                        node: ids[&b.id],
                        input,
                    },
                );
            }
        }
        self.synced = Some(g.clone());
        self.rects.retain(|id, _| g.node(id).is_some());
    }

    /// Ids of the selected nodes.
    pub fn selected(&self, ctx: &egui::Context) -> Vec<String> {
        let id = egui::Id::new(WIDGET_ID);
        egui_snarl::ui::get_selected_nodes(id, ctx)
            .into_iter()
            .filter_map(|n| self.snarl.get_node(n).cloned())
            .collect()
    }

    /// Draws the editor; returns what the artist did.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        g: &Graph,
        errors: &BTreeMap<String, String>,
        inspected: Option<&str>,
    ) -> Vec<Action> {
        if self.synced.is_none() {
            (self.fit_frames, self.fit_whole) = (2, false);
        }
        self.sync(g);
        let fit = (self.fit_frames > 0).then(|| {
            self.fit_frames -= 1;
            let drawn = self.rects.values().copied().reduce(|a, b| a.union(b));
            let placed = || {
                // before the first frame: the layout's corners and a typical node's size
                self.snarl
                    .nodes_pos()
                    .map(|(p, _)| Rect::from_min_size(p, egui::vec2(300.0, 180.0)))
                    .reduce(|a, b| a.union(b))
            };
            let least = if self.fit_whole {
                SMALLEST_ZOOM
            } else {
                LEGIBLE_ZOOM
            };
            (
                drawn.or_else(placed),
                ui.available_rect_before_wrap(),
                least,
            )
        });
        let mut viewer = Viewer {
            graph: g,
            errors,
            inspected,
            actions: Vec::new(),
            filter: &mut self.finder_filter,
            rects: &mut self.rects,
            to_global: None,
            fit: fit.and_then(|(b, view, least)| b.map(|b| (b, view, least))),
        };
        let style = SnarlStyle {
            pin_placement: Some(PinPlacement::Edge),
            pin_size: Some(9.0),
            collapsible: Some(true),
            ..SnarlStyle::new()
        };
        SnarlWidget::new()
            .id(egui::Id::new(WIDGET_ID))
            .style(style)
            .show(&mut self.snarl, &mut viewer, ui);
        let to_global = viewer.to_global;
        let mut actions = viewer.actions;
        // positions the widget moved
        let moved: Vec<(String, (f32, f32))> = self
            .snarl
            .nodes_pos()
            .filter(|(p, id)| g.layout.get(*id) != Some(&(p.x, p.y)))
            .map(|(p, id)| (id.clone(), (p.x, p.y)))
            .collect();
        if !moved.is_empty() {
            actions.push(Action::Moved(moved));
        }
        self.draw_comments(ui, g, to_global);
        actions
    }

    /// Titled frames around the nodes of each comment, drawn behind the nodes.
    fn draw_comments(&self, ui: &egui::Ui, g: &Graph, to_global: Option<egui::emath::TSTransform>) {
        let Some(t) = to_global else { return };
        let painter = ui
            .ctx()
            .layer_painter(egui::LayerId::new(
                egui::Order::Background,
                egui::Id::new("gasfx-comments"),
            ))
            .with_clip_rect(ui.max_rect());
        for c in &g.comments {
            let mut r = Rect::NOTHING;
            for id in &c.nodes {
                if let Some(nr) = self.rects.get(id) {
                    r = r.union(*nr);
                }
            }
            if !r.is_positive() {
                continue;
            }
            let r = Rect::from_min_max(
                t * (r.min - egui::vec2(14.0, 34.0)),
                t * (r.max + egui::vec2(14.0, 14.0)),
            );
            painter.rect(
                r,
                6.0,
                Color32::from_rgba_unmultiplied(120, 120, 140, 40),
                Stroke::new(1.0, Color32::from_rgba_unmultiplied(190, 190, 210, 120)),
                egui::StrokeKind::Inside,
            );
            painter.text(
                r.min + egui::vec2(8.0, 4.0),
                egui::Align2::LEFT_TOP,
                &c.title,
                egui::FontId::proportional(14.0 * t.scaling),
                Color32::from_gray(225),
            );
        }
    }
}

struct Viewer<'a> {
    graph: &'a Graph,
    errors: &'a BTreeMap<String, String>,
    inspected: Option<&'a str>,
    actions: Vec<Action>,
    filter: &'a mut String,
    rects: &'a mut BTreeMap<String, Rect>,
    to_global: Option<egui::emath::TSTransform>,
    /// Fit the view this frame: the graph's bounds, the editor's rectangle and the
    /// least zoom.
    fit: Option<(Rect, Rect, f32)>,
}

impl Viewer<'_> {
    fn spec(&self, id: &str) -> Option<&'static NodeSpec> {
        self.graph.node(id).and_then(|n| find_spec(&n.kind))
    }
    fn out_ref(&self, snarl: &Snarl<String>, p: OutPinId) -> Option<PortRef> {
        let id = snarl.get_node(p.node)?;
        let port = self.spec(id)?.outputs.get(p.output)?;
        Some(PortRef {
            node: id.clone(),
            port: port.name.to_string(),
        })
    }
    fn in_ref(&self, snarl: &Snarl<String>, p: InPinId) -> Option<PortRef> {
        let id = snarl.get_node(p.node)?;
        let port = self.spec(id)?.inputs.get(p.input)?;
        Some(PortRef {
            node: id.clone(),
            port: port.name.to_string(),
        })
    }
    fn pin(&self, id: &str, port: &str, ty: PortType, input: bool, wired: bool) -> TracedPin {
        let c = type_color(ty);
        let info = PinInfo::circle()
            .with_fill(if wired { c } else { c.gamma_multiply(0.6) })
            .with_wire_color(c);
        TracedPin {
            info,
            key: format!("{id}.{port}.{}", if input { "in" } else { "out" }),
        }
    }
}

/// Parameters shown on the node itself (all are in the inspector).
const INLINE: usize = 3;

impl SnarlViewer<String> for Viewer<'_> {
    fn title(&mut self, node: &String) -> String {
        node.clone()
    }

    fn show_header(
        &mut self,
        node: NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        ui: &mut egui::Ui,
        snarl: &mut Snarl<String>,
    ) {
        let id = snarl[node].clone();
        let Some(spec) = self.spec(&id) else { return };
        let err = self.errors.get(&id);
        let bypassed = self.graph.node(&id).is_some_and(|n| n.bypass);
        let label = if bypassed {
            format!("{id}  ·  {}  ·  bypassed", spec.kind)
        } else {
            format!("{id}  ·  {}", spec.kind)
        };
        let text = egui::RichText::new(label).strong();
        let text = if err.is_some() {
            text.color(Color32::from_rgb(255, 110, 100))
        } else if bypassed {
            text.color(Color32::from_rgb(225, 190, 60)).italics()
        } else {
            text
        };
        // clicks inspect; drags still move the node
        let r = ui.add(
            egui::Label::new(text)
                .selectable(false)
                .sense(egui::Sense::click()),
        );
        let to_screen = ui
            .ctx()
            .layer_transform_to_global(ui.layer_id())
            .unwrap_or_default();
        let at = to_screen * r.rect.center();
        ui.ctx()
            .data_mut(|d| d.insert_temp(egui::Id::new(("gasfx-title", id.clone())), at));
        let r = match err {
            Some(e) => r.on_hover_text(format!("⚠ {e}")),
            None => r.on_hover_text(spec.description),
        };
        if r.clicked() {
            self.actions.push(Action::Inspect(id));
        }
    }

    fn header_frame(
        &mut self,
        default: egui::Frame,
        node: NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        snarl: &Snarl<String>,
    ) -> egui::Frame {
        let id = &snarl[node];
        let Some(spec) = self.spec(id) else {
            return default;
        };
        let mut f = default.fill(category_color(spec.category));
        if self.errors.contains_key(id) {
            f = f.stroke(Stroke::new(2.0, Color32::from_rgb(230, 60, 50)));
        } else if self.inspected == Some(id.as_str()) {
            f = f.stroke(Stroke::new(1.5, Color32::from_rgb(250, 210, 90)));
        }
        f
    }

    fn inputs(&mut self, node: &String) -> usize {
        self.spec(node).map_or(0, |s| s.inputs.len())
    }

    fn outputs(&mut self, node: &String) -> usize {
        self.spec(node).map_or(0, |s| s.outputs.len())
    }

    fn show_input(
        &mut self,
        pin: &InPin,
        ui: &mut egui::Ui,
        snarl: &mut Snarl<String>,
    ) -> impl SnarlPin + 'static {
        let id = snarl[pin.id.node].clone();
        let p = &self.spec(&id).expect("node kinds are validated").inputs[pin.id.input];
        let label = if p.required && pin.remotes.is_empty() {
            egui::RichText::new(format!("{} *", p.name)).color(Color32::from_rgb(255, 150, 120))
        } else {
            egui::RichText::new(p.name)
        };
        ui.label(label).on_hover_text(format!(
            "{} ({}{}{})",
            p.description,
            p.ty.name(),
            if p.required { ", required" } else { "" },
            if p.multi { ", takes several wires" } else { "" }
        ));
        self.pin(&id, p.name, p.ty, true, !pin.remotes.is_empty())
    }

    fn show_output(
        &mut self,
        pin: &OutPin,
        ui: &mut egui::Ui,
        snarl: &mut Snarl<String>,
    ) -> impl SnarlPin + 'static {
        let id = snarl[pin.id.node].clone();
        let p = &self.spec(&id).expect("node kinds are validated").outputs[pin.id.output];
        ui.label(p.name)
            .on_hover_text(format!("{} ({})", p.description, p.ty.name()));
        self.pin(&id, p.name, p.ty, false, !pin.remotes.is_empty())
    }

    fn has_body(&mut self, node: &String) -> bool {
        self.spec(node).is_some_and(|s| !s.params.is_empty())
    }

    fn show_body(
        &mut self,
        node: NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        ui: &mut egui::Ui,
        snarl: &mut Snarl<String>,
    ) {
        let id = snarl[node].clone();
        let Some(n) = self.graph.node(&id) else {
            return;
        };
        let spec = n.spec();
        ui.vertical(|ui| {
            for ps in spec.params.iter().take(INLINE) {
                let Some(v) = n.get(ps.name) else { continue };
                if let Some((value, continuous)) =
                    params::widget(ui, ps, v, egui::Id::new(("inline", &id, ps.name)))
                {
                    self.actions.push(Action::SetParam {
                        node: id.clone(),
                        name: ps.name.to_string(),
                        value,
                        continuous,
                    });
                }
            }
            if spec.params.len() > INLINE
                && ui
                    .small_button(format!("… {} more", spec.params.len() - INLINE))
                    .on_hover_text("show every parameter in the inspector")
                    .clicked()
            {
                self.actions.push(Action::Inspect(id.clone()));
            }
        });
    }

    fn has_footer(&mut self, node: &String) -> bool {
        self.errors.contains_key(node)
    }

    fn show_footer(
        &mut self,
        node: NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        ui: &mut egui::Ui,
        snarl: &mut Snarl<String>,
    ) {
        if let Some(e) = self.errors.get(&snarl[node]) {
            ui.set_max_width(260.0);
            ui.colored_label(Color32::from_rgb(255, 120, 110), format!("⚠ {e}"));
        }
    }

    fn final_node_rect(
        &mut self,
        node: NodeId,
        rect: Rect,
        _ui: &mut egui::Ui,
        snarl: &mut Snarl<String>,
    ) {
        self.rects.insert(snarl[node].clone(), rect);
    }

    fn current_transform(
        &mut self,
        to_global: &mut egui::emath::TSTransform,
        _snarl: &mut Snarl<String>,
    ) {
        if let Some((bounds, view, least)) = self.fit.take() {
            *to_global = fitted(bounds, view, least);
        }
        self.to_global = Some(*to_global);
    }

    fn connect(&mut self, from: &OutPin, to: &InPin, snarl: &mut Snarl<String>) {
        if let (Some(a), Some(b)) = (self.out_ref(snarl, from.id), self.in_ref(snarl, to.id)) {
            self.actions.push(Action::Connect(a, b));
        }
    }

    fn disconnect(&mut self, from: &OutPin, to: &InPin, snarl: &mut Snarl<String>) {
        if let (Some(a), Some(b)) = (self.out_ref(snarl, from.id), self.in_ref(snarl, to.id)) {
            self.actions.push(Action::Disconnect(a, b));
        }
    }

    fn drop_outputs(&mut self, pin: &OutPin, snarl: &mut Snarl<String>) {
        if let Some(a) = self.out_ref(snarl, pin.id) {
            self.actions.push(Action::DropPort(a, false));
        }
    }

    fn drop_inputs(&mut self, pin: &InPin, snarl: &mut Snarl<String>) {
        if let Some(a) = self.in_ref(snarl, pin.id) {
            self.actions.push(Action::DropPort(a, true));
        }
    }

    fn has_graph_menu(&mut self, _pos: Pos2, _snarl: &mut Snarl<String>) -> bool {
        true
    }

    fn show_graph_menu(&mut self, pos: Pos2, ui: &mut egui::Ui, _snarl: &mut Snarl<String>) {
        ui.label("Add node");
        if let Some(kind) = finder(ui, self.filter, &|_| true) {
            self.actions.push(Action::AddNode {
                kind: kind.to_string(),
                pos: (pos.x, pos.y),
                wire_from: None,
            });
            self.filter.clear();
            ui.close();
        }
    }

    fn has_dropped_wire_menu(&mut self, _src: AnyPins, _snarl: &mut Snarl<String>) -> bool {
        true
    }

    fn show_dropped_wire_menu(
        &mut self,
        pos: Pos2,
        ui: &mut egui::Ui,
        src: AnyPins,
        snarl: &mut Snarl<String>,
    ) {
        // the port the wire came from, and the type a new node must offer for it
        let from = match src {
            AnyPins::Out(pins) => pins
                .first()
                .and_then(|p| self.out_ref(snarl, *p))
                .map(|r| (r, false)),
            AnyPins::In(pins) => pins
                .first()
                .and_then(|p| self.in_ref(snarl, *p))
                .map(|r| (r, true)),
        };
        let Some((port, is_input)) = from else {
            return;
        };
        let ty = if is_input {
            edit::input_type(self.graph, &port)
        } else {
            edit::output_type(self.graph, &port)
        };
        let Some(ty) = ty else { return };
        ui.label(format!("Add a node for {} ({})", port, ty.name()));
        let accept = move |s: &NodeSpec| {
            if is_input {
                s.outputs.iter().any(|p| p.ty == ty)
            } else {
                s.inputs.iter().any(|p| p.ty == ty)
            }
        };
        if let Some(kind) = finder(ui, self.filter, &accept) {
            self.actions.push(Action::AddNode {
                kind: kind.to_string(),
                pos: (pos.x, pos.y),
                wire_from: Some((port, is_input)),
            });
            self.filter.clear();
            ui.close();
        }
    }

    fn has_node_menu(&mut self, _node: &String) -> bool {
        true
    }

    fn show_node_menu(
        &mut self,
        node: NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        ui: &mut egui::Ui,
        snarl: &mut Snarl<String>,
    ) {
        let id = snarl[node].clone();
        if ui.button("Inspect").clicked() {
            self.actions.push(Action::Inspect(id.clone()));
            ui.close();
        }
        if ui.button("Duplicate").clicked() {
            self.actions.push(Action::Duplicate(vec![id.clone()]));
            ui.close();
        }
        if ui.button("Frame in a comment").clicked() {
            self.actions.push(Action::Frame(vec![id.clone()]));
            ui.close();
        }
        if ui.button("Delete").clicked() {
            self.actions.push(Action::Remove(vec![id]));
            ui.close();
        }
    }
}
